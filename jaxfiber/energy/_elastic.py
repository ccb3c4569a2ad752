r"""PSM bond elasticity: stretching, bending and torsion between neighbouring beads.

Bond $b$ joins beads $b$ and $b+1$, $r_b = x_{b+1} - x_b$.

* Stretching: $U_s = \sum_b \tfrac12 k_s (|r_b| - r_0)^2$, so $F^s = -k_s(|r| - r_0)\hat r$.
* Bending and torsion act on the relative rotation of the two beads of a bond. With bead orientations $q_b$
  (body → lab) and the rest relative rotation $q^0_b$, the deviation $\delta_b = (q^0_b)^{-1} (q_b^{-1} q_{b+1})$
  has rotation vector $\phi_b$ (radians, in the rest frame of bead $b+1$ seen from bead $b$; body axis 3 is
  the fiber tangent). Its components 1, 2 are the bending angle vector $\theta_b - \theta_{b0}$ and component 3
  the torsion angle $\theta_t - \theta_{t0}$:
  $U_b = \sum_b \tfrac12 k_b (\phi_{b,1}^2 + \phi_{b,2}^2)$, $U_t = \sum_b \tfrac12 k_t \phi_{b,3}^2$,
  whence $T^b = -k_b(\theta_b - \theta_{b0})$ and $T^t = -k_t(\theta_t - \theta_{t0})$ (torques are minus the
  derivative of the energy with respect to an infinitesimal rotation of a bead). Curved and helical rest shapes
  enter through $q^0_b$.

Units: $k_s$ force/length, $k_b$ and $k_t$ force·length (per radian²), $r_0$ length. PSM values for a bond of
a cylinder of radius $a$: $k_s = \pi a E/2$, $k_b = \pi a^3 E/8$, $k_t = \pi a^3 G/4$.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array

from ..geometry import conjugate, multiply, to_rotation_vector
from ._base import AbstractEnergy, scalar_param


def stretch_energy(positions, stiffness, rest_length):
    """$\\sum_b \\tfrac12 k_s(|x_{b+1} - x_b| - r_0)^2$; `rest_length` scalar or `(N-1,)`."""
    r = positions[1:] - positions[:-1]
    length = jnp.sqrt(jnp.sum(r * r, axis=-1))
    return 0.5 * jnp.sum(stiffness * (length - rest_length) ** 2)


def bond_deviation(orientations, rest_rotations):
    """Rotation vectors `(N-1, 3)` of each bond's deviation from its rest relative rotation (radians)."""
    rel = multiply(conjugate(orientations[:-1]), orientations[1:])
    return to_rotation_vector(multiply(conjugate(rest_rotations), rel))


def bend_energy(orientations, stiffness, rest_rotations):
    """$\\sum_b \\tfrac12 k_b |\\theta_b - \\theta_{b0}|^2$ (perpendicular part of the bond deviation)."""
    phi = bond_deviation(orientations, rest_rotations)
    return 0.5 * jnp.sum(stiffness * (phi[:, 0] ** 2 + phi[:, 1] ** 2))


def twist_energy(orientations, stiffness, rest_rotations):
    """$\\sum_b \\tfrac12 k_t (\\theta_t - \\theta_{t0})^2$ (tangential part of the bond deviation)."""
    phi = bond_deviation(orientations, rest_rotations)
    return 0.5 * jnp.sum(stiffness * phi[:, 2] ** 2)


class Stretch(AbstractEnergy):
    """Bond stretching. `stiffness` $k_s$ (force/length), `rest_length` $r_0$ (length, scalar or per bond)."""

    name: ClassVar[str] = "stretch"
    stiffness: Array = eqx.field(converter=lambda v: scalar_param(v, "stiffness", "force/length"))
    rest_length: Array = eqx.field(converter=lambda v: scalar_param(v, "rest_length", "length"))

    def __call__(self, positions, orientations):
        dtype = positions.dtype  # parameters follow the state's dtype (float32 in, float32 out)
        return stretch_energy(positions, self.stiffness.astype(dtype), self.rest_length.astype(dtype))


class Bend(AbstractEnergy):
    """Bond bending. `stiffness` $k_b$ (force·length/rad²); `rest_rotations` `(N-1, 4)` quaternions."""

    name: ClassVar[str] = "bend"
    stiffness: Array = eqx.field(converter=lambda v: scalar_param(v, "stiffness", "force·length"))
    rest_rotations: Array

    def __call__(self, positions, orientations):
        dtype = orientations.dtype
        return bend_energy(orientations, self.stiffness.astype(dtype), jnp.asarray(self.rest_rotations, dtype))


class Twist(AbstractEnergy):
    """Bond torsion. `stiffness` $k_t$ (force·length/rad²); `rest_rotations` `(N-1, 4)` quaternions."""

    name: ClassVar[str] = "twist"
    stiffness: Array = eqx.field(converter=lambda v: scalar_param(v, "stiffness", "force·length"))
    rest_rotations: Array

    def __call__(self, positions, orientations):
        dtype = orientations.dtype
        return twist_energy(orientations, self.stiffness.astype(dtype), jnp.asarray(self.rest_rotations, dtype))
