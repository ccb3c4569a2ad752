"""Dense assembly (elementwise over `(N, N)` pair fields) and O(N)-memory matrix-free mat-vecs.

The FT and FTS mat-vecs are computed by matrix products of scalar pair-coefficient matrices (`_products`, issue 14);
their per-pair references (`ft_apply_all_pairwise`, `fts_apply_all_pairwise`) vmap the pair vector forms of `_pair`
(`_rowwise`).

Layout of every generalized vector and matrix here is field-major, bead-major inside a field:
`[U_1, …, U_N, Ω_1, …, Ω_N, E_1, …, E_N]` with U, Ω 3-vectors and E (or S) 5-vectors in the basis of `_basis`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._pair import ft_apply, fts_apply, fts_coefficients, fts_fields, geometry_fields
from ._products import ft_products, fts_products

FT_FIELDS = (3, 3)
FTS_FIELDS = (3, 3, 5)


def pair_fields(x, bead_radius, viscosity):
    """Per-pair fields of all bead pairs as `(N, N)` arrays ($d_{\\alpha\\beta} = x_\\alpha - x_\\beta$).

    Returns the unit-vector components `(ex, ey, ez)` and the coefficients of `_pair.fts_coefficients`; every entry
    of every pair block is a short elementwise expression of these (`_pair.fts_fields`).
    """
    d = [x[:, None, k] - x[None, :, k] for k in range(3)]
    e, rho = geometry_fields(*d, bead_radius)
    return e, fts_coefficients(rho, bead_radius, viscosity)


def _block(rows):
    """Entries `rows[i][j]` (each `(N, N)` over pairs α, β, or `None` for zero) → the `(k_i N, k_j N)` field block.

    One stack, so XLA writes the block in a single fused loop straight into bead-major order (row k_i α + i).
    """
    like = next(v for row in rows for v in row if v is not None)
    n = like.shape[0]
    rows = [[jnp.zeros_like(like) if v is None else v for v in row] for row in rows]
    stacked = jnp.stack([jnp.stack(row, axis=-1) for row in rows], axis=1)  # (N, k_i, N, k_j)
    return stacked.reshape(n * len(rows), n * len(rows[0]))


def _assemble(grid):
    """A grid of blocks → one matrix, each block written in place into a zero matrix.

    Measured (N = 400, FTS, one thread) ~1.4× faster than `jnp.block`, whose nested concatenations XLA copies.
    """
    heights = [row[0].shape[0] for row in grid]
    widths = [b.shape[1] for b in grid[0]]
    out = jnp.zeros((sum(heights), sum(widths)), grid[0][0].dtype)
    r0 = 0
    for row, h in zip(grid, heights, strict=True):
        c0 = 0
        for b, w in zip(row, widths, strict=True):
            out = jax.lax.dynamic_update_slice(out, b, (r0, c0))
            c0 += w
        r0 += h
    return out


def _split(rows, row_sizes, col_sizes):
    """Entry rows of a multi-field block → the grid of single-field blocks."""
    grid, r0 = [], 0
    for nr in row_sizes:
        c0, grid_row = 0, []
        for nc in col_sizes:
            grid_row.append(_block([row[c0 : c0 + nc] for row in rows[r0 : r0 + nr]]))
            c0 += nc
        grid.append(grid_row)
        r0 += nr
    return grid


_FIELDS = {"uu": ((3, 3), (3, 3)), "us": ((3, 3), (5,)), "su": ((5,), (3, 3)), "ss": ((5,), (5,))}


def fts_blocks(x, bead_radius, viscosity, blocks=("uu", "us", "su", "ss")):
    """Field blocks of the grand mobility: `{"uu": (6N, 6N), "us": (6N, 5N), "su": (5N, 6N), "ss": (5N, 5N)}`.

    Only the requested blocks are formed. Each entry of the 11×11 pair block is an elementwise expression of
    `(N, N)` arrays, stacked straight into the field-major order: no per-pair small matrices, no transposes.
    """
    e, k = pair_fields(x, bead_radius, viscosity)
    return fts_blocks_from_fields(fts_fields(e, k, blocks), blocks)


def fts_blocks_from_fields(fields, blocks):
    """`fts_blocks` from the entry rows of `_pair.fts_fields`."""
    return {name: _assemble(_split(fields[name], *_FIELDS[name])) for name in blocks}


def ft_matrix(x, bead_radius, viscosity):
    """Dense 6N×6N force–torque mobility (generalized RPY, overlap-regularised)."""
    return fts_blocks(x, bead_radius, viscosity, ("uu",))["uu"]


def fts_matrix(x, bead_radius, viscosity):
    """Dense 11N×11N grand mobility (generalized RPY, overlap-regularised)."""
    e, k = pair_fields(x, bead_radius, viscosity)
    f = fts_fields(e, k)
    rows = [f["uu"][r] + f["us"][r] for r in range(6)] + [f["su"][r] + f["ss"][r] for r in range(5)]
    return _assemble(_split(rows, FTS_FIELDS, FTS_FIELDS))


def field_matvec(rows, columns):
    """`Σ_β Σ_j rows[i][j](α, β) · columns[j](β)` as an `(N, k)` array: `(N, N)` entries, `(N,)` columns.

    The dense block-times-vector product without forming the block: one fused multiply–reduce for all k row
    components (stacked on a middle axis, measured 2× faster than one reduction per component at N = 100).
    """
    terms = []
    for row in rows:
        products = [v * c[None, :] for v, c in zip(row, columns, strict=True) if v is not None]
        terms.append(sum(products[1:], products[0]))
    return jnp.sum(jnp.stack(terms, axis=1), axis=2)


AUTO_CHUNK_PAIRS = 32768
"""For the per-pair reference products (`ft_apply_all_pairwise`, `fts_apply_all_pairwise`): `chunk_size=None` takes
min(128, max(8, AUTO_CHUNK_PAIRS // N)) target beads per batch: the per-pair temporaries of a batch then stay near
cache size (measured, FTS on a 2-core CPU: N = 1000 / 2000 / 4000 1.6–1.9× faster than
batches of 128; N ≤ 300 unchanged; FT insensitive)."""


def auto_chunk_size(n_beads: int) -> int:
    """Target beads per batch of the per-pair reference mat-vecs when `chunk_size` is `None`."""
    return min(128, max(8, AUTO_CHUNK_PAIRS // max(n_beads, 1)))


def _rowwise(pair_fn, x, sources, chunk_size):
    """Σ_β pair_fn(x_α − x_β, sources_β) for every α; memory O(chunk_size · N) (`None`: `auto_chunk_size`)."""
    if chunk_size is None:
        chunk_size = auto_chunk_size(x.shape[0])

    def one_target(xa):
        out = jax.vmap(lambda xb, *src: pair_fn(xa - xb, *src))(x, *sources)
        return tuple(o.sum(axis=0) for o in out)

    return jax.lax.map(one_target, x, batch_size=min(chunk_size, x.shape[0]))


def ft_apply_all(x, forces, torques, bead_radius, viscosity, chunk_size):
    """Matrix-free FT mat-vec: `(N,3), (N,3)` forces and torques → `(N,3), (N,3)` velocities, angular velocities.

    By matrix products (`_products.ft_products`; chunk_size = target beads per batch, `None`:
    `_products.ft_chunk_size`). Measured against `ft_apply_all_pairwise` in `benchmarks/bench_mobility.py`.
    """
    return ft_products(x, forces, torques, bead_radius, viscosity, chunk_size)


def ft_apply_all_pairwise(x, forces, torques, bead_radius, viscosity, chunk_size):
    """The per-pair FT mat-vec (`_pair.ft_apply` vmapped over sources): the reference of `ft_apply_all`."""
    fn = lambda d, f, t: ft_apply(d, bead_radius, viscosity, f, t)
    return _rowwise(fn, x, (forces, torques), chunk_size)


def fts_apply_all(x, forces, torques, stresslets5, bead_radius, viscosity, chunk_size):
    """Matrix-free grand-mobility mat-vec: (F, T, S) per bead → (U, Ω, −E) per bead, S and E as 5-vectors.

    By matrix products (`_products.fts_products`; chunk_size = target beads per batch, `None`:
    `_products.fts_chunk_size`). Measured against `fts_apply_all_pairwise` in `benchmarks/bench_mobility.py`.
    """
    return fts_products(x, forces, torques, stresslets5, bead_radius, viscosity, chunk_size)


def fts_apply_all_pairwise(x, forces, torques, stresslets5, bead_radius, viscosity, chunk_size):
    """The per-pair FTS mat-vec (`_pair.fts_apply` vmapped over sources): the reference of `fts_apply_all`."""
    fn = lambda d, f, t, s: fts_apply(d, bead_radius, viscosity, f, t, s)
    return _rowwise(fn, x, (forces, torques, stresslets5), chunk_size)
