"""Dense assembly (nested vmap over bead pairs) and O(N)-memory matrix-free mat-vecs.

Layout of every generalized vector and matrix here is field-major, bead-major inside a field:
`[U_1, …, U_N, Ω_1, …, Ω_N, E_1, …, E_N]` with U, Ω 3-vectors and E (or S) 5-vectors in the basis of `_basis`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._pair import ft_apply, ft_block, fts_apply, fts_block

FT_FIELDS = (3, 3)
FTS_FIELDS = (3, 3, 5)


def _field_major(blocks, fields):
    """`(N, N, k, k)` pair blocks → `(kN, kN)` field-major matrix."""
    n = blocks.shape[0]
    offsets = [sum(fields[:i]) for i in range(len(fields))]
    rows = []
    for oi, ni in zip(offsets, fields, strict=True):
        row = []
        for oj, nj in zip(offsets, fields, strict=True):
            b = blocks[:, :, oi : oi + ni, oj : oj + nj]
            row.append(b.transpose(0, 2, 1, 3).reshape(n * ni, n * nj))
        rows.append(row)
    return jnp.block(rows)


def _pair_displacements(x):
    return x[:, None, :] - x[None, :, :]


def ft_matrix(x, bead_radius, viscosity):
    """Dense 6N×6N force–torque mobility (generalized RPY, overlap-regularised)."""
    blocks = jax.vmap(jax.vmap(lambda d: ft_block(d, bead_radius, viscosity)))(_pair_displacements(x))
    return _field_major(blocks, FT_FIELDS)


def fts_matrix(x, bead_radius, viscosity):
    """Dense 11N×11N grand mobility (generalized RPY, overlap-regularised)."""
    blocks = jax.vmap(jax.vmap(lambda d: fts_block(d, bead_radius, viscosity)))(_pair_displacements(x))
    return _field_major(blocks, FTS_FIELDS)


AUTO_CHUNK_PAIRS = 32768
"""`chunk_size=None` takes min(128, max(8, AUTO_CHUNK_PAIRS // N)) target beads per batch: the per-pair temporaries
of a batch then stay near cache size (measured, FTS on a 2-core CPU: N = 1000 / 2000 / 4000 1.6–1.9× faster than
batches of 128; N ≤ 300 unchanged; FT insensitive)."""


def auto_chunk_size(n_beads: int) -> int:
    """Target beads per batch of the matrix-free mat-vec when `chunk_size` is `None`."""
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
    """Matrix-free FT mat-vec: `(N,3), (N,3)` forces and torques → `(N,3), (N,3)` velocities, angular velocities."""
    fn = lambda d, f, t: ft_apply(d, bead_radius, viscosity, f, t)
    return _rowwise(fn, x, (forces, torques), chunk_size)


def fts_apply_all(x, forces, torques, stresslets5, bead_radius, viscosity, chunk_size):
    """Matrix-free grand-mobility mat-vec: (F, T, S) per bead → (U, Ω, −E) per bead, S and E as 5-vectors."""
    fn = lambda d, f, t, s: fts_apply(d, bead_radius, viscosity, f, t, s)
    return _rowwise(fn, x, (forces, torques, stresslets5), chunk_size)
