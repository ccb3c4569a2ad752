r"""Constraint Jacobians kept as their per-bead blocks: rows that each touch a few consecutive beads.

A holonomic constraint on a bead chain touches few beads: a non-slip bond its two beads, a held end its one bead.
Its Jacobian $J$ `(rows, 6N)` (columns in the field-major layout of the generalized velocities: the N bead
translations, then the N lab-frame rotations) is then stored as `BeadRows`: groups $g = 0 … G-1$ of $r$ rows each,
group $g$ acting on the $k$ consecutive beads `start + g`, …, `start + g + k - 1` through the blocks
`blocks[g, row, j, field, component]` (field 0: translation, 1: rotation). $J v$ and $J^T\lambda$ are then O(N)
gathers and scatters (static slices, no index arrays), and products with a dense mobility gather its columns
instead of multiplying by a mostly-zero matrix. `dense` gives the `(rows, 6N)` matrix.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float


class BeadRows(eqx.Module):
    """Rows of a constraint Jacobian on `k` consecutive beads per group (see module docstring).

    Attributes:
        blocks: `(G, r, k, 2, 3)`: group, row, bead of the group, field (translation, rotation), component. Units
            of the constraint per unit displacement (per length for translations, per rad for rotations).
        start: the first bead of group 0 (static).
    """

    blocks: Float[Array, "g r k 2 3"]
    start: int = eqx.field(static=True)

    @property
    def n_groups(self) -> int:
        return self.blocks.shape[0]

    @property
    def rows_per_group(self) -> int:
        return self.blocks.shape[1]

    @property
    def width(self) -> int:
        """Beads per group, `k`."""
        return self.blocks.shape[2]

    @property
    def n_rows(self) -> int:
        return self.blocks.shape[0] * self.blocks.shape[1]

    def _beads(self, j):
        """Static slice of the beads that bead `j` of each group is."""
        return slice(self.start + j, self.start + j + self.n_groups)

    def _terms(self):
        """The static (bead of group, field, component) triples, one per Jacobian entry of a row."""
        return [(j, f, c) for j in range(self.width) for f in range(2) for c in range(3)]

    # The products are written as sums of broadcast products over the 6k entries of a row instead of einsums:
    # XLA fuses them into one loop over the output, where an einsum becomes a batched matmul with a 6-long inner
    # dimension behind a transposed copy of its operand (measured at N = 160, FT: J M 2.2 ms against 8–11 ms).

    def apply(self, v):
        """$J v$ `(G r,)` for generalized velocities `v` `(6N,)` (field-major) or `(6N, q)` columns → `(G r, q)`."""
        n = v.shape[0] // 6
        vv = v.reshape(2, n, 3, -1)
        b = self.blocks
        out = sum(b[:, :, j, f, c][:, :, None] * vv[f, self._beads(j), c][:, None, :] for j, f, c in self._terms())
        return out.reshape(self.n_rows, *v.shape[1:])

    def transpose_apply(self, lam, n_beads: int):
        """$J^T\\lambda$ `(6N,)` for multipliers `lam` `(G r,)` (or `(G r, q)` → `(6N, q)`)."""
        lam_g = lam.reshape(self.n_groups, self.rows_per_group, -1)
        out = 0
        for j in range(self.width):
            b = jnp.moveaxis(self.blocks[:, :, j], 0, 2)  # (r, 2, G, 3)
            part = sum(b[k][..., None] * lam_g[None, :, None, k] for k in range(self.rows_per_group))  # (2, G, 3, q)
            before = self.start + j
            out = out + jnp.pad(part, ((0, 0), (before, n_beads - before - self.n_groups), (0, 0), (0, 0)))
        return out.reshape(6 * n_beads, *lam.shape[1:])

    def right_multiply(self, m):
        """$M J^T$ `(p, G r)` for a matrix `m` `(p, 6N)`: the columns of `m` each row touches, gathered."""
        p, n = m.shape[0], m.shape[1] // 6
        mm = m.reshape(p, 2, n, 3)
        b = self.blocks
        out = sum(mm[:, f, self._beads(j), c][:, :, None] * b[None, :, :, j, f, c] for j, f, c in self._terms())
        return out.reshape(p, self.n_rows)

    def dense(self, n_beads: int):
        """$J$ as a dense `(G r, 6N)` matrix (same layout as `apply`)."""
        eye = jnp.eye(self.n_rows, dtype=self.blocks.dtype)
        return self.transpose_apply(eye, n_beads).T


def stack_apply(rows, v):
    """$J v$ of several `BeadRows` stacked in order, `(Σ G r,)` (or with columns)."""
    return jnp.concatenate([r.apply(v) for r in rows])


def stack_transpose_apply(rows, lam, n_beads: int):
    """$J^T\\lambda$ of several `BeadRows` stacked in order (`lam` split row block by row block)."""
    out, start = 0, 0
    for r in rows:
        out = out + r.transpose_apply(lam[start : start + r.n_rows], n_beads)
        start += r.n_rows
    return out
