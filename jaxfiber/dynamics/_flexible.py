r"""The flexible PSM bead chain as a vector field: an immutable tree of physics terms.

**Flexible fiber.** State: bead centres $x_i$ (N, 3) and orientations $q_i$ (N, 4), unit quaternions mapping
body to lab frame. Energy terms (`Stretch`, `Bend`, `Twist`, `ExcludedVolume`, `BodyForce`; loads on chosen beads,
`BeadLoads`) give bead forces
$F_i = -\partial U/\partial x_i$ and torques $T_i = -\partial U/\partial \phi_i$ (derivative along an infinitesimal
lab-frame rotation $\phi_i$ of bead $i$), always by `jax.grad`.

The bonds follow the beads' rotation through the exact non-slip constraint (`jaxfiber.forces.NonSlip`), enforced
with Lagrange multipliers in the mobility solve; held ends (`jaxfiber.forces.EndConstraints`) add their rows to the
same solve. Which effects exist is the structure of the tree: an absent term is
absent from the compiled program.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree
from jaxtyping import Array

from ..energy import AbstractEnergy, BeadLoads, Bend, BodyForce, Stretch, Twist
from ..flow import LinearFlow, quiescent
from ..forces import EndConstraints, NonSlip, generalized_forces, stack_transpose_apply
from ..geometry import FiberState, multiply, normalize
from ..hydro import AbstractHydrodynamics, spd_solve


class BeadDynamics(eqx.Module):
    """Everything the flexible model computes at one state (bead-level diagnostics, all `(N, 3)` unless noted).

    `forces`/`torques`: dict term name → non-hydrodynamic force/torque on each bead (incl. `"non_slip"`);
    `velocities`, `angular_velocities`: absolute; `hydrodynamic_forces`/`hydrodynamic_torques`: fluid on bead
    ($-$ the sum of all others); `stresslets` `(N, 3, 3)`: hydrodynamic bead stresslets.
    """

    velocities: Array
    angular_velocities: Array
    forces: dict
    torques: dict
    hydrodynamic_forces: Array
    hydrodynamic_torques: Array
    stresslets: Array


class FlexibleFiber(eqx.Module):
    """PSM bead chain in Stokes flow.

    Attributes:
        energies: tuple of energy terms (only those the scene switches on).
        hydrodynamics: `FreeDrain()`, `ForceTorque()` or `ForceTorqueStresslet()`.
        bead_radius: $a$, length. viscosity: $\\eta$, force·time/length².
        flow: imposed `LinearFlow`, or `None` for quiescent fluid.
        non_slip: `NonSlip` constraint, or `None` (beads then turn freely).
        loads: `BeadLoads` on chosen beads (term `"loads"`), or `None`.
        ends: `EndConstraints` holding one or both ends (term `"ends"`, the reactions), or `None` (free ends).
    """

    energies: tuple[AbstractEnergy, ...]
    hydrodynamics: AbstractHydrodynamics
    bead_radius: Array = eqx.field(converter=jnp.asarray)
    viscosity: Array = eqx.field(converter=jnp.asarray)
    flow: LinearFlow | None = None
    non_slip: NonSlip | None = None
    loads: BeadLoads | None = None
    ends: EndConstraints | None = None

    def __check_init__(self):
        names = [e.name for e in self.energies]
        if len(set(names)) != len(names):
            raise ValueError(f"Each energy term may appear once, got {names}.")

    def energy(self, state: FiberState, t=None):
        """Total energy (force·length): the energy terms and the potential of the load forces at time `t`."""
        x, q = state.positions, normalize(state.orientations)
        total = sum((e(x, q) for e in self.energies), start=jnp.zeros((), x.dtype))
        return total if self.loads is None else total + self.loads.energy(x, t)

    def _flow(self, dtype):
        return self.flow.astype(dtype) if self.flow is not None else quiescent(dtype)

    def dynamics(self, state: FiberState, t=None) -> BeadDynamics:
        """Forces by term, constraint forces and the resulting bead motion at `state` (time `t`, needed only by a
        time-dependent load)."""
        x, q = state.positions, normalize(state.orientations)
        n = x.shape[0]
        dtype = x.dtype
        a = self.bead_radius.astype(dtype)
        eta = self.viscosity.astype(dtype)
        forces, torques = {}, {}
        for term in self.energies:
            forces[term.name], torques[term.name] = generalized_forces(term, x, q)
        if self.loads is not None:
            forces["loads"] = -jax.grad(self.loads.energy)(x, t)
            torques["loads"] = self.loads.bead_torques(x, t)
        f_total = sum(forces.values(), start=jnp.zeros_like(x))
        t_total = sum(torques.values(), start=jnp.zeros_like(x))
        f = jnp.concatenate([f_total.reshape(-1), t_total.reshape(-1)])
        blocks = self._constraint_blocks(x, q)
        rows = tuple(r for _, _, rs, _ in blocks for r in rs)
        offset = jnp.concatenate([c.relaxation_rate.astype(dtype) * g for _, g, _, c in blocks]) if blocks else None
        motion = self.hydrodynamics.solve_constrained(x, self._flow(dtype), a, eta, f, rows, offset)
        start = 0
        for name, g, rs, _ in blocks:  # each constraint's share of J^T λ, reported by name
            lam = motion.multipliers[start : start + g.shape[0]]
            start += g.shape[0]
            fc = stack_transpose_apply(rs, lam, n)
            forces[name], torques[name] = fc[: 3 * n].reshape(n, 3), fc[3 * n :].reshape(n, 3)
        u, f = motion.velocities, motion.forces
        return BeadDynamics(
            velocities=u[: 3 * n].reshape(n, 3),
            angular_velocities=u[3 * n :].reshape(n, 3),
            forces=forces,
            torques=torques,
            hydrodynamic_forces=-f[: 3 * n].reshape(n, 3),
            hydrodynamic_torques=-f[3 * n :].reshape(n, 3),
            stresslets=motion.stresslets,
        )

    def _constraint_blocks(self, x, q):
        """`[(name, g, rows, constraint)]` of the constraints present (non-slip, then held ends), all solved
        together by one set of Lagrange multipliers; `rows` a tuple of `BeadRows` (the Jacobian's blocks)."""
        present = (("non_slip", self.non_slip), ("ends", self.ends))
        out = []
        for name, c in present:
            if c is not None:
                g, rows = c.residual_and_rows(x, q)
                out.append((name, g, rows if isinstance(rows, tuple) else (rows,), c))
        return out

    def _constraint_rows(self, x, q):
        """`[(name, g, J, relaxation rate)]` of the constraints present, $J$ dense `(rows, 6N)`."""
        n = x.shape[0]
        return [
            (name, g, jnp.concatenate([r.dense(n) for r in rows]), c.relaxation_rate)
            for name, g, rows, c in self._constraint_blocks(x, q)
        ]

    def elastic_forces(self, state: FiberState):
        """Generalized forces of all energy terms `(6N,)`: bead forces then torques (force, force·length)."""
        x, q = state.positions, normalize(state.orientations)
        pairs = [generalized_forces(term, x, q) for term in self.energies]
        f = sum((p[0] for p in pairs), start=jnp.zeros_like(x))
        t = sum((p[1] for p in pairs), start=jnp.zeros_like(x))
        return jnp.concatenate([f.reshape(-1), t.reshape(-1)])

    def projected_mobility(self, state: FiberState):
        r"""The mobility $M_P$ `(6N, 6N)` from generalized forces to bead motion on the constraints.

        $M_P = M - M J^T (J M J^T)^{-1} J M$ with $M$ the level's effective mobility (stresslets eliminated) and
        $J$ the Jacobian of every constraint present (non-slip, held ends: `_constraint_rows`); $M$ itself without
        constraints (1/(force·time) units per block).
        """
        x, q = state.positions, normalize(state.orientations)
        dtype = x.dtype
        a, eta = self.bead_radius.astype(dtype), self.viscosity.astype(dtype)
        m = self.hydrodynamics.linear_response(x, self._flow(dtype), a, eta).m_eff
        rows = self._constraint_rows(x, q)
        if not rows:
            return m
        jac = jnp.concatenate([r[2] for r in rows])
        mj = m @ jac.T
        return m - mj @ spd_solve(jac @ mj, mj.T, "Constraint matrix", check=False)

    def elastic_hessian(self, state: FiberState):
        r"""$\partial f^{el}/\partial y$ `(6N, 7N)`: the generalized elastic forces (`elastic_forces`) differentiated
        by the state in the coordinates of `ravel_pytree(state)` (force/length, force per unit quaternion, …).

        Stretch, bend and twist couple only neighbouring beads (a body force not at all), so the matrix is banded:
        with those terms alone it is recovered from 21 Jacobian–vector products (the beads coloured by index mod
        3, one product per colour and state component) instead of 7N; any other term (excluded volume) makes it
        take all 7N columns by forward mode.
        """
        flat, unravel = ravel_pytree(state)
        forces = lambda z: self.elastic_forces(unravel(z))  # noqa: E731
        n = state.positions.shape[0]
        if n < 4 or not all(isinstance(e, (Stretch, Bend, Twist, BodyForce)) for e in self.energies):
            return jax.jacfwd(forces)(flat)
        dtype = flat.dtype
        bead = jnp.concatenate([jnp.repeat(jnp.arange(n), 3), jnp.repeat(jnp.arange(n), 4)])  # bead of a column
        comp = jnp.concatenate([jnp.tile(jnp.arange(3), n), 3 + jnp.tile(jnp.arange(4), n)])  # its component
        seeds = (bead[None, :] % 3 == jnp.arange(3)[:, None, None] % 3) & (comp[None, :] == jnp.arange(7)[:, None])
        seeds = seeds.reshape(21, -1).astype(dtype)  # (colour, component) → the columns it sums
        sums = jax.vmap(lambda v: jax.jvp(forces, (flat,), (v,))[1])(seeds)  # (21, 6N)
        row_bead = jnp.tile(jnp.arange(n), 2).repeat(3)  # bead of each generalized-force row
        near = jnp.abs(row_bead[:, None] - bead[None, :]) <= 1  # (6N, 7N)
        picked = sums[(bead % 3) * 7 + comp, :].T  # column (j, k) of the compressed products, every row
        return jnp.where(near, picked, jnp.zeros((), dtype))

    def stiff_jacobian(self, t, state: FiberState):
        r"""The stiff part of $\partial\dot y/\partial y$, `(7N, 7N)` in the coordinates of `ravel_pytree(state)`
        (positions, then orientations): the Newton matrix of the stiff path (`jaxfiber.integrate.StiffESDIRK`) and
        the matrix of the Rosenbrock-W step (`jaxfiber.integrate.RosenbrockW`).

        $J = B\,M_P\,\partial f^{el}/\partial y$: the Hessian of the elastic energy (generalized forces by forward
        mode, O(N) work each) through the projected mobility $M_P$ (`projected_mobility`), mapped to state rates by
        $B$ ($\dot x = u$, $\dot q_i = \tfrac12(0,\omega_i)\otimes q_i$). It leaves out the slow terms: the change of
        the mobility with the positions times the (small, quasi-static) forces, and the imposed flow. Units 1/time.
        """
        grad_f = self.elastic_hessian(state)  # (6N, 7N)
        n = state.positions.shape[0]
        q = state.orientations
        w, v = q[:, :1], q[:, 1:]
        # d/dω of ½ (0, ω) ⊗ q = ½ (-ω·v, w ω + ω × v): first row -vᵀ/2, then (w I - [v]×)/2
        eye = jnp.eye(3, dtype=q.dtype)
        skew = jnp.cross(v[:, None, :], eye[None, :, :]).swapaxes(1, 2)  # [v]×: column k is v × e_k
        e_q = 0.5 * jnp.concatenate([-v[:, None, :], w[:, :, None] * eye - skew], axis=1)  # (N, 4, 3)
        b_rot = _block_diagonal(e_q)
        m_p = self.projected_mobility(state)
        rates = m_p @ grad_f  # (6N, 7N): bead velocities and angular velocities
        return jnp.concatenate([rates[: 3 * n], b_rot @ rates[3 * n :]], axis=0)

    def diagnostics(self, state: FiberState, t=None) -> dict:
        """What a saved state records: `{dataset name: array}` (names as in the trajectory file).

        `positions`, `orientations`, `velocities`, `angular_velocities`, `hydrodynamic_forces`,
        `hydrodynamic_torques` `(N, 3)`/`(N, 4)`, `stresslets` `(N, 3, 3)` (force·length), and `forces/<term>`,
        `torques/<term>` for every energy term, the loads and the constraints (`non_slip`, `ends`: the reaction on
        the held end beads) (force, force·length). `t` (time) is needed only by a time-dependent load.
        """
        d = self.dynamics(state, t)
        out = {
            "positions": state.positions,
            "orientations": state.orientations,
            "velocities": d.velocities,
            "angular_velocities": d.angular_velocities,
            "hydrodynamic_forces": d.hydrodynamic_forces,
            "hydrodynamic_torques": d.hydrodynamic_torques,
            "stresslets": d.stresslets,
        }
        out.update({f"forces/{k}": v for k, v in d.forces.items()})
        out.update({f"torques/{k}": v for k, v in d.torques.items()})
        return out

    def vector_field(self, t, state: FiberState) -> FiberState:
        """$d(x, q)/dt$: bead velocities and $\\dot q = \\tfrac12(0,\\omega)\\otimes q$."""
        d = self.dynamics(state, t)
        omega = jnp.concatenate([jnp.zeros_like(d.angular_velocities[:, :1]), d.angular_velocities], -1)
        return FiberState(d.velocities, 0.5 * multiply(omega, state.orientations))


def _block_diagonal(blocks):
    """`(N, r, c)` blocks → the `(N r, N c)` block-diagonal matrix (no Python loop over beads)."""
    n, r, c = blocks.shape
    eye = jnp.eye(n, dtype=blocks.dtype)
    return jnp.einsum("ij,irc->irjc", eye, blocks).reshape(n * r, n * c)
