r"""Dense symmetric positive definite solves that stay safe under `jax.vmap` on CPU.

Why this module exists: jaxlib 0.10's CPU LAPACK kernels (Cholesky `potrf`, triangular solve `trsm`, LU `getrf`)
split a *batched* call into chunks, queue them on XLA's intra-op thread pool and block until they finish. XLA's
thunk executor runs independent operations of one program concurrently on that same pool, so as soon as a program
holds as many independent batched factorisations as the pool has threads (2 on a 2-core machine), every worker is
blocked waiting for chunks that no free worker can run: the process hangs at 0 % CPU in `block_until_ready`
(stacks in `jax::ParallelBatchMap` / `CholeskyFactorization`). It is a race, so it strikes some programs and not
others: a `vmap` over saved states of a flexible FTS fiber hung reproducibly once the stresslet block was factored
in one place and the linear response in another. `tests/test_linalg.py` reproduces the hang with plain jax in a
subprocess and checks these functions do not hang.

The functions here never issue a batched LAPACK call on CPU. Under `vmap` their batching rules
(`jax.custom_batching.custom_vmap`) loop over the batch (`lax.map`: one unbatched LAPACK call per member, which
does not use the pool); a batch of right-hand sides against one factor becomes the columns of a single solve. On
other platforms (GPU) the native batched kernels are used (`lax.platform_dependent`). Derivatives of every order
and reverse mode work: triangular solves are `lax.custom_linear_solve` (transposable, differentiated through the
triangular mat-vec), the Cholesky factor has the standard JVP $\dot L = L\,\Phi(L^{-1}\dot A L^{-T})$, and
`spd_solve` differentiates as $d(A^{-1}b) = A^{-1}(db - dA\,x)$ reusing one factor.

All functions are dtype-preserving; shapes `a (n, n)`, `b (n,)` or `(n, k)`.
"""

from __future__ import annotations

import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import lineax as lx
from jax.custom_batching import custom_vmap
from lineax.internal import pack_structures, ravel_vector, unravel_solution


def _lax_cholesky(a):
    return jax.lax.linalg.cholesky(a, symmetrize_input=False)


def _lax_trsm(lower_factor, b, transpose):
    return jax.lax.linalg.triangular_solve(lower_factor, b, left_side=True, lower=True, transpose_a=transpose)


def _batched(custom_fn, lax_fn, axis_size, in_batched, *args):
    """Batching rule: a loop of unbatched calls on CPU, the native batched kernel elsewhere."""
    in_axes = tuple(0 if b else None for b in in_batched)

    def native(*xs):
        return jax.vmap(lax_fn, in_axes=in_axes, axis_size=axis_size)(*xs)

    def loop(*xs):
        batched = [x for x, b in zip(xs, in_batched, strict=True) if b]

        def one(members):
            it = iter(members)
            # The custom function again (not the lax one), so an enclosing vmap dispatches to this rule too.
            return custom_fn(*[next(it) if b else x for x, b in zip(xs, in_batched, strict=True)])

        return jax.lax.map(one, batched)

    out = jax.lax.platform_dependent(*args, cpu=loop, default=native)
    return out, jax.tree.map(lambda _: True, out)


@custom_vmap
def _cholesky(a):
    return _lax_cholesky(a)


@_cholesky.def_vmap
def _cholesky_vmap(axis_size, in_batched, a):
    return _batched(_cholesky, _lax_cholesky, axis_size, in_batched, a)


def _as_columns(solve, b, axis_size):
    """One factor, a batch of right-hand sides `b` `(B, n, ...)`: solved as the columns of one `(n, B·…)` solve."""
    z = solve(jnp.moveaxis(b, 0, -1).reshape(b.shape[1], -1)).reshape(*b.shape[1:], axis_size)
    return jnp.moveaxis(z, -1, 0), True


def _trsm_solver(transpose):
    def lax_fn(lower_factor, b):
        return _lax_trsm(lower_factor, b, transpose)

    @custom_vmap
    def solve(lower_factor, b):
        return lax_fn(lower_factor, b)

    @solve.def_vmap
    def rule(axis_size, in_batched, lower_factor, b):
        if not in_batched[0]:
            return _as_columns(lambda r: solve(lower_factor, r), b, axis_size)
        return _batched(solve, lax_fn, axis_size, in_batched, lower_factor, b)

    return solve


_trsm, _trsm_transposed = _trsm_solver(False), _trsm_solver(True)


def triangular_solve(lower_factor, b, transpose: bool = False):
    """Solve $L z = b$ (or $L^T z = b$ with `transpose=True`) for lower-triangular `lower_factor`.

    `b` is `(n,)` or `(n, k)`. Differentiable in both arguments, to any order, in forward and reverse mode.
    """
    vec = b.ndim == 1
    bb = b[:, None] if vec else b
    factor = jax.lax.stop_gradient(lower_factor)  # the solves are never differentiated: matvec carries dL
    solve, solve_t = (_trsm_transposed, _trsm) if transpose else (_trsm, _trsm_transposed)
    z = jax.lax.custom_linear_solve(
        (lambda v: lower_factor.T @ v) if transpose else (lambda v: lower_factor @ v),
        bb,
        solve=lambda _, r: solve(factor, r),
        transpose_solve=lambda _, r: solve_t(factor, r),
    )
    return z[:, 0] if vec else z


@jax.custom_jvp
def cholesky(a):
    """Lower Cholesky factor of symmetric positive definite `a` (NaN where it is not SPD, like `jnp.linalg`)."""
    return _cholesky(a)


@cholesky.defjvp
def _cholesky_jvp(primals, tangents):
    (a,), (da,) = primals, tangents
    lower = cholesky(a)
    x = triangular_solve(lower, triangular_solve(lower, da).T).T  # L⁻¹ dA L⁻ᵀ
    phi = jnp.tril(x) - 0.5 * jnp.diag(jnp.diagonal(x))
    return lower, lower @ phi


def cho_solve(lower_factor, b):
    """Solve $L L^T z = b$ for a lower Cholesky factor $L$ (`b` a vector or a matrix of columns).

    Two triangular solves; measured ~100× faster on CPU than `jax.scipy.linalg.cho_solve` for many right-hand
    sides at these sizes (jax 0.10).
    """
    return triangular_solve(lower_factor, triangular_solve(lower_factor, b), transpose=True)


@jax.custom_jvp
def spd_solve(a, b):
    """Solve $A z = b$ for symmetric positive definite `a` (Cholesky); NaN where `a` is not SPD."""
    return cho_solve(cholesky(a), b)


@spd_solve.defjvp
def _spd_solve_jvp(primals, tangents):
    # d(A⁻¹b) = A⁻¹(db − dA·x), reusing one factor: under jacfwd/vmap the tangents then batch as extra
    # right-hand sides of one triangular solve instead of batched factorisations (measured ~10× faster on CPU).
    a, b = primals
    da, db = tangents
    lower = cholesky(a)
    x = cho_solve(lower, b)
    return x, cho_solve(lower, db - da @ x)


# --- LU, for the Newton iterations of the implicit time integrators (through lineax) -----------------------------


@custom_vmap
def _lu_factor(a):
    return jax.scipy.linalg.lu_factor(a)


@_lu_factor.def_vmap
def _lu_factor_vmap(axis_size, in_batched, a):
    return _batched(_lu_factor, jax.scipy.linalg.lu_factor, axis_size, in_batched, a)


def _lu_solver(trans):
    def lax_fn(lu, piv, b):
        return jax.scipy.linalg.lu_solve((lu, piv), b, trans=trans)

    @custom_vmap
    def solve(lu, piv, b):
        return lax_fn(lu, piv, b)

    @solve.def_vmap
    def rule(axis_size, in_batched, lu, piv, b):
        if not (in_batched[0] or in_batched[1]):
            return _as_columns(lambda r: solve(lu, piv, r), b, axis_size)
        return _batched(solve, lax_fn, axis_size, in_batched, lu, piv, b)

    return solve


_LU_SOLVE = {0: _lu_solver(0), 1: _lu_solver(1)}


def lu_factor(a):
    """`jax.scipy.linalg.lu_factor` (`(lu, pivots)`) without batched LAPACK calls on CPU. Not differentiable."""
    return _lu_factor(jax.lax.stop_gradient(a))


def _lu_matvec(lu, piv, v, trans):
    """$A v$ (or $A^T v$) from the factors of $A = P L U$: two triangular products and a permutation, O(n²)."""
    n = lu.shape[0]
    lower = jnp.tril(lu, -1) + jnp.eye(n, dtype=lu.dtype)
    upper = jnp.triu(lu)
    perm = jax.lax.linalg.lu_pivots_to_permutation(piv, n)
    if trans:  # Aᵀv = Uᵀ Lᵀ (Pᵀ v)
        return upper.T @ (lower.T @ v[perm])
    return (lower @ (upper @ v))[jnp.argsort(perm)]


def lu_solve(lu_and_pivots, b, trans: int = 0):
    """`jax.scipy.linalg.lu_solve` without batched LAPACK calls on CPU.

    Differentiable in `b` to any order, in forward and reverse mode (a `lax.custom_linear_solve`, transposed by the
    solve with the transposed factors); the factors are constants (`lu_factor` is not differentiable).
    """
    lu, piv = jax.lax.stop_gradient(lu_and_pivots[0]), lu_and_pivots[1]
    return jax.lax.custom_linear_solve(
        lambda v: _lu_matvec(lu, piv, v, trans),
        b,
        solve=lambda _, r: _LU_SOLVE[trans](lu, piv, r),
        transpose_solve=lambda _, r: _LU_SOLVE[1 - trans](lu, piv, r),
    )


class LoopBatchedLU(lx.LU):
    """`lineax.LU` whose factorisation and solves never issue batched LAPACK calls on CPU (see the module notes).

    The linear solver of the Newton iterations of the implicit integrators (`integrate.SolverEntry.make`), so that a
    `vmap` over runs (a sweep) of `kvaerno5` cannot hang the CPU runtime either. Same results as `lineax.LU`.
    """

    def init(self, operator, options):
        del options
        if operator.in_size() != operator.out_size():
            raise ValueError("`LoopBatchedLU` may only be used for linear solves with square matrices")
        return lu_factor(operator.as_matrix()), pack_structures(operator), eqxi.Static(False)

    def compute(self, state, vector, options):
        del options
        lu_and_piv, packed_structures, transpose = state
        vector = ravel_vector(vector, packed_structures)
        lu, piv = lu_and_piv
        solution = _LU_SOLVE[1 if transpose.value else 0](lu, piv, vector)
        return unravel_solution(solution, packed_structures), lx.RESULTS.successful, {}
