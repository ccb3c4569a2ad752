r"""Held fiber ends as exact holonomic constraints (tethered, pinned, clamped), solved like non-slip.

An end bead $e$ (the first or last of the chain) can be held:

* **tethered**: its centre at the point $p$: $g = x_e - p$ (3 rows, length); it turns freely.
* **pinned**: centre held and rotation about one lab axis $\hat n$ only (a hinge): besides $x_e - p$, the bead's
  body-frame axis $n_b$ ($R(q_e^0) n_b = \hat n$ at the start) stays along $\hat n$: $g = (m_1, m_2)\cdot R(q_e) n_b$
  (2 rows, dimensionless) with $m_{1,2} \perp \hat n$.
* **clamped**: centre and orientation held: $x_e - p$ and the rotation vector of $q_e \otimes (q^0_e)^{-1}$ (3 rows,
  rad).

The rows join the non-slip rows in one Lagrange-multiplier solve (`jaxfiber.dynamics.FlexibleFiber.dynamics`):
$f = f^{el} + J^T\lambda$, $\lambda = -(J M J^T)^{-1}(J u^{free} + \kappa g)$, with the same weak drift
correction of rate $\kappa$ (`relaxation_rate`, 1/time). $J^T\lambda$ restricted to these rows is the reaction
of the holder on the end bead: a force (force) and, when the rotation is held, a torque (force·length).

`RigidTether` is the rigid body's counterpart: one body point (a bead centre) held at a lab point.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from ..geometry import conjugate, multiply, normalize, rotate, to_rotation_vector
from ._generalized import rotated
from ._rows import BeadRows

HOLDS = ("tethered", "pinned", "clamped")
"""Ways an end can be held (a `free` end has no constraint)."""

ROWS = {"tethered": 3, "pinned": 5, "clamped": 6}
"""Constraint rows of each way of holding."""


class HeldEnd(eqx.Module):
    """One held end bead (see module docstring).

    Attributes:
        bead: index of the end bead, non-negative (static).
        hold: `"tethered"`, `"pinned"` or `"clamped"` (static).
        point: `(3,)` the held centre (length, lab frame).
        frame: `(4,)` the held orientation $q^0_e$ (unit quaternion, body → lab; clamped and pinned).
        axis_body: `(3,)` the hinge axis in the bead's body frame (pinned; unit).
        normals: `(2, 3)` lab unit vectors perpendicular to the hinge axis (pinned).
    """

    bead: int = eqx.field(static=True)
    hold: str = eqx.field(static=True)
    point: Array
    frame: Array
    axis_body: Array
    normals: Array

    def __check_init__(self):
        if self.hold not in HOLDS:
            raise ValueError(f"`hold` must be one of {', '.join(HOLDS)}, got {self.hold!r}.")

    def residual(self, x, q):
        """$g$ of this end `(rows,)` from the end bead's centre `(3,)` and orientation `(4,)`."""
        dtype = x.dtype
        g = [x - self.point.astype(dtype)]
        if self.hold == "clamped":
            g.append(to_rotation_vector(multiply(q, conjugate(self.frame.astype(dtype)))))
        elif self.hold == "pinned":
            g.append(self.normals.astype(dtype) @ rotate(q, self.axis_body.astype(dtype)))
        return jnp.concatenate(g)


class EndConstraints(eqx.Module):
    """The held ends of a flexible fiber, as constraint rows on its 6N generalized velocities.

    Attributes:
        ends: tuple of `HeldEnd` (one or two).
        relaxation_rate: drift-correction rate $\\kappa$, 1/time.
    """

    name: ClassVar[str] = "ends"
    ends: tuple[HeldEnd, ...]
    relaxation_rate: Array = eqx.field(converter=jnp.asarray)

    def residual(self, positions, orientations):
        """Constraint values $g$ (length for centres, rad or 1 for orientations), stacked end by end."""
        q = normalize(orientations)
        return jnp.concatenate([e.residual(positions[e.bead], q[e.bead]) for e in self.ends])

    def residual_and_rows(self, positions, orientations):
        """$(g, J)$ with $J$ as one `BeadRows` per end (its rows on its one bead: translations, lab-frame
        rotations), each end's block by forward mode along its bead's 6 coordinates (a Python loop over at most
        two ends)."""
        q = normalize(orientations)
        values, rows = [], []
        for e in self.ends:
            x0, q0 = positions[e.bead], q[e.bead]
            g = lambda dx, phi, e=e, x0=x0, q0=q0: e.residual(x0 + dx, rotated(phi, q0))
            zero = jnp.zeros_like(x0)
            jx, jp = jax.jacfwd(g, argnums=(0, 1))(zero, zero)
            values.append(e.residual(x0, q0))
            rows.append(BeadRows(jnp.stack([jx, jp], axis=1)[None, :, None], start=e.bead))
        return jnp.concatenate(values), tuple(rows)

    def residual_and_jacobian(self, positions, orientations):
        """$(g, J)$: $J$ dense `(rows, 6N)` over bead translations then lab-frame rotations (the non-slip layout)."""
        n = positions.shape[0]
        g, rows = self.residual_and_rows(positions, orientations)
        return g, jnp.concatenate([r.dense(n) for r in rows])


class RigidTether(eqx.Module):
    """A rigid fiber's pivot: the centre of bead `bead` (static) held at the lab point `point` (length); the body
    turns freely about it. `relaxation_rate` $\\kappa$ (1/time) corrects drift."""

    name: ClassVar[str] = "ends"
    bead: int = eqx.field(static=True)
    point: Array
    relaxation_rate: Array = eqx.field(converter=jnp.asarray)
