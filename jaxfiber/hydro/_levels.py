r"""The three levels of hydrodynamic fidelity behind one interface.

* `FreeDrain`: Stokes drag per bead, $U = u^\infty(x) + F/(6\pi\eta a)$, $\Omega = \Omega^\infty + T/(8\pi\eta a^3)$,
  each bead carrying the Einstein stresslet $(20/3)\pi\eta a^3 E$.
* `ForceTorque` ("FT"): the 6N×6N generalized Rotne–Prager–Yamakawa force–torque mobility; strain enters only through
  $u^\infty(x_i)$; beads carry no stresslet.
* `ForceTorqueStresslet` ("FTS"): the 11N×11N grand mobility of Stokesian dynamics (far field, overlap-regularised),
  solved for prescribed forces and torques by the stresslet Schur complement with Cholesky.

Generalized forces are those the beads exert on the fluid (the non-hydrodynamic forces on the beads); returned
stresslets are hydrodynamic, $S^H = -S$, the sign that enters the particle stress. Velocities are absolute.
Units: any consistent set (length, time, force); viscosity in force·time/length².
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..flow import LinearFlow
from ..forces import stack_apply, stack_transpose_apply
from . import _linalg
from ._assembly import (
    field_matvec,
    ft_apply_all,
    ft_matrix,
    fts_apply_all,
    fts_blocks,
    fts_blocks_from_fields,
    fts_matrix,
    pair_fields,
)
from ._basis import from_five, to_five
from ._constrained import (
    ConstrainedMotion,
    cg_solve,
    diagonal_constraint_solve,
    gathered_solve,
    grand_operator_solve,
    grand_solve,
    imposed_velocities,
    no_rows,
    operator_solve,
)
from ._linalg import cho_solve as cho_solve
from ._pair import fts_fields


class MobilityResult(eqx.Module):
    """Bead motion for prescribed bead forces and torques.

    Attributes:
        velocities: `(N, 3)`, length/time, absolute (include $u^\\infty(x_i)$).
        angular_velocities: `(N, 3)`, rad/time, absolute (include $\\Omega^\\infty$).
        stresslets: `(N, 3, 3)`, force·length, hydrodynamic bead stresslets $S^H$ (zero at the FT level).
    """

    velocities: Float[Array, "n 3"]
    angular_velocities: Float[Array, "n 3"]
    stresslets: Float[Array, "n 3 3"]


class RigidBodyResult(eqx.Module):
    """Motion and stress of a rigid assembly of beads.

    Attributes:
        velocity: `(3,)`, length/time, of the centre $x_c$ (mean bead position).
        angular_velocity: `(3,)`, rad/time.
        stresslet: `(3, 3)`, force·length, particle stresslet
            $\\sum_i [S^H_i + \\mathrm{sym}_0((x_i - x_c) F^H_i)]$.
        bead_forces: `(N, 3)`, force, hydrodynamic force on each bead $F^H_i$.
        bead_torques: `(N, 3)`, force·length, hydrodynamic torque on each bead $T^H_i$.
        bead_stresslets: `(N, 3, 3)`, force·length, hydrodynamic bead stresslets $S^H_i$.
    """

    velocity: Float[Array, " 3"]
    angular_velocity: Float[Array, " 3"]
    stresslet: Float[Array, "3 3"]
    bead_forces: Float[Array, "n 3"]
    bead_torques: Float[Array, "n 3"]
    bead_stresslets: Float[Array, "n 3 3"]


class LinearResponse(eqx.Module):
    r"""Bead motion as an affine function of the generalized bead forces $f = [F; T]$ (6N, field-major).

    $[U - u^\infty; \Omega - \Omega^\infty] = u_E + M_{eff} f$ and bead stresslets (5-vectors, the fluid's
    sign convention $S$, so $S^H = -S$) $s = s_0 - X f$. Used by the fiber dynamics, where constraint forces
    are added to $f$ before the velocities are formed.
    """

    m_eff: Float[Array, "6n 6n"]
    u_strain: Float[Array, " 6n"]
    s_const: Float[Array, " 5n"] | None
    s_map: Float[Array, "5n 6n"] | None

    def velocities(self, f):
        return self.u_strain + self.m_eff @ f

    def stresslets(self, f, n, einstein):
        """Hydrodynamic bead stresslets `(N, 3, 3)`; `einstein` is used when the level has no S unknowns."""
        if self.s_const is None:
            return einstein
        return -from_five((self.s_const - self.s_map @ f).reshape(n, 5))


def spd_solve(a, b, what: str, check: bool = True):
    """Solve $A z = b$ for symmetric positive definite `a` (Cholesky); an error, not NaN, if it is not SPD.

    `check=False` (inside time integration) lets a failure show as non-finite values instead, which the
    integrator turns into a reported status while keeping the states computed before it.
    """
    z = _linalg.spd_solve(a, b)
    if not check:
        return z
    return eqx.error_if(z, ~jnp.all(jnp.isfinite(z)), f"{what} is not positive definite (Cholesky failed).")


def sym0(a):
    """Symmetric traceless part of `(..., 3, 3)` tensors."""
    s = 0.5 * (a + jnp.swapaxes(a, -1, -2))
    tr = jnp.trace(s, axis1=-2, axis2=-1)[..., None, None]
    return s - tr * jnp.eye(3, dtype=a.dtype) / 3


def _cross_matrix(r):
    """`(N, 3)` → `(N, 3, 3)` with `C[i] @ v = r_i × v`."""
    z = jnp.zeros_like(r[:, 0])
    return jnp.stack(
        [
            jnp.stack([z, -r[:, 2], r[:, 1]], -1),
            jnp.stack([r[:, 2], z, -r[:, 0]], -1),
            jnp.stack([-r[:, 1], r[:, 0], z], -1),
        ],
        axis=-2,
    )


def _einstein(flow: LinearFlow, n, bead_radius, viscosity):
    e = flow.strain_rate
    return jnp.broadcast_to((20.0 / 3.0) * jnp.pi * viscosity * bead_radius**3 * e, (n, 3, 3))


def _rigid_body(x, flow, force, torque, solve_m, with_strain_rows: bool, check: bool = True):
    """Force–torque balance of a rigid bead assembly given `solve_m`: B ↦ M⁻¹B (columns)."""
    n = x.shape[0]
    dtype = x.dtype
    xc = jnp.mean(x, axis=0)
    rel = x - xc
    eye = jnp.broadcast_to(jnp.eye(3, dtype=dtype), (n, 3, 3))
    zeros = jnp.zeros((n, 3, 3), dtype)
    k_u = jnp.concatenate([eye, -_cross_matrix(rel)], axis=-1).reshape(3 * n, 6)
    k_w = jnp.concatenate([zeros, eye], axis=-1).reshape(3 * n, 6)
    u_inf = [(-rel @ flow.strain_rate.T).reshape(-1), jnp.zeros(3 * n, dtype)]
    k_rows = [k_u, k_w]
    if with_strain_rows:
        k_rows.append(jnp.zeros((5 * n, 6), dtype))
        u_inf.append(-jnp.tile(to_five(flow.strain_rate), n))
    k = jnp.concatenate(k_rows, axis=0)
    u_tilde = jnp.concatenate(u_inf)
    sol = solve_m(jnp.concatenate([k, u_tilde[:, None]], axis=1))
    sol_k, sol_u = sol[:, :6], sol[:, 6]
    friction = k.T @ sol_k
    rhs = jnp.concatenate([force, torque]) - k.T @ sol_u
    w = spd_solve(friction, rhs, "Rigid-body friction matrix", check)
    f = sol_k @ w + sol_u
    bead_f = -f[: 3 * n].reshape(n, 3)
    bead_t = -f[3 * n : 6 * n].reshape(n, 3)
    if with_strain_rows:
        bead_s = -from_five(f[6 * n :].reshape(n, 5))
    else:
        bead_s = jnp.zeros((n, 3, 3), dtype)
    return xc, w, bead_f, bead_t, bead_s


def _rigid_result(x, xc, w, flow, bead_f, bead_t, bead_s):
    rel = x - xc
    stresslet = jnp.sum(bead_s, axis=0) + sym0(jnp.einsum("ni,nj->ij", rel, bead_f))
    velocity = w[:3] + flow.velocity(xc[None])[0]
    omega = w[3:] + flow.angular_velocity
    return RigidBodyResult(velocity, omega, stresslet, bead_f, bead_t, bead_s)


class AbstractHydrodynamics(eqx.Module):
    """A level of hydrodynamic fidelity. Subclasses are final; options are static (compiled away)."""

    name: ClassVar[str]
    n_per_bead: ClassVar[int]

    @abc.abstractmethod
    def matrix(self, x, bead_radius, viscosity) -> Array:
        """Dense mobility, `(n_per_bead·N, n_per_bead·N)`, field-major layout (see `_assembly`)."""

    @abc.abstractmethod
    def apply(self, x, generalized_forces, bead_radius, viscosity) -> Array:
        """Matrix-free product of the mobility with a field-major generalized-force vector."""

    @abc.abstractmethod
    def solve(self, x, forces, torques, flow: LinearFlow, bead_radius, viscosity) -> MobilityResult:
        """Bead velocities, angular velocities and stresslets for prescribed forces and torques."""

    @abc.abstractmethod
    def rigid_body(
        self, x, flow: LinearFlow, bead_radius, viscosity, force, torque, check: bool = True
    ) -> RigidBodyResult:
        """Rigid assembly carrying total force `force` and torque `torque` (about the bead mean).

        `check=False` returns non-finite values instead of raising when a factorisation fails.
        """

    @abc.abstractmethod
    def linear_response(self, x, flow: LinearFlow, bead_radius, viscosity) -> LinearResponse:
        """Dense effective mobility with the stresslets eliminated (for constrained fiber dynamics).

        Used inside time integration: a failed factorisation shows as non-finite values (a reported status).
        """

    def solve_constrained(
        self, x, flow: LinearFlow, bead_radius, viscosity, forces, rows=(), offset=None
    ) -> ConstrainedMotion:
        r"""Bead motion for generalized forces `forces` `(6N,)` under the linear constraints $J u + c = 0$ on the
        absolute generalized velocities $u$, enforced by Lagrange multipliers: $f + J^T\lambda$ drives the beads,
        $\lambda = -(J M_{eff} J^T)^{-1}(J u^{free} + c)$.

        `rows`: the constraint Jacobian $J$ as a tuple of `jaxfiber.forces.BeadRows` stacked in order (empty: no
        constraint); `offset`: $c$ `(m,)` (1/time per unit of the constraint; `None`: zero). This generic version
        forms the dense effective mobility (`linear_response`); the levels override it with solves structured by
        their mobility. Used inside time integration: a failed factorisation shows as non-finite values.
        """
        n = x.shape[0]
        response = self.linear_response(x, flow, bead_radius, viscosity)
        u = response.velocities(forces) + imposed_velocities(flow, x)
        lam, f = no_rows(forces), forces
        if rows:
            jac = jnp.concatenate([r.dense(n) for r in rows])
            rhs = jac @ u + (0 if offset is None else offset)
            lam = -spd_solve(jac @ response.m_eff @ jac.T, rhs, "Constraint matrix", check=False)
            fc = jac.T @ lam
            u, f = u + response.m_eff @ fc, forces + fc
        einstein = self.bead_stresslets_without_unknowns(flow, n, bead_radius, viscosity, x.dtype)
        return ConstrainedMotion(u, lam, f, response.stresslets(f, n, einstein))

    def bead_stresslets_without_unknowns(self, flow: LinearFlow, n, bead_radius, viscosity, dtype):
        """Stresslets of levels that have no stresslet unknowns (Einstein at free drain, zero at FT)."""
        return jnp.zeros((n, 3, 3), dtype)


class FreeDrain(AbstractHydrodynamics):
    """Stokes drag per bead, no hydrodynamic interactions; Einstein stresslet per bead."""

    name: ClassVar[str] = "free_drain"
    n_per_bead: ClassVar[int] = 6

    def _diag(self, n, bead_radius, viscosity, dtype):
        ut = jnp.full(3 * n, 1 / (6 * jnp.pi * viscosity * bead_radius), dtype)
        ww = jnp.full(3 * n, 1 / (8 * jnp.pi * viscosity * bead_radius**3), dtype)
        return jnp.concatenate([ut, ww])

    def matrix(self, x, bead_radius, viscosity):
        return jnp.diag(self._diag(x.shape[0], bead_radius, viscosity, x.dtype))

    def apply(self, x, generalized_forces, bead_radius, viscosity):
        return self._diag(x.shape[0], bead_radius, viscosity, x.dtype) * generalized_forces

    def solve(self, x, forces, torques, flow, bead_radius, viscosity):
        u = flow.velocity(x) + forces / (6 * jnp.pi * viscosity * bead_radius)
        w = flow.angular_velocity + torques / (8 * jnp.pi * viscosity * bead_radius**3)
        return MobilityResult(u, w, _einstein(flow, x.shape[0], bead_radius, viscosity))

    def linear_response(self, x, flow, bead_radius, viscosity):
        n = x.shape[0]
        return LinearResponse(
            jnp.diag(self._diag(n, bead_radius, viscosity, x.dtype)), jnp.zeros(6 * n, x.dtype), None, None
        )

    def bead_stresslets_without_unknowns(self, flow, n, bead_radius, viscosity, dtype):
        return _einstein(flow, n, bead_radius, viscosity).astype(dtype)

    def solve_constrained(self, x, flow, bead_radius, viscosity, forces, rows=(), offset=None):
        """As `AbstractHydrodynamics.solve_constrained`, in O(N): the mobility is diagonal, so $J M J^T$ of rows
        on consecutive beads (non-slip bonds) is block tridiagonal, solved by a block Cholesky in `lax.scan`
        (`_banded`); other rows (held ends) border it and are eliminated through a small dense Schur complement."""
        n, dtype = x.shape[0], x.dtype
        d = self._diag(n, bead_radius, viscosity, dtype)
        u_inf = imposed_velocities(flow, x)
        einstein = self.bead_stresslets_without_unknowns(flow, n, bead_radius, viscosity, dtype)
        if not rows:
            return ConstrainedMotion(u_inf + d * forces, no_rows(forces), forces, einstein)
        rhs = -(stack_apply(rows, u_inf + d * forces) + (0 if offset is None else offset))
        lam = diagonal_constraint_solve(d, rows, rhs, n)
        f = forces + stack_transpose_apply(rows, lam, n)
        return ConstrainedMotion(u_inf + d * f, lam, f, einstein)

    def rigid_body(self, x, flow, bead_radius, viscosity, force, torque, check=True):
        diag = self._diag(x.shape[0], bead_radius, viscosity, x.dtype)
        solve_m = lambda b: b / diag[:, None]
        xc, w, bf, bt, _ = _rigid_body(x, flow, force, torque, solve_m, False, check)
        bs = _einstein(flow, x.shape[0], bead_radius, viscosity)
        return _rigid_result(x, xc, w, flow, bf, bt, bs)


class _Interacting(AbstractHydrodynamics):
    """Shared machinery of the FT and FTS levels (dense or matrix-free)."""

    matrix_free: eqx.AbstractVar[bool]
    chunk_size: eqx.AbstractVar[int | None]
    rtol: eqx.AbstractVar[float | None]
    atol: eqx.AbstractVar[float | None]
    max_steps: eqx.AbstractVar[int]

    def _solve_m(self, x, bead_radius, viscosity, check=True):
        """B ↦ M⁻¹ B for a matrix of right-hand sides (Cholesky, or CG per column when matrix-free)."""
        if self.matrix_free:
            n = self.n_per_bead * x.shape[0]
            example = jnp.zeros(n, x.dtype)
            mv = lambda v: self.apply(x, v, bead_radius, viscosity)
            one = lambda b: cg_solve(mv, b, example, self.rtol, self.atol, self.max_steps, check)
            return lambda bs: jax.vmap(one, in_axes=1, out_axes=1)(bs)
        m = self.matrix(x, bead_radius, viscosity)
        return lambda bs: spd_solve(m, bs, f"{self.name} mobility", check)

    def rigid_body(self, x, flow, bead_radius, viscosity, force, torque, check=True):
        solve_m = self._solve_m(x, bead_radius, viscosity, check)
        strain = self.n_per_bead == 11
        xc, w, bf, bt, bs = _rigid_body(x, flow, force, torque, solve_m, strain, check)
        return _rigid_result(x, xc, w, flow, bf, bt, bs)


class ForceTorque(_Interacting):
    """6N×6N force–torque mobility (generalized RPY with overlap regularisation); no bead stresslets.

    Attributes:
        matrix_free: use the O(N)-memory mat-vec (and CG for rigid-body solves) instead of dense matrices.
        chunk_size: target beads per batch in the matrix-product mat-vec (memory ∝ chunk_size·N); `None`
            (default): the measured rule of the level (`hydro._products.FT_CHUNK`: all beads up to N = 128, 64 below
            N = 2048, 32 beyond; `FTS_CHUNK`: all beads up to N = 100, 32 beyond), chosen for speed and for the
            expansion's rounding (≤ 1e-12 of the per-pair product in float64).
        rtol, atol, max_steps: conjugate-gradient settings for matrix-free solves (`None`: 1e-12 in float64,
            ~6e-6 in float32).
    """

    name: ClassVar[str] = "ft"
    n_per_bead: ClassVar[int] = 6
    matrix_free: bool = eqx.field(static=True, default=False)
    chunk_size: int | None = eqx.field(static=True, default=None)
    rtol: float | None = eqx.field(static=True, default=None)
    atol: float | None = eqx.field(static=True, default=None)
    max_steps: int = eqx.field(static=True, default=10_000)

    def matrix(self, x, bead_radius, viscosity):
        return ft_matrix(x, bead_radius, viscosity)

    def apply(self, x, generalized_forces, bead_radius, viscosity):
        n = x.shape[0]
        f = generalized_forces[: 3 * n].reshape(n, 3)
        t = generalized_forces[3 * n :].reshape(n, 3)
        u, w = ft_apply_all(x, f, t, bead_radius, viscosity, self.chunk_size)
        return jnp.concatenate([u.reshape(-1), w.reshape(-1)])

    def linear_response(self, x, flow, bead_radius, viscosity):
        n = x.shape[0]
        return LinearResponse(self.matrix(x, bead_radius, viscosity), jnp.zeros(6 * n, x.dtype), None, None)

    def solve_constrained(self, x, flow, bead_radius, viscosity, forces, rows=(), offset=None):
        """As `AbstractHydrodynamics.solve_constrained`: $M J^T$ gathers the few columns of $M$ each row touches
        (O(N²)), then one Cholesky of the `(m, m)` $J M J^T$; the 6N×6N $M$ itself is never factored. Matrix-free:
        conjugate gradients on $J M J^T$ (each step one mobility product; `rtol`, `atol`, `max_steps`)."""
        u_inf, c = imposed_velocities(flow, x), 0 if offset is None else offset
        if self.matrix_free:
            mv = lambda v: self.apply(x, v, bead_radius, viscosity)
            return operator_solve(mv, u_inf, forces, rows, c, (self.rtol, self.atol, self.max_steps))
        return gathered_solve(self.matrix(x, bead_radius, viscosity), u_inf, forces, rows, c)

    def solve(self, x, forces, torques, flow, bead_radius, viscosity):
        n = x.shape[0]
        if self.matrix_free:
            u, w = ft_apply_all(x, forces, torques, bead_radius, viscosity, self.chunk_size)
        else:
            uw = self.matrix(x, bead_radius, viscosity) @ jnp.concatenate([forces.reshape(-1), torques.reshape(-1)])
            u, w = uw[: 3 * n].reshape(n, 3), uw[3 * n :].reshape(n, 3)
        return MobilityResult(u + flow.velocity(x), w + flow.angular_velocity, jnp.zeros((n, 3, 3), x.dtype))


class ForceTorqueStresslet(_Interacting):
    """11N×11N force–torque–stresslet grand mobility (Stokesian dynamics far field, overlap-regularised).

    For prescribed forces and torques the bead stresslets follow from the rigidity of each bead,
    $S = M_{ss}^{-1}(-e^\\infty - M_{su}[F;T])$ (Cholesky of $M_{ss}$, or CG when matrix-free), then
    $[U - u^\\infty; \\Omega - \\Omega^\\infty] = M_{uu}[F;T] + M_{us} S$.

    Attributes: as `ForceTorque`.
    """

    name: ClassVar[str] = "fts"
    n_per_bead: ClassVar[int] = 11
    matrix_free: bool = eqx.field(static=True, default=False)
    chunk_size: int | None = eqx.field(static=True, default=None)
    rtol: float | None = eqx.field(static=True, default=None)
    atol: float | None = eqx.field(static=True, default=None)
    max_steps: int = eqx.field(static=True, default=10_000)

    def matrix(self, x, bead_radius, viscosity):
        return fts_matrix(x, bead_radius, viscosity)

    def apply(self, x, generalized_forces, bead_radius, viscosity):
        n = x.shape[0]
        f = generalized_forces[: 3 * n].reshape(n, 3)
        t = generalized_forces[3 * n : 6 * n].reshape(n, 3)
        s = generalized_forces[6 * n :].reshape(n, 5)
        u, w, e = fts_apply_all(x, f, t, s, bead_radius, viscosity, self.chunk_size)
        return jnp.concatenate([u.reshape(-1), w.reshape(-1), e.reshape(-1)])

    def solve(self, x, forces, torques, flow, bead_radius, viscosity):
        n = x.shape[0]
        e_inf = jnp.tile(to_five(flow.strain_rate), n)
        if self.matrix_free:
            zero3 = jnp.zeros_like(forces)
            zero5 = jnp.zeros((n, 5), x.dtype)
            app = lambda f, t, s: fts_apply_all(x, f, t, s, bead_radius, viscosity, self.chunk_size)
            _, _, e_ft = app(forces, torques, zero5)
            mss = lambda s: app(zero3, zero3, s.reshape(n, 5))[2].reshape(-1)
            s = cg_solve(mss, -e_inf - e_ft.reshape(-1), e_inf, self.rtol, self.atol, self.max_steps)
            u, w, _ = app(forces, torques, s.reshape(n, 5))
        else:
            # Only M_ss is formed; the products with M_su, M_uu and M_us are fused multiply–reduces over the
            # (N, N) pair fields (the same entries, never written to memory).
            e, k = pair_fields(x, bead_radius, viscosity)
            fields = fts_fields(e, k)
            ft_cols = [forces[:, j] for j in range(3)] + [torques[:, j] for j in range(3)]
            e_ft = field_matvec(fields["su"], ft_cols).reshape(-1)
            m_ss = fts_blocks_from_fields(fields, ("ss",))["ss"]
            s = spd_solve(m_ss, -e_inf - e_ft, "FTS stresslet block M_ss")
            rows_u = [a + b for a, b in zip(fields["uu"], fields["us"], strict=True)]  # [M_uu M_us] entry rows
            uw = field_matvec(rows_u, ft_cols + list(s.reshape(n, 5).T))
            u, w = uw[:, :3], uw[:, 3:]
        return MobilityResult(u + flow.velocity(x), w + flow.angular_velocity, -from_five(s.reshape(n, 5)))

    def linear_response(self, x, flow, bead_radius, viscosity):
        n = x.shape[0]
        k = 6 * n
        m = fts_blocks(x, bead_radius, viscosity, ("uu", "su", "ss"))  # M_us = M_suᵀ is not formed
        e_inf = jnp.tile(to_five(flow.strain_rate), n)
        rhs = spd_solve(m["ss"], jnp.concatenate([m["su"], e_inf[:, None]], axis=1), "FTS block M_ss", check=False)
        s_map, s_e = rhs[:, :k], rhs[:, k]
        m_eff = m["uu"] - m["su"].T @ s_map
        m_eff = 0.5 * (m_eff + m_eff.T)
        return LinearResponse(m_eff, -(s_e @ m["su"]), -s_e, s_map)

    def solve_constrained(self, x, flow, bead_radius, viscosity, forces, rows=(), offset=None):
        r"""As `AbstractHydrodynamics.solve_constrained`, without forming the effective mobility: the bead
        stresslets $S$ and the multipliers $\lambda$ solve one SPD system, the grand mobility's congruence

        $\begin{pmatrix} M_{ss} & M_{su}J^T \\ J M_{us} & J M_{uu} J^T \end{pmatrix}
        \begin{pmatrix} S \\ \lambda \end{pmatrix} =
        -\begin{pmatrix} e^\infty + M_{su} f \\ J(u^\infty + M_{uu} f) + c \end{pmatrix}$

        (bead rigidity and the constraints; $M J^T$ by gathering columns), by one Cholesky of size 5N + m, then
        $u = u^\infty + M_{uu}(f + J^T\lambda) + M_{us} S$. Its Schur complement on $\lambda$ is
        $J M_{eff} J^T$: the same answer as eliminating $S$ first. Matrix-free: conjugate gradients on the same
        system (each step one grand-mobility product; `rtol`, `atol`, `max_steps`)."""
        n = x.shape[0]
        u_inf, c = imposed_velocities(flow, x), 0 if offset is None else offset
        e_inf = jnp.tile(to_five(flow.strain_rate), n)
        if self.matrix_free:

            def grand(f, s):  # (6N,), (5N,) → M_uu f + M_us s (6N,), M_su f + M_ss s (5N,)
                f3, t3 = f[: 3 * n].reshape(n, 3), f[3 * n :].reshape(n, 3)
                u, w, e = fts_apply_all(x, f3, t3, s.reshape(n, 5), bead_radius, viscosity, self.chunk_size)
                return jnp.concatenate([u.reshape(-1), w.reshape(-1)]), e.reshape(-1)

            return grand_operator_solve(grand, u_inf, e_inf, forces, rows, c, (self.rtol, self.atol, self.max_steps))
        m = fts_blocks(x, bead_radius, viscosity, ("uu", "su", "ss"))  # M_us = M_suᵀ is not formed
        return grand_solve(m["uu"], m["su"], m["ss"], u_inf, e_inf, forces, rows, c)


LEVELS: dict[str, type[AbstractHydrodynamics]] = {
    "free_drain": FreeDrain,
    "ft": ForceTorque,
    "fts": ForceTorqueStresslet,
}
