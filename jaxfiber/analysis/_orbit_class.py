"""Orbit classes of flexible fibers after Forgacs & Mason (1959): shape measures per save and the class of a run."""

from __future__ import annotations

import numpy as np

# ----------------------------------------------------------------------------------------------------------
# Stress


# ----------------------------------------------------------------------------------------------------------
# Orbit classes of flexible fibers (Forgacs & Mason 1959, docs/physics.md §1.5)

ORBIT_CLASSES = ("rigid_rotation", "springy_rotation", "s_turn", "complex")
"""Forgacs–Mason classes I–IV, in order of increasing flexibility."""

RIGID_MAX_TURNING = 0.2
"""rad. Rigid rotation: the total absolute turning of the chain $\\sum_b|\\alpha_b|$ (sum of the bond-to-bond
angles) stays below this at every save (≈ 11°, an end-to-end shortening below ~0.2 % for an arc)."""

S_TURN_COUNTER_BEND = 0.6
"""rad. S (snake) turn: at some save the chain carries two opposite bends of at least this much each:
$\\min(\\sum_b\\alpha_b^+, \\sum_b|\\alpha_b^-|) \\ge$ 0.6 rad (≈ 34°) with in-plane signed bond angles $\\alpha_b$."""

COIL_TURNING = 1.5 * np.pi
"""rad. Complex (coiled) orbit: the net signed turning $|\\sum_b\\alpha_b|$ exceeds 3π/2 at some save (the chain
curls past a U into a loop), or the trajectory failed/non-finite."""

SNAKE_MAX_STRAIGHTNESS = 0.8
"""S (snake) turn also needs the chain to fold: end-to-end distance / contour length below 0.8 at some save
(a mild S-shaped bend that re-straightens without folding is a springy rotation)."""

U_FOLD_STRAIGHTNESS = 0.3
"""A fold (U shape): end-to-end distance / contour length below this at some save (reported, not a class)."""


def shape_measures(positions):
    r"""Per-save shape measures of a chain `(T, N, 3)` (NumPy).

    Returns dict of `(T,)` arrays: `"straightness"` = $|x_N - x_1|/\sum_b|r_b|$ (1 when straight),
    `"max_bond_angle"` = largest 3-d angle between consecutive bonds (rad, the discrete curvature × bond length),
    `"total_turning"` = $|\sum_b\alpha_b|$, `"abs_turning"` = $\sum_b|\alpha_b|$, `"counter_bend"` =
    $\min(\sum\alpha^+, \sum|\alpha^-|)$ from the signed in-plane (x–y projection, about +z) bond angles
    $\alpha_b$.
    """
    x = np.asarray(positions, float)
    r = np.diff(x, axis=-2)
    length = np.linalg.norm(r, axis=-1)
    t = r / length[..., None]
    cos3 = np.clip(np.sum(t[..., 1:, :] * t[..., :-1, :], -1), -1.0, 1.0)
    ang3 = np.arccos(cos3)
    cz = t[..., :-1, 0] * t[..., 1:, 1] - t[..., :-1, 1] * t[..., 1:, 0]
    dot2 = t[..., :-1, 0] * t[..., 1:, 0] + t[..., :-1, 1] * t[..., 1:, 1]
    alpha = np.arctan2(cz, dot2)
    pos, neg = np.clip(alpha, 0, None).sum(-1), -np.clip(alpha, None, 0).sum(-1)
    ee = np.linalg.norm(x[..., -1, :] - x[..., 0, :], axis=-1)
    return {
        "straightness": ee / length.sum(-1),
        "max_bond_angle": ang3.max(-1) if ang3.shape[-1] else np.zeros(x.shape[:-2]),
        "total_turning": np.abs(alpha.sum(-1)),
        "abs_turning": np.abs(alpha).sum(-1),
        "counter_bend": np.minimum(pos, neg),
    }


def classify_orbit(positions, *, ok: bool = True):
    r"""Forgacs–Mason class of a flexible-fiber trajectory `(T, N, 3)` in simple shear, with its measures.

    Rules (thresholds are the module constants), applied to the saves in order:

    1. `"complex"`: the run failed or became non-finite (`ok=False`), or the chain coils: net turning
       $|\sum_b\alpha_b|$ > `COIL_TURNING` (3π/2) at some save.
    2. `"rigid_rotation"`: total absolute turning $\sum_b|\alpha_b|$ < `RIGID_MAX_TURNING` (0.2 rad) at every save.
    3. `"s_turn"` (snake turn): at some save two opposite bends of at least `S_TURN_COUNTER_BEND` (0.6 rad) each
       (an S shape), and the chain folds: min end-to-end / contour < `SNAKE_MAX_STRAIGHTNESS` (0.8).
    4. `"springy_rotation"`: otherwise: the chain bends (a C, U or mild S shape; a U fold is flagged by
       `u_fold`) and straightens again while it turns.

    Returns:
        `(name, measures)` with measures `min_straightness`, `max_bond_angle`, `max_abs_turning`,
        `max_total_turning`, `max_counter_bend` (rad unless noted) and `u_fold` (min straightness <
        `U_FOLD_STRAIGHTNESS`).
    """
    x = np.asarray(positions, float)
    finite = np.all(np.isfinite(x.reshape(x.shape[0], -1)), axis=1)
    m = shape_measures(x[finite]) if finite.any() else None
    if m is None:
        return "complex", {}
    meas = {
        "min_straightness": float(m["straightness"].min()),
        "max_bond_angle": float(m["max_bond_angle"].max()),
        "max_abs_turning": float(m["abs_turning"].max()),
        "max_total_turning": float(m["total_turning"].max()),
        "max_counter_bend": float(m["counter_bend"].max()),
    }
    meas["u_fold"] = bool(meas["min_straightness"] < U_FOLD_STRAIGHTNESS)
    return classify_measures(meas, ok=ok and bool(finite.all())), meas


def classify_measures(measures: dict, *, ok: bool = True) -> str:
    """The rules of `classify_orbit` applied to its measures (e.g. re-read from a table)."""
    m = measures
    if not ok or m["max_total_turning"] > COIL_TURNING:
        return "complex"
    if m["max_abs_turning"] < RIGID_MAX_TURNING:
        return "rigid_rotation"
    if m["max_counter_bend"] >= S_TURN_COUNTER_BEND and m["min_straightness"] < SNAKE_MAX_STRAIGHTNESS:
        return "s_turn"
    return "springy_rotation"
