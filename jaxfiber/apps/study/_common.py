r"""What the three rheology studies share: the units of the set-up, the dimensionless groups, the rigid reference
and the CSV tables.

Every study runs a chain of touching beads of radius `BEAD_RADIUS` = $a$ = 1 (length unit) in simple shear
$u = \dot\gamma y e_x$ with $\dot\gamma$ = `SHEAR_RATE` = 1 (time unit $1/\dot\gamma$) in a fluid of viscosity
`VISCOSITY` = $\eta$ = 1; stresses are in units of $\eta\dot\gamma$, periods are strains $\dot\gamma T$.
"""

from __future__ import annotations

import csv

import jax
import numpy as np

from ... import analysis as rh
from ...geometry import straight_positions

BEAD_RADIUS = 1.0
"""a (length unit)."""
VISCOSITY = 1.0
"""η (viscosity unit)."""
SHEAR_RATE = 1.0
"""γ̇ (1/time unit)."""
INITIAL_ANGLE = 0.3
"""rad. Flexible runs start in the shear plane at φ0 = 0.3 from the flow axis (in the extensional quadrant, so
the fiber first aligns and then enters the compressional quadrant)."""
PERTURBATION = 0.01
"""Amplitude (in bead radii) of the in-plane shape perturbation that seeds buckling: the bead offsets normal to
the chain are PERTURBATION·a·[cos(πs/2) + sin(πs)], s ∈ [−1, 1] along the chain (a C and an S component). A
perfectly straight chain in shear stays straight by symmetry."""
SAVES_PER_ROTATION = 400
"""Saved states per rigid rotation period."""
LEVELS = ("free_drain", "ft", "fts")
"""The levels of hydrodynamics compared."""


def effective_stiffness(stiffness, n_beads):
    r"""$S_{eff} = EI/(\eta\dot\gamma L^4) = (\pi/64)E^*/N^4$ (dimensionless) of a chain of `n_beads` touching beads
    at $E^*$ = `stiffness` = $E/(\eta\dot\gamma)$ ($L = 2aN$, $I = \pi a^4/4$; docs/physics.md §1.4)."""
    return np.pi / 64 * np.asarray(stiffness, float) / np.asarray(n_beads, float) ** 4


def forgacs_mason_critical_stiffness(n_beads):
    r"""Forgacs–Mason buckling estimate $E^*_{crit} = 2r_p^4/(\ln 2r_p - 1.75)$ (dimensionless, $E/(\eta\dot\gamma)$),
    $r_p = N$ (docs/physics.md §1.4)."""
    rp = np.asarray(n_beads, float)
    return 2 * rp**4 / (np.log(2 * rp) - 1.75)


def check_x64():
    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            "The studies need float64: call jax.config.update('jax_enable_x64', True) before running them."
        )


def rigid_angles(n):
    """Quadrature angles that resolve the rigid orbit of `n` touching beads: the trapezoid error falls as
    exp(−2M Im φ*) with Im φ* ≈ acosh(1/B)/2 ≈ 1/(2 r_e), so longer chains need more (measured at N = 30, free
    drain: 64 angles put ⟨[η]⟩ 0.46 % and γ̇T 0.48 % off, 128 angles 1e-5, 512 < 1e-12)."""
    return 128 if n <= 5 else 256 if n <= 10 else 512


def rigid_orbit(n, level, n_angles=None):
    """Full-revolution period γ̇T (strain), ⟨[η]⟩ (per bead volume) and the whole quadrature of the straight rigid
    chain of `n` touching beads tumbling in the shear plane (`jaxfiber.analysis.rigid_in_plane_orbit`), at
    `n_angles` quadrature angles (default `rigid_angles(n)`)."""
    n_angles = rigid_angles(n) if n_angles is None else n_angles
    o = rh.rigid_in_plane_orbit(
        straight_positions(n, 2 * BEAD_RADIUS),
        bead_radius=BEAD_RADIUS,
        viscosity=VISCOSITY,
        shear_rate=SHEAR_RATE,
        hydrodynamics=level,
        n_angles=n_angles,
    )
    return float(o["period_strain"]), float(o["mean_intrinsic_viscosity"]), o


# ----------------------------------------------------------------------------------------------------------
# Tables

_TEXT_COLUMNS = (
    "hydrodynamics",
    "orbit_class",
    "status",
    "average_window",
    "batched",
    "u_fold",
    "solver",
    "onset_status",
    "class_low",
)
_INT_COLUMNS = ("n_beads", "steps", "round", "rounds", "n_runs")


def write_csv(path, rows):
    """Rows (dicts) → a CSV table; the columns are the union of the rows' keys, in first-seen order."""
    keys = list(rows[0])
    for r in rows[1:]:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k, "")) for k in keys})


def read_csv(path) -> list[dict]:
    """A table written by `write_csv`, numbers parsed back (`_INT_COLUMNS` as int)."""
    with open(path) as f:
        return [_parse(r) for r in csv.DictReader(f)]


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    return v


def _parse(row):
    out = {}
    for k, v in row.items():
        if k in _TEXT_COLUMNS:
            out[k] = v
            continue
        try:
            f = float(v)
            out[k] = int(f) if k in _INT_COLUMNS else f
        except ValueError:
            out[k] = v
    return out
