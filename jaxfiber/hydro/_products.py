r"""The matrix-free FT mobility product as matrix products (issue 14).

Why this module exists: the per-pair vector form (`_pair.ft_apply` vmapped over sources, `_assembly._rowwise`) pays
for both branches of `pair_scalars`, forms r̂ per pair and has no matrix product, so it ran at 2–7 % of the DGEMM
rate. Here, for a chunk of target beads (rows) and all source beads, five scalar pair-coefficient matrices
(chunk × N) are formed once from $r^2$ alone — $A = k_a/r^2$, $D_a = d_a$, $B = k_b/r$, $C = k_c/r^2$, $D_c = d_c$
(the coefficients of `_pair.fts_coefficients` divided by the powers of r that absorb r̂) — and every tensor
contraction is expanded into products of these matrices with a few stacked source columns. With
$d = y_\alpha - s_\beta$ (positions relative to the chunk's centroid):

$\sum_\beta A_{\alpha\beta}\, d\,(d\cdot F_\beta) = y_\alpha (y_\alpha\cdot P) - y_\alpha Q - R\,y_\alpha + W$ with
$[P, Q, R, W] = A\,[F,\; s\cdot F,\; s\otimes F,\; s\,(s\cdot F)]$ (16 columns), and
$\sum_\beta B_{\alpha\beta}\, T_\beta\times d = (B\,T)\times y_\alpha - B\,(T\times s)$.

So U = [A dd + D_a I]·F + B (T × d) and Ω = B (F × d) + [C dd + D_c I]·T cost five GEMMs of 16 + 3 + 12 + 16 + 3
columns per chunk. A pair with $d = 0$ (a bead with itself, coincident beads) gives exactly the self mobility:
A = C = 0 there (their overlap forms are ∝ 1/ρ, multiplied by dd = 0), B·d = 0, $D_a = c_1$, $D_c = \tfrac34 c_3$.

Accuracy (measured, `tests/hydro/test_products.py`): the expansion cancels terms of size $A(|y|+|s|)^2$ down to
$A r^2$, so a pair's rounding error is about $\epsilon (1 + 2L/r)^2$ of its own contribution, L the chunk's radius
about its centroid. Centring per chunk keeps L the size of a chunk, not of the fiber or its distance from the
origin: float64, straight chain at spacing 2.2a, 1e3 a from the origin: ≤ 1e-12 of the largest entry against the
per-pair product at the default chunks (N = 1000: 64 beads, L ≈ 70a). float32: ~1e-5 relative (the same
factor); use float64 where the product must match the dense matrix to round-off.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

FT_CHUNK = ((128, None), (2047, 64), (None, 32))
"""`chunk_size=None` for the FT product: all N target beads at once for N ≤ 128, 64 for N < 2048, 32 beyond.
Measured (float64, 2-core CPU at a load of ~5, A/B in one process): N = 100 one chunk 0.13 ms vs 50 beads 0.15 ms;
N = 1000: 32 / 64 / 128 beads 12.1 / 11.1 / 9.9 ms (128 is faster but its error against the per-pair product,
3e-12, misses 1e-12: L ∝ chunk); N = 4000: 16 / 32 / 64 beads 249 / 178 / 178 ms (32: 1 MB per coefficient row
block). GEMMs of 3 columns run at 7–10 GFLOP/s against ~40 for 16 columns: the coefficient traffic bounds it."""


def ft_chunk_size(n_beads: int) -> int:
    """Target beads per batch of the FT matrix-product mat-vec when `chunk_size` is `None` (see `FT_CHUNK`)."""
    for limit, size in FT_CHUNK:
        if limit is None or n_beads <= limit:
            return max(n_beads, 1) if size is None else size
    raise AssertionError("unreachable")


def ft_coefficients(r2, bead_radius, viscosity):
    """The five pair-coefficient matrices `(A, D_a, B, C, D_c)` from squared distances `r2` (any shape).

    Units: with $c_1 = 1/(6\\pi\\eta a)$, $c_3 = c_1/a^2$: A in $c_3$ (times length² gives a mobility $c_1$),
    $D_a$ in $c_1$ (1/(viscosity·length)), B in $c_3$ (times length: $c_2 = c_1/a$), C in $c_3/a^2$, $D_c$ in $c_3$.
    Far branch (ρ ≥ 2, RPY) and overlap branch (ρ < 2) joined by `where` on the scalars only; finite values and
    gradients at r = 0.
    """
    c1 = 1 / (6 * jnp.pi * viscosity * bead_radius)
    c3 = c1 / bead_radius**2
    c5 = c3 / bead_radius**2
    rho2 = r2 / bead_radius**2
    far = rho2 >= 4
    nonzero = rho2 > 0
    i2 = 1 / jnp.where(nonzero, rho2, jnp.ones_like(rho2))  # 1/ρ², safe at ρ = 0
    inv = jnp.sqrt(i2)
    rho = rho2 * inv  # exactly 0 at ρ = 0
    i3 = i2 * inv
    i5 = i3 * i2
    zero = jnp.zeros_like(rho2)
    near_inv = jnp.where(nonzero, inv, zero)  # the overlap forms' 1/ρ, multiplied by dd = 0 at ρ = 0
    a = jnp.where(far, (0.75 * c3) * i3 - (1.5 * c3) * i5, (3 / 32 * c3) * near_inv)
    da = jnp.where(far, (0.75 * c1) * inv + (0.5 * c1) * i3, c1 - (9 / 32 * c1) * rho)
    b = jnp.where(far, (0.75 * c3) * i3, 3 / 8 * c3 - (9 / 64 * c3) * rho)
    c = jnp.where(far, (1.125 * c5) * i5, (27 / 128 * c5) * near_inv - (9 / 256 * c5) * rho)
    dc = jnp.where(far, (-0.375 * c3) * i3, 0.75 * c3 + rho * ((-81 / 128 * c3) + (15 / 256 * c3) * rho2))
    return a, da, b, c, dc


def _cross(u, v):
    return jnp.stack(
        [
            u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
            u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
            u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0],
        ],
        axis=-1,
    )


def _moment_columns(s, v):
    """The 16 source columns of a dd contraction: `[v, s·v, s ⊗ v (row-major), s (s·v)]`, `(N, 16)`."""
    sv = jnp.sum(s * v, axis=-1, keepdims=True)
    outer = (s[:, :, None] * v[:, None, :]).reshape(-1, 9)
    return jnp.concatenate([v, sv, outer, s * sv], axis=1)


def _dd_from_moments(g, y):
    """`Σ_β K (y − s_β)((y − s_β)·v_β)` for every target from `g = K @ _moment_columns(s, v)`."""
    p, q, r, w = g[:, :3], g[:, 3:4], g[:, 4:13].reshape(-1, 3, 3), g[:, 13:]
    return y * jnp.sum(y * p, axis=1, keepdims=True) - y * q - jnp.einsum("mkl,ml->mk", r, y) + w


def _ft_chunk(y, s, forces, torques, bead_radius, viscosity):
    """U and Ω of the `(m, 3)` targets `y` caused by F, T on the `(N, 3)` sources `s` (both centred alike)."""
    # r² from components, not `sum(d * d, axis=-1)` of an (m, N, 3) array: measured 2× faster for the whole product
    dx, dy, dz = (y[:, None, k] - s[None, :, k] for k in range(3))
    a, da, b, c, dc = ft_coefficients(dx * dx + dy * dy + dz * dz, bead_radius, viscosity)
    bc = b @ jnp.concatenate([torques, _cross(torques, s), forces, _cross(forces, s)], axis=1)
    u = _dd_from_moments(a @ _moment_columns(s, forces), y) + da @ forces + _cross(bc[:, 0:3], y) - bc[:, 3:6]
    w = _dd_from_moments(c @ _moment_columns(s, torques), y) + dc @ torques + _cross(bc[:, 6:9], y) - bc[:, 9:12]
    return u, w


def ft_products(x, forces, torques, bead_radius, viscosity, chunk_size=None):
    """Matrix-free FT mat-vec by matrix products: `(N,3)` F, T → `(N,3)` U, Ω; memory O(chunk_size · N).

    `chunk_size`: target beads per batch (`None`: `ft_chunk_size`). The last batch is padded with copies of the
    last bead (their rows are dropped). Each batch is centred on its own centroid (accuracy: module docstring).
    """
    n = x.shape[0]
    m = min(ft_chunk_size(n) if chunk_size is None else int(chunk_size), n)
    n_chunks = -(-n // m)
    pad = n_chunks * m - n
    targets = jnp.concatenate([x, jnp.broadcast_to(x[-1:], (pad, 3))]) if pad else x

    def one_chunk(xt):
        centre = jnp.mean(xt, axis=0)
        return _ft_chunk(xt - centre, x - centre, forces, torques, bead_radius, viscosity)

    u, w = jax.lax.map(one_chunk, targets.reshape(n_chunks, m, 3))
    return u.reshape(-1, 3)[:n], w.reshape(-1, 3)[:n]
