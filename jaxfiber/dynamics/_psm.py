r"""The PSM relations (Yamamoto & Matsuoka): bead-chain spring constants from the material's moduli, in one place.

For beads of radius $a$ (length) and a fiber of Young's modulus $E$ and shear modulus $G$ (force/length²):
$k_s = \pi a E/2$ (force/length), $k_b = \pi a^3 E/8$, $k_t = \pi a^3 G/4$ (force·length), the stretching, bending
and twisting constants of a bond (docs/physics.md §1). An isotropic material has $G = E/(2(1+\nu))$; the default
Poisson ratio is $\nu$ = `POISSON_RATIO` = 0.3, i.e. $G = E/2.6$.
"""

from __future__ import annotations

import math

POISSON_RATIO = 0.3
"""Default Poisson ratio ν of a fiber material (dimensionless): G = E / (2 (1 + ν)) = E / 2.6."""

PSM_FACTORS = {
    "stretch": lambda a: math.pi * a / 2,
    "bend": lambda a: math.pi * a**3 / 8,
    "twist": lambda a: math.pi * a**3 / 4,
}
"""Per elastic term: the factor $c(a)$ with $k = c(a)\\,M$, $M = E$ (stretch, bend) or $G$ (twist)."""


def shear_modulus(youngs_modulus, poisson_ratio=POISSON_RATIO):
    """$G = E/(2(1+\\nu))$ (same unit as `youngs_modulus`, force/length²)."""
    return youngs_modulus / (2 * (1 + poisson_ratio))


def psm_stiffness(youngs_modulus, shear_modulus, bead_radius):
    """PSM spring constants `(k_s, k_b, k_t)` from moduli (force/length²) and the bead radius (length).

    $k_s = \\pi a E/2$ (force/length), $k_b = \\pi a^3 E/8$, $k_t = \\pi a^3 G/4$ (force·length). Works on floats
    and on (traced) arrays alike.
    """
    a = bead_radius
    return (
        PSM_FACTORS["stretch"](a) * youngs_modulus,
        PSM_FACTORS["bend"](a) * youngs_modulus,
        PSM_FACTORS["twist"](a) * shear_modulus,
    )
