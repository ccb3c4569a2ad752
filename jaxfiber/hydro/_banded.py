r"""Symmetric positive definite block-tridiagonal solves with 2×2 blocks (block Cholesky by `lax.scan`).

The free-drain constraint matrix $J M J^T$ of a bead chain couples each non-slip bond's two rows only to its
neighbouring bonds' (the mobility is diagonal, a bond touches two beads): block tridiagonal with 2×2 blocks
$A_{ii}$, $A_{i+1,i}$. Block elimination in order, $S_0 = A_{00}$, $S_i = A_{ii} - A_{i,i-1} S_{i-1}^{-1}
A_{i-1,i}$ (the pivots: Schur complements of an SPD matrix, so SPD; no pivoting needed), then forward and backward
substitution: O(P) work as three `lax.scan`s of P steps over 2×2 blocks written out elementwise, no LAPACK call
(nothing to deadlock under `vmap`, see `_linalg`).

Measured against cyclic (odd–even) reduction in vectorised levels (single-threaded CPU, jax 0.10): the scans are
4–10× faster at P = 9 … 999 (0.03 against 0.09–0.5 ms): a scan step of a few fused 2×2 operations costs tens of
nanoseconds, a reduction level a dozen kernel launches. Derivatives do not go through the scans: the solve is a
`lax.custom_linear_solve` of the block-tridiagonal product (symmetric), so forward and reverse mode differentiate it
implicitly, $d(A^{-1}b) = A^{-1}(db - dA\,z)$, each at the price of one more pair of substitutions (reverse mode
through the scans themselves measured 5× slower than reduction at P = 999). A pivot that is not positive definite
(the matrix is not SPD) makes the answer NaN, like a failed Cholesky.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _inverse_2x2(a):
    """Inverses of SPD `(..., 2, 2)` blocks in closed form; NaN where a block is not positive definite."""
    p, r, s = a[..., 0, 0], 0.5 * (a[..., 0, 1] + a[..., 1, 0]), a[..., 1, 1]
    det = p * s - r * r
    det = jnp.where((det > 0) & (p > 0), det, jnp.nan)
    return jnp.stack([jnp.stack([s, -r], -1), jnp.stack([-r, p], -1)], -2) / det[..., None, None]


def _mm(a, b):
    """`(..., 2, 2)` @ `(..., 2, c)`, written out elementwise (fuses; a 2×2 `dot` is a kernel of its own)."""
    return a[..., :, 0, None] * b[..., None, 0, :] + a[..., :, 1, None] * b[..., None, 1, :]


def _t(a):
    return jnp.swapaxes(a, -1, -2)


def _factor(diag, below):
    """Inverse pivots $S_i^{-1}$ and multipliers $A_{i,i-1}S_{i-1}^{-1}$ (`(P, 2, 2)` each); `below[0]` = 0."""

    def step(inv_prev, row):
        d, low = row
        mult = _mm(low, inv_prev)
        inv = _inverse_2x2(d - _mm(mult, _t(low)))
        return inv, (inv, mult)

    _, (inv, mult) = jax.lax.scan(step, jnp.zeros_like(diag[0]), (diag, below))
    return inv, mult


def _substitute(inv, mult, below, b):
    """$A^{-1} b$ for `b` `(P, 2, c)` from the factors: forward, then backward substitution."""

    def forward(y_prev, row):
        m, bi = row
        y = bi - _mm(m, y_prev)
        return y, y

    zero = jnp.zeros_like(b[0])
    _, y = jax.lax.scan(forward, zero, (mult, b))
    above = _t(jnp.concatenate([below[1:], jnp.zeros_like(below[:1])]))  # A_{i,i+1}

    def backward(x_next, row):
        inv_i, y_i, up = row
        x = _mm(inv_i, y_i - _mm(up, x_next))
        return x, x

    _, x = jax.lax.scan(backward, zero, (inv, y, above), reverse=True)
    return x


def _matvec(diag, below, z):
    """$A z$ for `z` `(P, 2, c)` (`below[0]` = 0)."""
    above = _t(jnp.concatenate([below[1:], jnp.zeros_like(below[:1])]))
    zero = jnp.zeros_like(z[:1])
    return _mm(diag, z) + _mm(below, jnp.concatenate([zero, z[:-1]])) + _mm(above, jnp.concatenate([z[1:], zero]))


def block_tridiagonal_solve(diag, lower, rhs):
    """Solve $A z = b$ for SPD block-tridiagonal $A$ with 2×2 blocks (see module docstring).

    Args:
        diag: `(P, 2, 2)` diagonal blocks $A_{ii}$ (their symmetric part is used).
        lower: `(P-1, 2, 2)` sub-diagonal blocks $A_{i+1,i}$ (the super-diagonal ones are their transposes).
        rhs: `(2P,)` or `(2P, c)` right-hand sides, rows in block order.

    Returns:
        $z$, shaped like `rhs`. Dtype follows the inputs. NaN where $A$ is not positive definite. Differentiable in
        every argument (forward and reverse mode), batches under `vmap`.
    """
    p = diag.shape[0]
    diag = 0.5 * (diag + _t(diag))  # the symmetric part defines the matrix (factor and product alike)
    below = jnp.concatenate([jnp.zeros_like(diag[:1]), lower])  # row i's coupling to i − 1
    inv, mult = _factor(jax.lax.stop_gradient(diag), jax.lax.stop_gradient(below))
    below_c = jax.lax.stop_gradient(below)
    b = rhs.reshape(p, 2, -1)
    z = jax.lax.custom_linear_solve(
        lambda v: _matvec(diag, below, v),
        b,
        solve=lambda _, r: _substitute(inv, mult, below_c, r),
        symmetric=True,
    )
    return z.reshape(rhs.shape)
