"""Effects beyond the bonds: a constant body force per bead and soft excluded volume."""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ._base import AbstractEnergy, scalar_param


def body_force_energy(positions, force):
    """$-\\sum_i g\\cdot x_i$: potential of a constant force `force` (3,) on every bead."""
    return -jnp.sum(positions @ force)


def excluded_volume_energy(positions, stiffness, contact_distance, mask):
    """$\\sum_{i<j,\\,|i-j|\\ge2} \\tfrac12 k (\\sigma - r_{ij})^2$ for $r_{ij} < \\sigma$ (soft, C¹ repulsion)."""
    d = positions[:, None, :] - positions[None, :, :]
    r2 = jnp.sum(d * d, axis=-1)
    safe = mask & (r2 > 0)
    r = jnp.sqrt(jnp.where(safe, r2, jnp.ones_like(r2)))
    overlap = jnp.where(safe, jnp.maximum(contact_distance - r, 0), 0)
    return 0.25 * stiffness * jnp.sum(overlap**2)  # each pair counted twice


class BodyForce(AbstractEnergy):
    """Constant force on each bead (e.g. buoyancy-corrected gravity), `force` (3,), units force."""

    name: ClassVar[str] = "body_force"
    force: Array = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        if self.force.shape != (3,):
            raise ValueError(f"`force` must have shape (3,) (force per bead), got {self.force.shape}.")

    def __call__(self, positions, orientations):
        return body_force_energy(positions, self.force.astype(positions.dtype))


class ExcludedVolume(AbstractEnergy):
    """Soft repulsion between non-neighbouring beads closer than `contact_distance` (length).

    `stiffness` in force/length. Neighbours (|i − j| = 1) are excluded: their spacing is set by the bond.
    """

    name: ClassVar[str] = "excluded_volume"
    stiffness: Array = eqx.field(converter=lambda v: scalar_param(v, "stiffness", "force/length"))
    contact_distance: Array = eqx.field(converter=lambda v: scalar_param(v, "contact_distance", "length"))
    n_beads: int = eqx.field(static=True)

    def __call__(self, positions, orientations):
        idx = np.arange(self.n_beads)
        mask = jnp.asarray(np.abs(idx[:, None] - idx[None, :]) >= 2)
        return excluded_volume_energy(positions, self.stiffness, self.contact_distance, mask)
