r"""The exact non-slip constraint between neighbouring beads, and its value and Jacobian.

**Non-slip between neighbours** (`NonSlip`): an exact holonomic constraint. Each bond $b$ has a mid-frame
$q^{mid}_b = q_b \otimes (q_b^{-1} q_{b+1})^{1/2}$, half way between its two beads; the bond direction seen from the
mid-frame is fixed at its rest value $d_b$: $g_b = (t_{1}\cdot\hat r_b, t_{2}\cdot\hat r_b) = 0$ with
$t_{1,2} = R(q^{mid}_b) e'_{1,2}$, $e'_{1,2} \perp d_b$. Its rate form is $J u = 0$: the bond turns with its
mid-frame, i.e. with the mean angular velocity $(\omega_b + \omega_{b+1})/2$ of its beads to first order in their
relative rotation (docs/physics.md §1.3); axial stretching is left to $k_s$ and relative spin about the bond to $k_t$.
It is enforced with Lagrange multipliers in the mobility solve: $f = f^{el} + J^T\lambda$,
$\lambda = -(J M_{eff} J^T)^{-1}(J u^{free} + \kappa g)$, with a weak drift correction of rate $\kappa$
(`relaxation_rate`, 1/time) that only acts on integration error ($g = 0$ is kept exactly in continuous time).

The constraint is solved together with the mobility in `jaxfiber.dynamics.FlexibleFiber.dynamics`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..geometry import conjugate, frame_along, multiply, normalize, rotate
from ._generalized import rotated
from ._rows import BeadRows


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

    def residual_and_rows(self, positions, orientations):
        """$(g, J)$ in one pass, $J$ as its per-bond blocks (`BeadRows`, 2 rows on 2 beads per bond, O(N)): each
        bond's value and 2×12 block from one reverse pass of $g_b$ (two cotangents) along its two beads'
        translations and infinitesimal rotations.

        Reverse rather than forward mode (2 outputs, 12 inputs): measured ~20 % cheaper at N = 10, and so is
        its own reverse pass, which a trajectory gradient pays at every stage.
        """
        q = normalize(orientations)
        t = self.tangents.astype(positions.dtype)

        def local(x0, x1, q0, q1, tb):
            def g(x0, x1, p0, p1):
                return self._bond_residual(x0, x1, rotated(p0, q0), rotated(p1, q1), tb)

            zero = jnp.zeros_like(x0)
            value, pullback = jax.vjp(g, x0, x1, zero, zero)  # rotation vectors 0: value = g_b(x0, x1, q0, q1)
            return value, jax.vmap(pullback)(jnp.eye(2, dtype=x0.dtype))

        g, (jx0, jx1, jp0, jp1) = jax.vmap(local)(positions[:-1], positions[1:], q[:-1], q[1:], t)
        left, right = jnp.stack([jx0, jp0], axis=2), jnp.stack([jx1, jp1], axis=2)  # (N-1, 2, field, 3)
        return g.reshape(-1), BeadRows(jnp.stack([left, right], axis=2), start=0)

    def residual_and_jacobian(self, positions, orientations):
        """$(g, J)$ with $J$ dense `(2(N-1), 6N)` (translations then lab-frame rotations): `residual_and_rows`
        scattered into place."""
        g, rows = self.residual_and_rows(positions, orientations)
        return g, rows.dense(positions.shape[0])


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
        e = frame_along(d_body)
        out.append(np.stack([e[:, 0], e[:, 1]]))
    return np.stack(out)
