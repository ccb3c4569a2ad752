"""Generalized forces: bead forces and torques of an energy by `jax.grad` (positions, infinitesimal rotations)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..geometry import multiply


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
