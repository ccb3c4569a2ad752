"""The energy interface: every elastic or external effect is a term U(x, q) of the fiber's state."""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float


class AbstractEnergy(eqx.Module):
    """An energy term of the bead state; forces and torques are `-grad` of the sum of terms.

    `__call__(positions (N,3) [length], orientations (N,4) [unit quaternions]) -> energy [force·length]`.
    """

    name: eqx.AbstractClassVar[str]

    @abc.abstractmethod
    def __call__(self, positions: Float[Array, "n 3"], orientations: Float[Array, "n 4"]) -> Array:
        raise NotImplementedError


def scalar_param(value, name: str, unit: str):
    """Canonicalise a parameter to an array (dtype kept); shape checked at construction (trace time)."""
    arr = jnp.asarray(value)
    if not jnp.issubdtype(arr.dtype, jnp.inexact):
        arr = arr.astype(jnp.result_type(float))
    if arr.ndim > 1:
        raise ValueError(f"`{name}` ({unit}) must be a scalar or one value per bond, got shape {arr.shape}.")
    return arr
