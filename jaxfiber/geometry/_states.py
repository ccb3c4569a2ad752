"""Fiber states: what evolves in time (bead positions and orientations, or a rigid body's pose)."""

from __future__ import annotations

import equinox as eqx
from jaxtyping import Array, Float


class FiberState(eqx.Module):
    """Flexible-fiber state: `positions` (N, 3) length, `orientations` (N, 4) unit quaternions (w, x, y, z)."""

    positions: Float[Array, "n 3"]
    orientations: Float[Array, "n 4"]


class RigidState(eqx.Module):
    """Rigid-fiber state: `center` (3,) length, `orientation` (4,) unit quaternion (body → lab)."""

    center: Float[Array, " 3"]
    orientation: Float[Array, " 4"]
