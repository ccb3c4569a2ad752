r"""Fiber models: the flexible PSM bead chain and the rigid fiber, as immutable trees of physics terms.

**Flexible fiber.** State: bead centres $x_i$ (N, 3) and orientations $q_i$ (N, 4), unit quaternions mapping
body to lab frame. Energy terms (`Stretching`, `Bending`, `Torsion`, `ExcludedVolume`, `BodyForce`) give bead forces
$F_i = -\partial U/\partial x_i$ and torques $T_i = -\partial U/\partial \phi_i$ (derivative along an infinitesimal
lab-frame rotation $\phi_i$ of bead $i$), always by `jax.grad`.

**Non-slip between neighbours** (`NonSlip`): an exact holonomic constraint. Each bond $b$ has a mid-frame
$q^{mid}_b = q_b \otimes (q_b^{-1} q_{b+1})^{1/2}$, half way between its two beads; the bond direction seen from the
mid-frame is fixed at its rest value $d_b$: $g_b = (t_{1}\cdot\hat r_b, t_{2}\cdot\hat r_b) = 0$ with
$t_{1,2} = R(q^{mid}_b) e'_{1,2}$, $e'_{1,2} \perp d_b$. Its rate form is $J u = 0$: the bond turns with its
mid-frame, i.e. with the mean angular velocity $(\omega_b + \omega_{b+1})/2$ of its beads to first order in their
relative rotation (physics.md §1.3); axial stretching is left to $k_s$ and relative spin about the bond to $k_t$.
It is enforced with Lagrange multipliers in the mobility solve: $f = f^{el} + J^T\lambda$,
$\lambda = -(J M_{eff} J^T)^{-1}(J u^{free} + \kappa g)$, with a weak drift correction of rate $\kappa$
(`relaxation_rate`, 1/time) that only acts on integration error ($g = 0$ is kept exactly in continuous time).

**Rigid fiber** (`RigidFiber`): 6 degrees of freedom (centre, orientation); its motion is the rigid-body response of
the hydrodynamics level.

Which effects exist is the structure of the tree: an absent term is absent from the compiled program.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._energy import AbstractEnergy
from ._flow import LinearFlow, quiescent
from ._hydro import AbstractHydrodynamics
from ._hydro._body_frame import BodyFrameResponse, body_frame_response
from ._hydro._levels import RigidBodyResult, spd_solve
from ._rotation import conjugate, from_matrix, multiply, normalize, rotate, to_matrix


class FiberState(eqx.Module):
    """Flexible-fiber state: `positions` (N, 3) length, `orientations` (N, 4) unit quaternions (w, x, y, z)."""

    positions: Float[Array, "n 3"]
    orientations: Float[Array, "n 4"]


class RigidState(eqx.Module):
    """Rigid-fiber state: `center` (3,) length, `orientation` (4,) unit quaternion (body → lab)."""

    center: Float[Array, " 3"]
    orientation: Float[Array, " 4"]


def _sqrt_quaternion(q):
    """Half rotation of unit quaternions (w ≥ 0 taken): normalize(q + 1)."""
    q = q * jnp.where(q[..., :1] < 0, -1, 1).astype(q.dtype)
    return normalize(q + jnp.asarray([1, 0, 0, 0], dtype=q.dtype))


def mid_frames(orientations):
    """Mid-frame quaternions `(N-1, 4)` of each bond, half way between its two beads."""
    rel = multiply(conjugate(orientations[:-1]), orientations[1:])
    return multiply(orientations[:-1], _sqrt_quaternion(rel))


class NonSlip(eqx.Module):
    """Exact non-slip constraint between neighbours (see module docstring).

    Attributes:
        tangents: `(N-1, 2, 3)` body-frame (mid-frame) unit vectors perpendicular to each rest bond direction.
        relaxation_rate: drift-correction rate $\\kappa$, 1/time.
    """

    tangents: Float[Array, "b 2 3"]
    relaxation_rate: Array = eqx.field(converter=jnp.asarray)

    def _bond_residual(self, x0, x1, q0, q1, tangents):
        """$g_b$ `(2,)` of one bond from its two beads."""
        r = x1 - x0
        rhat = r / jnp.linalg.norm(r)
        rel = multiply(conjugate(q0), q1)
        mid = multiply(q0, _sqrt_quaternion(rel))
        return rotate(mid, tangents) @ rhat

    def residual(self, positions, orientations):
        """Constraint values $g$ `(2(N-1),)`, dimensionless."""
        q = normalize(orientations)
        t = self.tangents.astype(positions.dtype)
        g = jax.vmap(self._bond_residual)(positions[:-1], positions[1:], q[:-1], q[1:], t)
        return g.reshape(-1)

    def jacobian(self, positions, orientations):
        """$J$ `(2(N-1), 6N)`: rate of $g$ per bead velocity (first 3N) and angular velocity (last 3N)."""
        return self.residual_and_jacobian(positions, orientations)[1]

    def residual_and_jacobian(self, positions, orientations):
        """$(g, J)$ in one pass: each bond's value and 2×12 block from one reverse pass of $g_b$ (two cotangents)
        along its two beads' translations and infinitesimal rotations, scattered into place (O(N) work).

        Reverse rather than forward mode (2 outputs, 12 inputs): measured ~20 % cheaper at N = 10, and so is
        its own reverse pass, which a trajectory gradient pays at every stage.
        """
        n = positions.shape[0]
        q = normalize(orientations)
        t = self.tangents.astype(positions.dtype)

        def local(x0, x1, q0, q1, tb):
            def g(x0, x1, p0, p1):
                return self._bond_residual(x0, x1, rotated(p0, q0), rotated(p1, q1), tb)

            zero = jnp.zeros_like(x0)
            value, pullback = jax.vjp(g, x0, x1, zero, zero)  # rotation vectors 0: value = g_b(x0, x1, q0, q1)
            return value, jax.vmap(pullback)(jnp.eye(2, dtype=x0.dtype))

        g, (jx0, jx1, jp0, jp1) = jax.vmap(local)(positions[:-1], positions[1:], q[:-1], q[1:], t)
        eye = jnp.eye(n, dtype=positions.dtype)
        left, right = eye[:-1], eye[1:]  # (N-1, N) one-hot of each bond's beads
        jx = jnp.einsum("bkc,bn->bknc", jx0, left) + jnp.einsum("bkc,bn->bknc", jx1, right)
        jp = jnp.einsum("bkc,bn->bknc", jp0, left) + jnp.einsum("bkc,bn->bknc", jp1, right)
        return g.reshape(-1), jnp.concatenate([jx.reshape(-1, 3 * n), jp.reshape(-1, 3 * n)], axis=1)


def rotated(phi, q):
    r"""$q$ turned by the lab-frame rotation vector $\phi$, to first order: $q + \tfrac12 (0, \phi) \otimes q$.

    Only used for derivatives at $\phi = 0$ (torques, the non-slip Jacobian), where it agrees with the exact
    rotation `from_rotation_vector(phi) ⊗ q` to first order, so the derivatives, and their own derivatives with
    respect to the state, are the same; it skips the angle's norm, sine, cosine and small-angle branches
    (measured: the non-slip Jacobian's reverse pass, paid at every stage of a trajectory gradient, ~25 % cheaper).
    """
    return q + 0.5 * multiply(jnp.concatenate([jnp.zeros_like(phi[..., :1]), phi], axis=-1), q)


def generalized_forces(energy_fn, positions, orientations):
    """Forces `(N, 3)` and torques `(N, 3)` of an energy `U(x, q)`.

    $-\\partial U/\\partial x$ and $-\\partial U/\\partial\\phi$ ($\\phi$: lab-frame rotation of each bead).
    """

    def u(x, phi):
        return energy_fn(x, rotated(phi, orientations))

    gx, gphi = jax.grad(u, argnums=(0, 1))(positions, jnp.zeros_like(positions))
    return -gx, -gphi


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
    """

    energies: tuple[AbstractEnergy, ...]
    hydrodynamics: AbstractHydrodynamics
    bead_radius: Array = eqx.field(converter=jnp.asarray)
    viscosity: Array = eqx.field(converter=jnp.asarray)
    flow: LinearFlow | None = None
    non_slip: NonSlip | None = None

    def __check_init__(self):
        names = [e.name for e in self.energies]
        if len(set(names)) != len(names):
            raise ValueError(f"Each energy term may appear once, got {names}.")

    def energy(self, state: FiberState):
        """Total energy (force·length)."""
        x, q = state.positions, normalize(state.orientations)
        return sum((e(x, q) for e in self.energies), start=jnp.zeros((), x.dtype))

    def _flow(self, dtype):
        return self.flow.astype(dtype) if self.flow is not None else quiescent(dtype)

    def dynamics(self, state: FiberState) -> BeadDynamics:
        """Forces by term, constraint forces and the resulting bead motion at `state`."""
        x, q = state.positions, normalize(state.orientations)
        n = x.shape[0]
        dtype = x.dtype
        a = self.bead_radius.astype(dtype)
        eta = self.viscosity.astype(dtype)
        forces, torques = {}, {}
        for term in self.energies:
            forces[term.name], torques[term.name] = generalized_forces(term, x, q)
        f_total = sum(forces.values(), start=jnp.zeros_like(x))
        t_total = sum(torques.values(), start=jnp.zeros_like(x))
        f = jnp.concatenate([f_total.reshape(-1), t_total.reshape(-1)])
        flow = self._flow(dtype)
        response = self.hydrodynamics.linear_response(x, flow, a, eta)
        u = response.velocities(f)
        if self.flow is not None:
            u = u + jnp.concatenate([flow.velocity(x).reshape(-1), jnp.tile(flow.angular_velocity, n)])
        if self.non_slip is not None:
            g, jac = self.non_slip.residual_and_jacobian(x, q)
            a_mat = jac @ response.m_eff @ jac.T
            rate = self.non_slip.relaxation_rate.astype(dtype)
            lam = -spd_solve(a_mat, jac @ u + rate * g, "Non-slip constraint matrix", check=False)
            fc = jac.T @ lam
            u = u + response.m_eff @ fc
            f = f + fc
            forces["non_slip"] = fc[: 3 * n].reshape(n, 3)
            torques["non_slip"] = fc[3 * n :].reshape(n, 3)
        einstein = self.hydrodynamics.bead_stresslets_without_unknowns(flow, n, a, eta, dtype)
        stresslets = response.stresslets(f, n, einstein)
        return BeadDynamics(
            velocities=u[: 3 * n].reshape(n, 3),
            angular_velocities=u[3 * n :].reshape(n, 3),
            forces=forces,
            torques=torques,
            hydrodynamic_forces=-f[: 3 * n].reshape(n, 3),
            hydrodynamic_torques=-f[3 * n :].reshape(n, 3),
            stresslets=stresslets,
        )

    def vector_field(self, t, state: FiberState) -> FiberState:
        """$d(x, q)/dt$: bead velocities and $\\dot q = \\tfrac12(0,\\omega)\\otimes q$."""
        d = self.dynamics(state)
        omega = jnp.concatenate([jnp.zeros_like(d.angular_velocities[:, :1]), d.angular_velocities], -1)
        return FiberState(d.velocities, 0.5 * multiply(omega, state.orientations))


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

    def vector_field(self, t, state: RigidState) -> RigidState:
        """$d(x_c, q)/dt = (U, \\tfrac12(0, \\Omega)\\otimes q)$."""
        r = self.response(state)
        omega = jnp.concatenate([jnp.zeros_like(r.angular_velocity[:1]), r.angular_velocity])
        return RigidState(r.velocity, 0.5 * multiply(omega, state.orientation))


# ----------------------------------------------------------------------------------------------------------
# Shapes and rest data (host side, NumPy): build positions and frames, then the model's rest parameters.


def _frame_along(direction):
    """A rotation matrix whose third column is `direction` (unit)."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    helper = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = helper - d * (helper @ d)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return np.stack([e1, e2, d], axis=1)


def frames_along_bonds(positions):
    """Bead frames (N, 4) with body axis 3 along the chain tangent, parallel-transported bond to bond.

    Bead $i < N$ has axis 3 along bond $i$; the last bead takes the frame of the last bond.
    """
    x = np.asarray(positions, float)
    n = x.shape[0]
    if n == 1:
        return np.array([[1.0, 0, 0, 0]])
    t = x[1:] - x[:-1]
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    mats = [_frame_along(t[0])]
    for b in range(1, n - 1):
        prev = mats[-1]
        axis = np.cross(t[b - 1], t[b])
        s, c = np.linalg.norm(axis), float(t[b - 1] @ t[b])
        if s < 1e-14:
            rot = np.eye(3)
        else:
            k = axis / s
            kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            rot = np.eye(3) + s * kx + (1 - c) * kx @ kx
        mats.append(rot @ prev)
    mats.append(mats[-1])
    return np.stack([from_matrix(m) for m in mats])


def straight_positions(n_beads, bond_length, direction=(1.0, 0.0, 0.0), center=(0.0, 0.0, 0.0)):
    """`(N, 3)` positions of a straight chain with centre-to-centre spacing `bond_length`."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    s = (np.arange(n_beads) - (n_beads - 1) / 2) * bond_length
    return np.asarray(center, float) + s[:, None] * d


def helix_positions(n_beads, bond_length, radius, pitch):
    """`(N, 3)` positions on a helix about z (radius, pitch: length per turn), consecutive beads `bond_length` apart."""
    # the angle step that gives the requested chord length (chord grows monotonically on (0, π]): bisection

    def chord(dphi):
        return np.sqrt((2 * radius * np.sin(dphi / 2)) ** 2 + (pitch * dphi / (2 * np.pi)) ** 2) - bond_length

    lo, hi = 1e-12, np.pi
    if chord(hi) < 0:
        raise ValueError(f"helix radius {radius} and pitch {pitch} are too small for bond length {bond_length}.")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if chord(mid) < 0 else (lo, mid)
    dphi = 0.5 * (lo + hi)
    phi = dphi * (np.arange(n_beads) - (n_beads - 1) / 2)
    return np.stack([radius * np.cos(phi), radius * np.sin(phi), pitch * phi / (2 * np.pi)], axis=1)


def rest_rotations(orientations):
    """Rest relative rotations `(N-1, 4)` of each bond, $q_b^{-1} q_{b+1}$, from rest frames."""
    q = np.asarray(orientations, float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return np.asarray(multiply(conjugate(jnp.asarray(q[:-1])), jnp.asarray(q[1:])))


def non_slip_tangents(positions, orientations):
    """Mid-frame tangents `(N-1, 2, 3)` perpendicular to each rest bond direction."""
    x = np.asarray(positions, float)
    q = jnp.asarray(np.asarray(orientations, float))
    mids = np.asarray(mid_frames(normalize(q)))
    r = x[1:] - x[:-1]
    rhat = r / np.linalg.norm(r, axis=1, keepdims=True)
    out = []
    for b in range(len(r)):
        rotated = np.asarray(rotate(jnp.asarray(mids[b]), jnp.eye(3)))  # row i = R e_i, i.e. Rᵀ
        d_body = rotated @ rhat[b]  # Rᵀ r̂: the rest bond direction in the mid-frame
        e = _frame_along(d_body)
        out.append(np.stack([e[:, 0], e[:, 1]]))
    return np.stack(out)
