"""The rigid fiber: 6 degrees of freedom moved by the rigid-body response of its hydrodynamics level."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float

from ..flow import LinearFlow, quiescent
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
    """

    body_positions: Float[Array, "n 3"]
    hydrodynamics: AbstractHydrodynamics
    bead_radius: Array = eqx.field(converter=jnp.asarray)
    viscosity: Array = eqx.field(converter=jnp.asarray)
    flow: LinearFlow | None = None
    body_force: Array | None = None
    body_response: BodyFrameResponse | None = None

    def with_body_response(self) -> RigidFiber:
        """The same model with its body-frame response (re)computed from its current beads and radius."""
        response = body_frame_response(self.body_positions, self.hydrodynamics, self.bead_radius)
        return eqx.tree_at(lambda m: m.body_response, self, response, is_leaf=lambda v: v is None)

    def bead_positions(self, state: RigidState):
        """Lab bead positions `(N, 3)` (length): $x_c + R(q) b_i$."""
        return state.center + rotate(normalize(state.orientation), self.body_positions)

    def _load(self, dtype):
        """Total external force `(3,)` and torque about the bead mean `(3,)` (zero: a uniform force per bead)."""
        n = self.body_positions.shape[0]
        if self.body_force is None:
            return jnp.zeros(3, dtype), jnp.zeros(3, dtype)
        return n * self.body_force.astype(dtype), jnp.zeros(3, dtype)

    def response(self, state: RigidState) -> RigidBodyResult:
        """Rigid motion, particle stresslet and bead loads at `state` (body-frame path when precomputed)."""
        if self.body_response is None:
            return self.direct_response(state)
        dtype = state.center.dtype
        flow = self.flow.astype(dtype) if self.flow is not None else quiescent(dtype)
        rotation = to_matrix(state.orientation)
        center = jnp.mean(self.bead_positions(state), axis=0)
        force, torque = self._load(dtype)
        return self.body_response.lab_result(rotation, center, flow, self.viscosity, force, torque)

    def direct_response(self, state: RigidState) -> RigidBodyResult:
        """`response` by a mobility assembly and solve at the lab bead positions (the reference path)."""
        x = self.bead_positions(state)
        dtype = x.dtype
        flow = self.flow.astype(dtype) if self.flow is not None else quiescent(dtype)
        force, torque = self._load(dtype)
        a, eta = self.bead_radius.astype(dtype), self.viscosity.astype(dtype)
        return self.hydrodynamics.rigid_body(x, flow, a, eta, force, torque, check=False)

    def diagnostics(self, state: RigidState) -> dict:
        """What a saved state records: `{dataset name: array}` (names as in the trajectory file).

        The body's `center` (3,) and `orientation` (4,), its `velocity`, `angular_velocity` and particle
        `stresslet` (3, 3) (force·length); per bead `positions`, `orientations` (every bead carries the body's),
        `hydrodynamic_forces`, `hydrodynamic_torques` and `stresslets`; with a body force, `forces/body_force`
        (force) and `torques/body_force` (zero).
        """
        x = self.bead_positions(state)
        r = self.response(state)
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
        r = self.response(state)
        omega = jnp.concatenate([jnp.zeros_like(r.angular_velocity[:1]), r.angular_velocity])
        return RigidState(r.velocity, 0.5 * multiply(omega, state.orientation))


# ----------------------------------------------------------------------------------------------------------
# Shapes and rest data (host side, NumPy): build positions and frames, then the model's rest parameters.
