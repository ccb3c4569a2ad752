r"""The studies' flexible chain: a PSM bead chain in simple shear at a dimensionless stiffness $E^*$, and its start.

The swept number is $E^* = E/(\eta\dot\gamma)$ (docs/physics.md §1.4). The spring constants come from the PSM
relations of `jaxfiber.dynamics` (`psm_stiffness`, `shear_modulus` at the default `POISSON_RATIO`; docs/physics.md
§1.2), never re-derived here.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ...dynamics import POISSON_RATIO, flexible_fiber, psm_stiffness, shear_modulus
from ...flow import simple_shear
from ...geometry import FiberState, frames_along_bonds, straight_positions
from ._common import BEAD_RADIUS, INITIAL_ANGLE, PERTURBATION, SHEAR_RATE, VISCOSITY


def perturbed_initial_state(n_beads, angle=INITIAL_ANGLE, amplitude=PERTURBATION):
    """Straight chain of `n_beads` touching beads at `angle` (rad from the flow axis) in the shear plane plus the
    in-plane perturbation of amplitude `amplitude` (bead radii; see `PERTURBATION`).

    Returns `(rest_positions, state)`: the straight rest shape along `angle` (length) and the perturbed
    `FiberState` (frames along the bonds).
    """
    d = np.array([np.cos(angle), np.sin(angle), 0.0])
    normal = np.array([-np.sin(angle), np.cos(angle), 0.0])
    x = straight_positions(n_beads, 2 * BEAD_RADIUS, direction=d)
    s = (np.arange(n_beads) - (n_beads - 1) / 2) / max((n_beads - 1) / 2, 1)
    xp = x + amplitude * BEAD_RADIUS * (np.cos(np.pi * s / 2) + np.sin(np.pi * s))[:, None] * normal
    return x, FiberState(jnp.asarray(xp), jnp.asarray(frames_along_bonds(xp)))


def psm_springs(stiffness):
    r"""`(k_s, k_b, k_t)` of the chain at $E^*$ = `stiffness`: `psm_stiffness` of $E = E^*\eta\dot\gamma$ and
    $G$ = `shear_modulus(E, POISSON_RATIO)` for beads of radius `BEAD_RADIUS` (k_s force/length, k_b and k_t
    force·length). Works on floats and traced arrays."""
    e = stiffness * VISCOSITY * SHEAR_RATE
    return psm_stiffness(e, shear_modulus(e, POISSON_RATIO), BEAD_RADIUS)


def bending_relaxation_time(stiffness):
    r"""$8\pi\eta a^3/k_b$ (time units) of a bond at $E^*$ = `stiffness` (the time the bending springs take to load)."""
    return 8 * np.pi * VISCOSITY * BEAD_RADIUS**3 / psm_springs(stiffness)[1]


def flexible_model(rest_positions, level, stiffness):
    """`FlexibleFiber` in simple shear (`SHEAR_RATE`) at `level` of hydrodynamics with the PSM springs of
    `psm_springs(stiffness)` ($E^*$, traceable). Returns `(model, rest_state)` like `flexible_fiber`."""
    ks, kb, kt = psm_springs(stiffness)
    model, rest = flexible_fiber(
        rest_positions,
        bead_radius=BEAD_RADIUS,
        viscosity=VISCOSITY,
        stretch_stiffness=ks,
        bend_stiffness=kb,
        twist_stiffness=kt,
        flow=simple_shear(SHEAR_RATE),
        hydrodynamics=level,
    )
    return model, rest
