r"""The matrix-free FT and FTS mobility products as matrix products (issue 14).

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

**FTS** (`fts_products`). The stresslet couplings add six coefficient matrices from $r^2$ (`stresslet_coefficients`:
$G_1, G_2, H, P, Q, T$) and terms up to degree 4 in d: $G_1 d\,(d\cdot S\cdot d)$ in U, $Q\,dd\,(d\cdot S\cdot d)$ in
−E. Expanded by source moments these would need ~290 columns and cancel $(|y|+|s|)^4$ down to $r^4$: an error ~$\epsilon
(1 + 2L/r)^4$, ~1e-8 of a neighbour's contribution at 100 beads a chunk (estimated, not built). Instead the three
source-dependent scalars of a pair are formed first, elementwise on the chunk × N grid: $X = A\,(d\cdot F) +
G_1\,(d\cdot S\cdot d)$, $Y = C\,(d\cdot T)$, $Z = Q\,(d\cdot S\cdot d) - G_1\,(d\cdot F)$, so that U gets $\sum_\beta X
d$ (columns $[1, s]$), Ω $\sum_\beta Y d$ ($[1, s]$) and −E $\mathrm{sym}_0\sum_\beta Z\,dd$ ($[1, s, Y_m{:}ss]$); every
remaining term is at most quadratic in d and is expanded as above: $D_a F$, $D_c T$, $P S$ (3 + 3 + 5 columns), $B$ (T ×
d, F × d: 12), $G_2$ ($S d$ in U, $-\mathrm{sym}_0\, d\otimes F$ in −E: 16), $H$ ($(S d)\times d$ in Ω,
$\mathrm{sym}_0\, d\otimes(d\times T)$ in −E: 40), $T$ ($\mathrm{sym}_0\, d\otimes S d$ in −E: 28) — ten GEMMs, 124
columns per chunk, with the (−E) terms accumulated as a 3×3 tensor per target and projected on the basis $Y_m$ once
(`_basis`; $Y_m : M = Y_m : \mathrm{sym}_0 M$). The worst cancellation is then the FT one, $\epsilon (1 + 2L/r)^2$; a
pair with $d = 0$ gives exactly the self terms ($X = Y = Z = H = Q = T = 0$ there, $P = \tfrac{9}{10} c_3$).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._basis import basis

FT_CHUNK = ((128, None), (2047, 64), (None, 32))
"""`chunk_size=None` for the FT product: all N target beads at once for N ≤ 128, 64 for N < 2048, 32 beyond.
Measured (float64, 2-core CPU at a load of ~5, A/B in one process): N = 100 one chunk 0.13 ms vs 50 beads 0.15 ms;
N = 1000: 32 / 64 / 128 beads 12.1 / 11.1 / 9.9 ms (128 is faster but its error against the per-pair product,
3e-12, misses 1e-12: L ∝ chunk); N = 4000: 16 / 32 / 64 beads 249 / 178 / 178 ms (32: 1 MB per coefficient row
block). GEMMs of 3 columns run at 7–10 GFLOP/s against ~40 for 16 columns: the coefficient traffic bounds it."""


FTS_CHUNK = ((100, None), (None, 32))
"""`chunk_size=None` for the FTS product: all N target beads at once for N ≤ 100, 32 beyond. Measured (float64,
straight chain at 2.2a, 2-core CPU at a load of ~3, A/B in one process): N = 100 one chunk / 50 / 25 beads 0.35 /
0.37 / 0.42 ms (error against the per-pair product 4e-13 / 1e-13 / 2e-14); one chunk at N = 128: 1.0e-12, at
the limit; N = 1000: 16 / 32 / 64 / 128 beads 22 / 19 / 15 / 12 ms, errors 7e-14 / 2.4e-13 / 1.2e-12 /
3.1e-12; N = 4000: 16 / 32 / 64 beads 537 / 502 / 475 ms, errors (against chunks of 4) 3.9e-13 at 32, 1.4e-12
at 64. So 32 beads: the largest chunk that keeps 1e-12 with a margin up to N = 4000 (the −E and Ω entries of the
chunk's end beads carry the largest error: degree-2 terms, L ∝ chunk)."""


def fts_chunk_size(n_beads: int) -> int:
    """Target beads per batch of the FTS matrix-product mat-vec when `chunk_size` is `None` (see `FTS_CHUNK`)."""
    return _chunk_rule(FTS_CHUNK, n_beads)


def _chunk_rule(rule, n_beads):
    """The chunk size of `rule` (`((max_n, size), …)`, `None` = no limit / all beads) for `n_beads`."""
    for limit, size in rule:
        if limit is None or n_beads <= limit:
            return max(n_beads, 1) if size is None else size
    raise AssertionError("unreachable")


def ft_chunk_size(n_beads: int) -> int:
    """Target beads per batch of the FT matrix-product mat-vec when `chunk_size` is `None` (see `FT_CHUNK`)."""
    return _chunk_rule(FT_CHUNK, n_beads)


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
    m = ft_chunk_size(x.shape[0]) if chunk_size is None else int(chunk_size)
    return _by_chunks(lambda y, s: _ft_chunk(y, s, forces, torques, bead_radius, viscosity), x, m)


def _by_chunks(chunk_fn, x, chunk_size):
    """`chunk_fn(y, s)` for every batch of `chunk_size` target beads, `y` and all sources `s` centred on the batch's
    centroid; the last batch padded with copies of the last bead. Returns each output of `chunk_fn` as `(N, k)`."""
    n = x.shape[0]
    m = min(chunk_size, n)
    n_chunks = -(-n // m)
    pad = n_chunks * m - n
    targets = jnp.concatenate([x, jnp.broadcast_to(x[-1:], (pad, 3))]) if pad else x

    def one_chunk(xt):
        centre = jnp.mean(xt, axis=0)
        return chunk_fn(xt - centre, x - centre)

    outs = jax.lax.map(one_chunk, targets.reshape(n_chunks, m, 3))
    return tuple(o.reshape(n_chunks * m, -1)[:n] for o in outs)


# --- The FTS product: the stresslet couplings (U ← S, Ω ← S, −E ← F, T, S) added to the FT terms ----------------


def stresslet_coefficients(r2, bead_radius, viscosity):
    r"""The six pair-coefficient matrices `(G_1, G_2, H, P, Q, T)` of the stresslet blocks from squared distances.

    The coefficients of `_pair.fts_coefficients` divided by the powers of r that absorb r̂:
    $G_1 = g_1/r^3$, $G_2 = g_2/r$, $H = h/r^2$, $P = p$, $Q = q/r^4$, $T = t/r^2$, so that (d the pair
    displacement) $U \leftarrow S = G_1 d\,(d\cdot S\cdot d) + G_2 S d$, $\Omega \leftarrow S = H\,(S d)\times d$,
    $-E \leftarrow S = P S + \mathrm{sym}_0[Q\, dd\,(d\cdot S\cdot d) + T\, d\otimes S d]$ and the (−E) ← (F, T)
    rows their transposes. Units, with $c_n = c_1/a^{n-1}$, $c_1 = 1/(6\pi\eta a)$: $G_1$ in $c_5$ (times
    length³: $c_2$), $G_2$ and P in $c_3$, H and T in $c_5$ (times length²: $c_3$), Q in $c_7$ (times length⁴:
    $c_3$). Far branch (ρ ≥ 2) and overlap branch (ρ < 2) joined by `where` on the scalars only; the far forms
    see ρ ≥ 2 only (no overflow of $\rho^{-9}$ in float32 at small ρ), and $G_1$, H, Q, T (∝ 1/ρ, 1/ρ³ in the
    overlap, multiplied by d to the power 2 to 4) are 0 at r = 0: finite values and gradients there.
    """
    c3 = 1 / (6 * jnp.pi * viscosity * bead_radius**3)
    c5 = c3 / bead_radius**2
    c7 = c5 / bead_radius**2
    rho2 = r2 / bead_radius**2
    far = rho2 >= 4
    nonzero = rho2 > 0
    inv = jnp.sqrt(1 / jnp.where(nonzero, rho2, jnp.ones_like(rho2)))  # 1/ρ, safe at ρ = 0
    rho = rho2 * inv
    zero = jnp.zeros_like(rho2)
    near_inv = jnp.where(nonzero, inv, zero)
    near_i3 = near_inv * near_inv * near_inv
    f1 = jnp.where(far, inv, 0.5 * jnp.ones_like(rho2))  # 1/ρ of the far forms, 1/2 where they are not used
    f2 = f1 * f1
    f5 = f2 * f2 * f1
    f7 = f5 * f2
    g1 = jnp.where(far, c5 * f5 * (2.25 - 6 * f2), (3 / 64 * c5) * near_inv)
    g2 = jnp.where(far, (2.4 * c3) * f5, c3 * (0.45 - 0.1875 * rho))
    h = jnp.where(far, (2.25 * c5) * f5, c5 * ((27 / 64) * near_inv - (9 / 128) * rho))
    p = jnp.where(far, (1.8 * c3) * f5, c3 * (0.9 + rho * ((9 / 256) * rho2 - 0.5625)))
    q = jnp.where(far, c7 * f7 * (31.5 * f2 - 11.25), (-9 / 64 * c7) * near_i3 - (9 / 512 * c7) * near_inv)
    t = jnp.where(far, c5 * f5 * (4.5 - 18 * f2), c5 * ((9 / 128) * rho - (9 / 32) * near_inv))
    return g1, g2, h, p, q, t


def _sym5(basis5, a, b):
    """$Y_m : (a \\otimes b)$ row by row: `(k, 3)`, `(k, 3)` → `(k, 5)` (only the symmetric traceless part counts)."""
    return jnp.einsum("mij,ki,kj->km", basis5, a, b)


def _gemm(k, *columns):
    """`k @ [columns…]` split back into one block per column group (each `(N, c_i)`)."""
    out = k @ jnp.concatenate(columns, axis=1)
    edges = [0]
    for c in columns:
        edges.append(edges[-1] + c.shape[1])
    return [out[:, i:j] for i, j in zip(edges[:-1], edges[1:], strict=True)]


def _fts_matrices(y, s, forces, torques, tensor, bead_radius, viscosity):
    """The ten chunk × N matrices of `_fts_chunk`: `X, Y, Z` (source-dependent scalars) and `D_a, D_c, P, B, G_2,
    H, T` (pure coefficients); `tensor`: the `(N, 3, 3)` source stresslets."""
    d = [y[:, None, k] - s[None, :, k] for k in range(3)]
    r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]  # from components: see `_ft_chunk`
    a, da, b, c, dc = ft_coefficients(r2, bead_radius, viscosity)
    g1, g2, h, p, q, t = stresslet_coefficients(r2, bead_radius, viscosity)
    fd = sum(d[k] * forces[None, :, k] for k in range(3))
    td = sum(d[k] * torques[None, :, k] for k in range(3))
    sdd = sum(d[i] * d[j] * tensor[None, :, i, j] * (1 if i == j else 2) for i in range(3) for j in range(i, 3))
    return a * fd + g1 * sdd, c * td, q * sdd - g1 * fd, da, dc, p, b, g2, h, t


def _fts_chunk(y, s, forces, torques, stresslets5, bead_radius, viscosity):
    r"""U, Ω and −E (5-basis) of the `(m, 3)` targets `y` caused by F, T, S on the `(N, 3)` sources `s`.

    The terms of degree 3 and 4 in d are contracted per pair first (X, Y, Z: module docstring); every other term
    is at most quadratic in d and expanded by source moments, $\sum_\beta K\,(y - s)\otimes(\ldots)$ term by term.
    The (−E) terms are accumulated as a 3×3 tensor `m3` per target, projected on the basis once; moments already
    projected ($Y_m : s\otimes\ldots$) go straight into the 5-vector.
    """
    basis5 = basis(y.dtype)
    tensor = jnp.einsum("nm,mij->nij", stresslets5, basis5)  # (N, 3, 3) source stresslets
    x_mat, y_mat, z_mat, da, dc, p, b, g2, h, t = _fts_matrices(y, s, forces, torques, tensor, bead_radius, viscosity)
    ones = jnp.ones_like(s[:, :1])
    s_s = jnp.einsum("nij,nj->ni", tensor, s)  # S s
    s_cross = jnp.stack([_cross(s, tensor[:, :, k]) for k in range(3)], axis=2).reshape(-1, 9)  # s × (columns of S)
    s_x_t = _cross(s, torques)
    x0, x1 = _gemm(x_mat, ones, s)
    y0, y1 = _gemm(y_mat, ones, s)
    z0, z1, z_ss = _gemm(z_mat, ones, s, _sym5(basis5, s, s))
    bt, bts, bf, bfs = _gemm(b, torques, _cross(torques, s), forces, _cross(forces, s))
    g_s, g_ss, g_f, g_sf = _gemm(g2, stresslets5, s_s, forces, _sym5(basis5, s, forces))
    h_s, h_sx, h_ss, h_sss, h_t, h_sxt, h_st, h_ssxt = _gemm(
        h,
        stresslets5,
        s_cross,
        s_s,
        _cross(s_s, s),
        torques,
        s_x_t,
        (s[:, :, None] * torques[:, None, :]).reshape(-1, 9),
        _sym5(basis5, s, s_x_t),
    )
    t_s, t_ss, t_s5, t_sss = _gemm(
        t, stresslets5, s_s, (s[:, :, None] * stresslets5[:, None, :]).reshape(-1, 15), _sym5(basis5, s, s_s)
    )

    tensor_of = lambda v5: jnp.einsum("km,mij->kij", v5, basis5)  # (k, 5) → (k, 3, 3)
    apply = lambda m, v: jnp.einsum("kij,kj->ki", m, v)
    outer = lambda u, v: u[:, :, None] * v[:, None, :]
    # U: X d + D_a F + B T × d + G_2 S d
    u = y * x0 - x1 + da @ forces + _cross(bt, y) - bts + apply(tensor_of(g_s), y) - g_ss
    # Ω: Y d + D_c T + B F × d + H (S d) × d, with (S d) × d = (S y) × y + s × (S y) − (S s) × y + (S s) × s
    w = y * y0 - y1 + dc @ torques + _cross(bf, y) - bfs
    w = w + _cross(apply(tensor_of(h_s), y), y) + apply(h_sx.reshape(-1, 3, 3), y) - _cross(h_ss, y) + h_sss
    # −E: Z dd − G_2 d ⊗ F + H d ⊗ (d × T) + T d ⊗ S d (projected) + P S
    m3 = z0[:, :, None] * outer(y, y) - 2 * outer(y, z1) - outer(y, g_f)
    m3 = m3 + outer(y, _cross(y, h_t) - h_sxt) - _cross(y[:, None, :], h_st.reshape(-1, 3, 3))
    m3 = m3 + outer(y, apply(tensor_of(t_s), y) - t_ss)
    m3 = m3 - jnp.einsum("kin,njl,kl->kij", t_s5.reshape(-1, 3, 5), basis5, y)
    e = jnp.einsum("mij,kij->km", basis5, m3) + z_ss + g_sf + h_ssxt + t_sss + p @ stresslets5
    return u, w, e


def fts_products(x, forces, torques, stresslets5, bead_radius, viscosity, chunk_size=None):
    """Matrix-free grand-mobility mat-vec by matrix products; memory O(chunk_size · N).

    `x`: `(N, 3)` bead positions (length); `forces`, `torques`, `stresslets5`: `(N, 3)`, `(N, 3)`, `(N, 5)`
    generalized forces the beads exert on the fluid (force, force·length, force·length; S in the 5-basis of
    `_basis`). Returns `(N, 3)` U (length/time), `(N, 3)` Ω (1/time) and `(N, 5)` −E (1/time, 5-basis): the rows
    of `_assembly.fts_matrix` times `[F; T; S]`. `chunk_size`: target beads per batch (`None`: `fts_chunk_size`),
    batched as in `ft_products` (`_by_chunks`; accuracy: module docstring).
    """
    m = fts_chunk_size(x.shape[0]) if chunk_size is None else int(chunk_size)
    chunk = lambda y, s: _fts_chunk(y, s, forces, torques, stresslets5, bead_radius, viscosity)
    return _by_chunks(chunk, x, m)
