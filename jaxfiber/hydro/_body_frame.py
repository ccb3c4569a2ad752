r"""A rigid body's hydrodynamic response precomputed once in its own frame (rotation equivariance).

In an unbounded fluid every level (free drain, FT, FTS) is equivariant under rotations and translations: the
mobility of the beads at $x_i = x_c + R b_i$ is that of the body-frame beads $b_i$ with every vector block turned
by $R$ and every stresslet block by $S \mapsto R S R^T$. The rotation $\Omega^\infty$ of the fluid moves the body
rigidly with no load, so only the strain rate matters. Hence a rigid body's response is a fixed linear map,
computed once from its body-frame beads (mean zero), of

* the strain rate seen in the body frame, $E_b = R^T E R$, as a 5-vector $e_b$ (basis of `_basis`),
* the total external force $F_b = R^T F$ and torque $T_b = R^T T$ (about the bead mean $x_c$),

to the rigid motion $(U - u^\infty(x_c), \Omega - \Omega^\infty)_b$, the particle stresslet $S_b$ and the
per-bead hydrodynamic forces, torques and stresslets, all in the body frame. At a state $(x_c, R)$ they turn back:
$U = L x_c + R U_b$, $\Omega = \Omega^\infty + R\,\Omega_b$, $S = R S_b R^T$, $F^H_i = R F^H_{b,i}$, ….

The map is stored **per unit viscosity** and $\eta$ is applied when it is used (Stokes flow is linear in
$1/\eta$): strain columns give motion independent of $\eta$ and loads $\propto \eta$; force/torque columns give
motion $\propto 1/\eta$ and loads independent of $\eta$. So a change of viscosity (even by `eqx.tree_at` on a built
model, or a gradient with respect to it) needs no recomputation; a change of bead radius or body shape does.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..flow import LinearFlow
from ._basis import BASIS, from_five, to_five
from ._levels import AbstractHydrodynamics, RigidBodyResult

N_INPUTS = 11
"""Body-frame unit inputs: 5 strain-rate basis tensors $Y_m$, then the force $e_1, e_2, e_3$, then the torque."""


class BodyFrameResponse(eqx.Module):
    r"""Linear response of a rigid body in its own frame to the 11 unit inputs, at unit viscosity.

    Input $k$ is the strain rate $E_b = Y_k$ (1/time) for $k < 5$, a unit total force $e_{k-5}$ (force) for
    $5 \le k < 8$, a unit total torque $e_{k-8}$ about the bead mean (force·length) for $k \ge 8$; all other
    inputs zero, $\eta = 1$. Each row is the body-frame result for that input (units per unit input, at $\eta = 1$):

    Attributes:
        motion: `(11, 6)`: $[U - u^\infty(x_c);\ \Omega - \Omega^\infty]$ (length/time, rad/time).
        stresslet: `(11, 5)`: particle stresslet $\sum_i [S^H_i + \mathrm{sym}_0(b_i F^H_i)]$ as a 5-vector
            (force·length).
        bead_forces: `(11, N, 3)`: hydrodynamic force on each bead $F^H_i$ (force).
        bead_torques: `(11, N, 3)`: hydrodynamic torque on each bead $T^H_i$ (force·length).
        bead_stresslets: `(11, N, 5)`: hydrodynamic bead stresslets $S^H_i$ as 5-vectors (force·length).
    """

    motion: Float[Array, "11 6"]
    stresslet: Float[Array, "11 5"]
    bead_forces: Float[Array, "11 n 3"]
    bead_torques: Float[Array, "11 n 3"]
    bead_stresslets: Float[Array, "11 n 5"]

    def lab_result(self, rotation, center, flow: LinearFlow, viscosity, force, torque) -> RigidBodyResult:
        r"""The lab-frame `RigidBodyResult` of the body turned by `rotation` and centred at `center`.

        Args:
            rotation: `(3, 3)` rotation matrix $R$ (body → lab).
            center: `(3,)` lab position of the bead mean $x_c$ (length).
            flow: the imposed `LinearFlow` (lab frame).
            viscosity: $\eta$ (force·time/length²).
            force: `(3,)` total external force on the body (force, lab frame).
            torque: `(3,)` total external torque about $x_c$ (force·length, lab frame).

        Returns:
            `RigidBodyResult`, the same quantities as `AbstractHydrodynamics.rigid_body` at the lab positions.
            Dtype follows `center`.
        """
        dtype = center.dtype
        r = rotation.astype(dtype)
        eta = jnp.asarray(viscosity).astype(dtype)
        e_b = to_five(r.T @ flow.strain_rate.astype(dtype) @ r)
        # per-input coefficients: motion and loads carry the viscosity scaling of their column (module docstring)
        inputs = jnp.concatenate([e_b, r.T @ force.astype(dtype), r.T @ torque.astype(dtype)])
        c_motion = inputs * jnp.concatenate([jnp.ones(5, dtype), jnp.full(6, 1 / eta, dtype)])
        c_load = inputs * jnp.concatenate([jnp.full(5, eta, dtype), jnp.ones(6, dtype)])
        motion = c_motion @ self.motion.astype(dtype)
        stresslet = c_load @ self.stresslet.astype(dtype)
        bead_f = jnp.einsum("k,kni->ni", c_load, self.bead_forces.astype(dtype))
        bead_t = jnp.einsum("k,kni->ni", c_load, self.bead_torques.astype(dtype))
        bead_s = jnp.einsum("k,knm->nm", c_load, self.bead_stresslets.astype(dtype))
        turn = lambda s: r @ from_five(s) @ r.T
        lab_flow = flow.astype(dtype)
        return RigidBodyResult(
            velocity=lab_flow.velocity(center[None])[0] + r @ motion[:3],
            angular_velocity=lab_flow.angular_velocity + r @ motion[3:],
            stresslet=turn(stresslet),
            bead_forces=bead_f @ r.T,
            bead_torques=bead_t @ r.T,
            bead_stresslets=jnp.einsum("ij,njk,lk->nil", r, from_five(bead_s), r),
        )


@eqx.filter_jit
def body_frame_response(
    body_positions: Float[Array, "n 3"], hydrodynamics: AbstractHydrodynamics, bead_radius
) -> BodyFrameResponse:
    r"""Precompute the `BodyFrameResponse` of beads at `body_positions` `(N, 3)` (length, mean zero).

    One call of `hydrodynamics.rigid_body` vmapped over the 11 unit inputs at $\eta = 1$: the mobility is
    assembled and factorised once (it does not depend on the batched inputs), and solved for 11 right-hand
    sides. `bead_radius` $a$ (length) is an array: new values do not recompile, and the result is
    differentiable with respect to it (and to the positions). Dtype follows `body_positions`. Raises (at run
    time, `eqx.error_if`) if a factorisation fails.
    """
    dtype = body_positions.dtype
    a = jnp.asarray(bead_radius).astype(dtype)
    one = jnp.ones((), dtype)
    eye = jnp.eye(3, dtype=dtype)
    zero3 = jnp.zeros((5, 3), dtype)
    strains = jnp.concatenate([jnp.asarray(BASIS, dtype), jnp.zeros((6, 3, 3), dtype)])
    forces = jnp.concatenate([zero3, eye, jnp.zeros((3, 3), dtype)])
    torques = jnp.concatenate([zero3, jnp.zeros((3, 3), dtype), eye])
    xc = jnp.mean(body_positions, axis=0)

    def unit(strain, force, torque):
        flow = LinearFlow(strain, dtype=dtype)
        res = hydrodynamics.rigid_body(body_positions, flow, a, one, force, torque, check=True)
        u = res.velocity - flow.velocity(xc[None])[0]  # U − u∞(x_c) (x_c = 0 up to round-off)
        return (
            jnp.concatenate([u, res.angular_velocity]),  # Ω∞ = 0 for a pure strain
            to_five(res.stresslet),
            res.bead_forces,
            res.bead_torques,
            to_five(res.bead_stresslets),
        )

    return BodyFrameResponse(*jax.vmap(unit)(strains, forces, torques))
