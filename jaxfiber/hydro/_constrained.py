r"""Bead motion under linear constraints on it, solved the way each level's mobility allows.

A flexible chain's non-slip bonds and held ends are rows $J$ `(m, 6N)` on the generalized velocities, kept as
their per-bead blocks (`jaxfiber.forces.BeadRows`). With generalized forces $f$ the constrained motion is
$u = u^\infty + M_{eff}(f + J^T\lambda)$ with $J u + c = 0$, i.e. $\lambda = -(J M_{eff} J^T)^{-1}(J u^{free} + c)$.
Nothing here forms the dense effective mobility or the dense $J$:

* diagonal mobility (free drain): $J M J^T$ of rows on consecutive bead pairs is block tridiagonal with 2×2
  blocks (`_banded`), bordered by the few other rows (held ends, a dense Schur complement of ≤ 12 rows): O(N);
* dense FT mobility $M$: $M J^T$ gathers the columns each row touches (O(N²)), one Cholesky of the `(m, m)`
  $J M J^T$;
* FTS grand mobility: stresslets $S$ and $\lambda$ from one SPD system of size 5N + m, the congruence
  $\mathrm{diag}(I, J)$ of the grand mobility (`grand_solve`);
* matrix-free levels: conjugate gradients on the same systems, each step one mobility product.

Dense solves go through `_linalg` (no batched LAPACK on CPU). Used inside time integration: a failed factorisation
or CG solve shows as non-finite values.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
from jaxtyping import Array, Float

from ..flow import LinearFlow
from ..forces import BeadRows, stack_apply, stack_transpose_apply
from ._banded import block_tridiagonal_solve
from ._basis import from_five
from ._linalg import spd_solve


class ConstrainedMotion(eqx.Module):
    r"""Bead motion under linear constraints on it (`AbstractHydrodynamics.solve_constrained`).

    Attributes:
        velocities: `(6N,)` absolute generalized velocities $[U; \Omega]$ (length/time, rad/time, field-major).
        multipliers: `(m,)` the Lagrange multipliers $\lambda$, one per constraint row, in the rows' order.
        forces: `(6N,)` the generalized forces the beads exert on the fluid, $f + J^T\lambda$ (force,
            force·length).
        stresslets: `(N, 3, 3)` hydrodynamic bead stresslets $S^H$ (force·length).
    """

    velocities: Float[Array, " 6n"]
    multipliers: Float[Array, " m"]
    forces: Float[Array, " 6n"]
    stresslets: Float[Array, "n 3 3"]


def imposed_velocities(flow: LinearFlow, x):
    r"""$[u^\infty(x_i); \Omega^\infty]$ `(6N,)`, field-major."""
    return jnp.concatenate([flow.velocity(x).reshape(-1), jnp.tile(flow.angular_velocity, x.shape[0])])


def no_rows(forces):
    return jnp.zeros((0,), forces.dtype)


def _symmetric(a):
    return 0.5 * (a + a.T)


def cg_tolerance(value, dtype):
    """A CG tolerance: the given one, or 1e-12 / ~50 ulp, whichever is larger, for the dtype."""
    return value if value is not None else max(1e-12, 50 * float(jnp.finfo(dtype).eps))


def cg_solve(operator_fn, b, example, rtol, atol, max_steps, throw=True):
    """Conjugate gradients for the SPD operator `operator_fn` (NaN instead of an error when `throw=False`)."""
    rtol = cg_tolerance(rtol, b.dtype)
    atol = cg_tolerance(atol, b.dtype)
    op = lx.FunctionLinearOperator(operator_fn, jax.eval_shape(lambda: example), lx.positive_semidefinite_tag)
    solver = lx.CG(rtol=rtol, atol=atol, max_steps=max_steps)
    sol = lx.linear_solve(op, b, solver, throw=throw)
    if throw:
        return sol.value
    return jnp.where(sol.result == lx.RESULTS.successful, sol.value, jnp.nan)


# --- diagonal mobility (free drain) ------------------------------------------------------------------------------


def _is_band(rows: BeadRows):
    """Rows that make a block-tridiagonal $J D J^T$ with 2×2 blocks: two rows on two consecutive beads a group."""
    return rows.width == 2 and rows.rows_per_group == 2


def _band_blocks(d, band: BeadRows, n):
    """Diagonal `(G, 2, 2)` and sub-diagonal `(G-1, 2, 2)` blocks of $J D J^T$ for diagonal mobility `d` `(6N,)`."""
    dd = d.reshape(2, n, 3)
    b = band.blocks  # (G, r, k, 2, 3)
    d_at = [jnp.moveaxis(dd[:, band._beads(j)], 0, 1) for j in range(2)]  # (G, 2, 3): mobility of bead j
    fc = [(f, c) for f in range(2) for c in range(3)]  # written out elementwise: one fused loop (see `_banded`)

    def gram(left, mob, right):  # Σ_fc left[g, r, f, c] mob[g, f, c] right[g, s, f, c] → (G', r, s)
        return sum(left[:, :, None, f, c] * (mob[:, None, None, f, c] * right[:, None, :, f, c]) for f, c in fc)

    diag = gram(b[:, :, 0], d_at[0], b[:, :, 0]) + gram(b[:, :, 1], d_at[1], b[:, :, 1])
    lower = gram(b[1:, :, 0], d_at[0][1:], b[:-1, :, 1])  # through the bead shared by groups g + 1 and g
    return diag, lower


def diagonal_constraint_solve(d, rows, rhs, n):
    r"""$\lambda$ of $J D J^T \lambda = $ `rhs` for diagonal `d` `(6N,)`, $J$ = `rows` stacked: the first band
    (`_is_band`) by block Cholesky (`_banded`), bordered by the other rows (a Schur complement of their few rows)."""
    sizes = [r.n_rows for r in rows]
    starts = [sum(sizes[:i]) for i in range(len(rows))]
    band_at = next((i for i, r in enumerate(rows) if _is_band(r)), None)
    others = [i for i in range(len(rows)) if i != band_at]
    rhs_o = jnp.concatenate([rhs[starts[i] : starts[i] + sizes[i]] for i in others]) if others else None
    j_o = jnp.concatenate([rows[i].dense(n) for i in others]) if others else None  # (m_o, 6N), m_o small
    if band_at is None:
        return _unpermute(spd_solve(j_o @ (d[:, None] * j_o.T), rhs_o), [], others, sizes)
    band = rows[band_at]
    rhs_b = rhs[starts[band_at] : starts[band_at] + sizes[band_at]]
    diag, lower = _band_blocks(d, band, n)
    if not others:
        return block_tridiagonal_solve(diag, lower, rhs_b)
    coupling = band.apply(d[:, None] * j_o.T)  # J_b D J_oᵀ (m_b, m_o)
    y = block_tridiagonal_solve(diag, lower, jnp.concatenate([rhs_b[:, None], coupling], axis=1))
    y_r, y_c = y[:, 0], y[:, 1:]
    schur = j_o @ (d[:, None] * j_o.T) - coupling.T @ y_c
    lam_o = spd_solve(_symmetric(schur), rhs_o - coupling.T @ y_r)
    return _unpermute(lam_o, [(band_at, y_r - y_c @ lam_o)], others, sizes)


def _unpermute(lam_o, placed, others, sizes):
    """Multipliers back in the rows' order: `placed` `[(index, λ)]`, the `others` (in order) from `lam_o`."""
    pieces, start = dict(placed), 0
    for i in others:
        pieces[i] = lam_o[start : start + sizes[i]]
        start += sizes[i]
    return jnp.concatenate([pieces[i] for i in range(len(sizes))])


# --- dense FT mobility, and FT as an operator ----------------------------------------------------------------------


def gathered_solve(m, u_inf, forces, rows, c):
    """Dense mobility `m` `(6N, 6N)`: $M J^T$ gathered, one Cholesky of $J M J^T$ (FT: no bead stresslets)."""
    n = forces.shape[0] // 6
    zero = jnp.zeros((n, 3, 3), forces.dtype)
    u_free = u_inf + m @ forces
    if not rows:
        return ConstrainedMotion(u_free, no_rows(forces), forces, zero)
    mj = jnp.concatenate([r.right_multiply(m) for r in rows], axis=1)  # M Jᵀ (6N, m)
    lam = -spd_solve(_symmetric(stack_apply(rows, mj)), stack_apply(rows, u_free) + c)
    return ConstrainedMotion(u_free + mj @ lam, lam, forces + stack_transpose_apply(rows, lam, n), zero)


def operator_solve(mv, u_inf, forces, rows, c, cg):
    """Mobility as a product `mv` (matrix-free FT): CG on $J M J^T$; `cg` = (rtol, atol, max_steps)."""
    n = forces.shape[0] // 6
    zero = jnp.zeros((n, 3, 3), forces.dtype)
    u_free = u_inf + mv(forces)
    if not rows:
        return ConstrainedMotion(u_free, no_rows(forces), forces, zero)
    a_mv = lambda lam: stack_apply(rows, mv(stack_transpose_apply(rows, lam, n)))  # noqa: E731
    rhs = -(stack_apply(rows, u_free) + c)
    lam = cg_solve(a_mv, rhs, rhs, *cg, throw=False)
    f = forces + stack_transpose_apply(rows, lam, n)
    return ConstrainedMotion(u_inf + mv(f), lam, f, zero)


# --- FTS grand mobility -----------------------------------------------------------------------------------------


def grand_solve(m_uu, m_su, m_ss, u_inf, e_inf, forces, rows, c):
    r"""Dense grand mobility blocks: $S$ and $\lambda$ from one Cholesky of size 5N + m (see
    `ForceTorqueStresslet.solve_constrained`), then $u = u^\infty + M_{uu} f + M_{us} S$."""
    n = forces.shape[0] // 6
    f = forces
    if not rows:
        s = spd_solve(m_ss, -e_inf - m_su @ f)
        lam = no_rows(forces)
    else:
        su_j = jnp.concatenate([r.right_multiply(m_su) for r in rows], axis=1)  # M_su Jᵀ (5N, m)
        uu_j = jnp.concatenate([r.right_multiply(m_uu) for r in rows], axis=1)  # M_uu Jᵀ (6N, m)
        k_mat = jnp.concatenate(
            [
                jnp.concatenate([m_ss, su_j], axis=1),
                jnp.concatenate([su_j.T, _symmetric(stack_apply(rows, uu_j))], axis=1),
            ]
        )
        rhs = jnp.concatenate([-e_inf - m_su @ f, -(stack_apply(rows, u_inf + m_uu @ f) + c)])
        sol = spd_solve(k_mat, rhs)
        s, lam = sol[: 5 * n], sol[5 * n :]
        f = f + stack_transpose_apply(rows, lam, n)
    u = u_inf + m_uu @ f + s @ m_su
    return ConstrainedMotion(u, lam, f, -from_five(s.reshape(n, 5)))


def grand_operator_solve(grand, u_inf, e_inf, forces, rows, c, cg):
    """Grand mobility as a product `grand(f, s)` → (M_uu f + M_us s, M_su f + M_ss s) (matrix-free FTS): CG on
    the same system as `grand_solve`; `cg` = (rtol, atol, max_steps)."""
    n = forces.shape[0] // 6
    u_f, e_f = grand(forces, jnp.zeros(5 * n, forces.dtype))
    f = forces
    if not rows:
        s = cg_solve(lambda v: grand(jnp.zeros_like(forces), v)[1], -e_inf - e_f, e_inf, *cg, throw=False)
        lam = no_rows(forces)
    else:

        def k_mv(z):
            u, e = grand(stack_transpose_apply(rows, z[5 * n :], n), z[: 5 * n])
            return jnp.concatenate([e, stack_apply(rows, u)])

        rhs = jnp.concatenate([-e_inf - e_f, -(stack_apply(rows, u_inf + u_f) + c)])
        sol = cg_solve(k_mv, rhs, rhs, *cg, throw=False)
        s, lam = sol[: 5 * n], sol[5 * n :]
        f = f + stack_transpose_apply(rows, lam, n)
    u = u_inf + grand(f, s)[0]
    return ConstrainedMotion(u, lam, f, -from_five(s.reshape(n, 5)))
