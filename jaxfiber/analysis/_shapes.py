"""Shape measures of a bead chain (pure JAX, differentiable: also applied to NumPy targets, so a target and a
prediction are measured by the same formula)."""

from __future__ import annotations

import jax.numpy as jnp


def end_to_end_distance(positions):
    """$\\lvert x_N - x_1\\rvert$ (length) of positions `(..., N, 3)` → `(...)`."""
    d = positions[..., -1, :] - positions[..., 0, :]
    return _safe_norm(d)


def mean_curvature(positions):
    """Mean Menger curvature (1/length) of the interior beads of positions `(..., N, 3)`, N ≥ 3 → `(...)`.

    Bead $i$'s curvature is that of the circle through beads $i-1, i, i+1$:
    $\\kappa_i = 2\\lvert r_{i-1}\\times r_i\\rvert /
    (\\lvert r_{i-1}\\rvert \\lvert r_i\\rvert \\lvert r_{i-1} + r_i\\rvert)$
    (exact for beads on a circular arc; 0 for a straight chain, with a finite gradient there).
    """
    r = positions[..., 1:, :] - positions[..., :-1, :]
    r1, r2 = r[..., :-1, :], r[..., 1:, :]
    cross = _safe_norm(jnp.cross(r1, r2))
    kappa = 2 * cross / (_safe_norm(r1) * _safe_norm(r2) * _safe_norm(r1 + r2))
    return jnp.mean(kappa, axis=-1)


def _safe_norm(v):
    """Euclidean norm over the last axis with a zero (not NaN) gradient at the origin (double where)."""
    sq = jnp.sum(v * v, axis=-1)
    nonzero = sq > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, sq, 1)), 0)
