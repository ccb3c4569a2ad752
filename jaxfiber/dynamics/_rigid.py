"""The rigid fiber: 6 degrees of freedom moved by the rigid-body response of its hydrodynamics level."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float

from ..energy import BeadLoads
from ..flow import LinearFlow, quiescent
from ..forces import RigidTether
from ..geometry import RigidState, multiply, normalize, rotate, to_matrix
from ..hydro import AbstractHydrodynamics, BodyFrameResponse, RigidBodyResult, body_frame_response


class RigidFiber(eqx.Module):
    r"""Rigid fiber: beads at fixed body-frame offsets from the centre, moved by the rigid-body response.

    Two paths give the same `RigidBodyResult` (to round-off, ~1e-13 relative in float64):

    * **body frame** (`body_response` set; what `rigid_fiber` and scenes build): the response precomputed once
      in the body frame (`BodyFrameResponse`, 11 unit inputs) is combined and turned to the lab frame at each
      state, O(N) work per right-hand side instead of a mobility assembly and solve (see `_hydro._body_frame`).
    * **direct** (`body_response=None`): `hydrodynamics.rigid_body` at the lab bead positions, every call.

    Attributes:
        body_positions: `(N, 3)` bead offsets in the body frame (mean zero), length.
        hydrodynamics, bead_radius, viscosity, flow: as `FlexibleFiber`.
        body_force: force on each bead `(3,)` (force), or `None`.
        body_response: the precomputed `BodyFrameResponse` of `body_positions` at `bead_radius` (per unit
            viscosity, so `viscosity` may change freely), or `None` for the direct path. It must be recomputed
            (`with_body_response`) when `body_positions`, `bead_radius` or `hydrodynamics` change.
        loads: `BeadLoads` on chosen beads (lab frame; their total force and torque about the bead mean move the
            body), or `None`.
        tether: `RigidTether`, a body point held fixed (the body turns about it), or `None`.
    """

    body_positions: Float[Array, "n 3"]
    hydrodynamics: AbstractHydrodynamics
    bead_radius: Array = eqx.field(converter=jnp.asarray)
    viscosity: Array = eqx.field(converter=jnp.asarray)
    flow: LinearFlow | None = None
    body_force: Array | None = None
    body_response: BodyFrameResponse | None = None
    loads: BeadLoads | None = None
    tether: RigidTether | None = None

    def with_body_response(self) -> RigidFiber:
        """The same model with its body-frame response (re)computed from its current beads and radius."""
        response = body_frame_response(self.body_positions, self.hydrodynamics, self.bead_radius)
        return eqx.tree_at(lambda m: m.body_response, self, response, is_leaf=lambda v: v is None)

    def bead_positions(self, state: RigidState):
        """Lab bead positions `(N, 3)` (length): $x_c + R(q) b_i$."""
        return state.center + rotate(normalize(state.orientation), self.body_positions)

    def _bead_loads(self, x, t):
        """Forces and torques `(N, 3)` of the loads on each bead at lab positions `x` (force, force·length)."""
        forces = -jax.grad(self.loads.energy)(x, t)
        return forces, self.loads.bead_torques(x, t)

    def _load(self, x, t):
        """Total external force `(3,)` and torque about the bead mean `(3,)` at lab bead positions `x`: the body
        force (a uniform force per bead: no torque) and the loads on chosen beads."""
        dtype = x.dtype
        force, torque = jnp.zeros(3, dtype), jnp.zeros(3, dtype)
        if self.body_force is not None:
            force = force + x.shape[0] * self.body_force.astype(dtype)
        if self.loads is not None:
            f, tq = self._bead_loads(x, t)
            arm = x - jnp.mean(x, axis=0)
            force = force + jnp.sum(f, axis=0)
            torque = torque + jnp.sum(jnp.cross(arm, f) + tq, axis=0)
        return force, torque

    def _free_response(self, state: RigidState, force, torque, direct: bool) -> RigidBodyResult:
        """The rigid-body response to a total force and torque about the bead mean (body-frame or direct path)."""
        x = self.bead_positions(state)
        dtype = x.dtype
        flow = self.flow.astype(dtype) if self.flow is not None else quiescent(dtype)
        if direct or self.body_response is None:
            a, eta = self.bead_radius.astype(dtype), self.viscosity.astype(dtype)
            return self.hydrodynamics.rigid_body(x, flow, a, eta, force, torque, check=False)
        rotation = to_matrix(state.orientation)
        return self.body_response.lab_result(rotation, jnp.mean(x, axis=0), flow, self.viscosity, force, torque)

    def _solve(self, state: RigidState, t, direct: bool):
        r"""`(RigidBodyResult, pivot reaction (3,) or None)`. With a tether the reaction $F_c$ (force) at the pivot
        $x_p = x_c + r$ solves $U + \Omega\times r = -\kappa(x_p - p)$; the pivot velocity is affine in $F_c$ (force
        $F_c$, torque $r\times F_c$ added to the load), so one forward-mode Jacobian (3×3) and a solve give it."""
        x = self.bead_positions(state)
        force, torque = self._load(x, t)
        if self.tether is None:
            return self._free_response(state, force, torque, direct), None
        dtype = x.dtype
        arm = x[self.tether.bead] - jnp.mean(x, axis=0)  # pivot (a bead centre) from the bead mean

        def pivot_velocity(fc):
            r = self._free_response(state, force + fc, torque + jnp.cross(arm, fc), direct)
            return r.velocity + jnp.cross(r.angular_velocity, arm)

        zero = jnp.zeros(3, dtype)
        v0 = pivot_velocity(zero)
        mobility = jax.jacfwd(pivot_velocity)(zero)
        g = x[self.tether.bead] - self.tether.point.astype(dtype)
        fc = jnp.linalg.solve(mobility, -self.tether.relaxation_rate.astype(dtype) * g - v0)
        return self._free_response(state, force + fc, torque + jnp.cross(arm, fc), direct), fc

    def response(self, state: RigidState, t=None) -> RigidBodyResult:
        """Rigid motion, particle stresslet and bead loads at `state` (body-frame path when precomputed); `t` (time)
        is needed only by a time-dependent load."""
        return self._solve(state, t, direct=False)[0]

    def direct_response(self, state: RigidState, t=None) -> RigidBodyResult:
        """`response` by a mobility assembly and solve at the lab bead positions (the reference path)."""
        return self._solve(state, t, direct=True)[0]

    def diagnostics(self, state: RigidState, t=None) -> dict:
        """What a saved state records: `{dataset name: array}` (names as in the trajectory file).

        The body's `center` (3,) and `orientation` (4,), its `velocity`, `angular_velocity` and particle
        `stresslet` (3, 3) (force·length); per bead `positions`, `orientations` (every bead carries the body's),
        `hydrodynamic_forces`, `hydrodynamic_torques` and `stresslets`; with a body force, `forces/body_force`
        (force) and `torques/body_force` (zero); with loads, `forces/loads`, `torques/loads`; with a tether,
        `forces/ends` (the pivot's reaction on its bead, force) and `torques/ends` (zero). `t` (time) is needed only
        by a time-dependent load.
        """
        x = self.bead_positions(state)
        r, reaction = self._solve(state, t, direct=False)
        out = {
            "center": state.center,
            "orientation": state.orientation,
            "positions": x,
            "orientations": jnp.broadcast_to(state.orientation, (x.shape[0], 4)),
            "velocity": r.velocity,
            "angular_velocity": r.angular_velocity,
            "stresslet": r.stresslet,
            "hydrodynamic_forces": r.bead_forces,
            "hydrodynamic_torques": r.bead_torques,
            "stresslets": r.bead_stresslets,
        }
        if self.body_force is not None:
            out["forces/body_force"] = jnp.broadcast_to(self.body_force.astype(x.dtype), x.shape)
            out["torques/body_force"] = jnp.zeros_like(x)
        if self.loads is not None:
            out["forces/loads"], out["torques/loads"] = self._bead_loads(x, t)
        if self.tether is not None:
            out["forces/ends"] = jnp.zeros_like(x).at[self.tether.bead].set(reaction)
            out["torques/ends"] = jnp.zeros_like(x)
        return out

    def stiff_jacobian(self, t, state: RigidState):
        """$\\partial\\dot y/\\partial y$ `(7, 7)` (1/time), coordinates of `ravel_pytree(state)`, by forward mode.

        A rigid body has no elastic relaxation; this exact Jacobian of its 7 state components only lets the
        Rosenbrock-W step (`jaxfiber.integrate.RosenbrockW`) run rigid fibers as well.
        """
        flat, unravel = ravel_pytree(state)
        return jax.jacfwd(lambda z: ravel_pytree(self.vector_field(t, unravel(z)))[0])(flat)

    def vector_field(self, t, state: RigidState) -> RigidState:
        """$d(x_c, q)/dt = (U, \\tfrac12(0, \\Omega)\\otimes q)$."""
        r = self.response(state, t)
        omega = jnp.concatenate([jnp.zeros_like(r.angular_velocity[:1]), r.angular_velocity])
        return RigidState(r.velocity, 0.5 * multiply(omega, state.orientation))


# ----------------------------------------------------------------------------------------------------------
# Shapes and rest data (host side, NumPy): build positions and frames, then the model's rest parameters.
