r"""Imposed linear flows $u^\infty(x) = L\cdot x$.

$L_{ij} = \partial u_i/\partial x_j$ (units 1/time) is traceless (incompressible fluid). Its symmetric part is the
strain rate $E = (L + L^T)/2$ and its antisymmetric part the fluid's angular velocity
$\Omega^\infty_i = -\tfrac12 \varepsilon_{ijk} L_{jk}$ (half the vorticity). Simple shear $u = \dot\gamma\, y\, e_x$
has $L_{xy} = \dot\gamma$, $E = (\dot\gamma/2)(e_xe_y + e_ye_x)$ and $\Omega^\infty = -(\dot\gamma/2) e_z$.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._misc import check_value, float_dtype, is_concrete

_TRACE_RTOL = 1e-10


class LinearFlow(eqx.Module):
    """A linear ambient flow given by its velocity gradient.

    Attributes:
        velocity_gradient: $L_{ij} = \\partial u_i/\\partial x_j$, shape `(3, 3)`, units 1/time; traceless.
    """

    velocity_gradient: Float[Array, "3 3"]

    def __init__(self, velocity_gradient: Float[ArrayLike, "3 3"], dtype=None):
        dtype = dtype if dtype is not None else float_dtype(velocity_gradient)
        L = jnp.asarray(velocity_gradient, dtype=dtype)
        if L.shape != (3, 3):
            raise ValueError(f"`velocity_gradient` must have shape (3, 3) (units 1/time), got {L.shape}.")
        if is_concrete(L):
            Ln = np.asarray(L, dtype=np.float64)
            if not np.all(np.isfinite(Ln)):
                raise ValueError(f"`velocity_gradient` must be finite, got {Ln.tolist()}.")
            scale = max(float(np.abs(Ln).max()), 1e-300)
            rtol = _trace_rtol(dtype)
            if abs(np.trace(Ln)) > rtol * scale * 3 + 1e-300:
                raise ValueError(
                    f"`velocity_gradient` must be traceless (incompressible flow), got trace "
                    f"{np.trace(Ln):.6g} for {Ln.tolist()}; subtract trace/3 from the diagonal."
                )
        self.velocity_gradient = L

    def astype(self, dtype) -> LinearFlow:
        """The same flow with its velocity gradient in `dtype` (dtype follows the state)."""
        if self.velocity_gradient.dtype == dtype:
            return self
        return LinearFlow(self.velocity_gradient.astype(dtype), dtype=dtype)

    @property
    def strain_rate(self) -> Float[Array, "3 3"]:
        """$E = (L + L^T)/2$, shape `(3, 3)`, 1/time."""
        L = self.velocity_gradient
        return 0.5 * (L + L.T)

    @property
    def angular_velocity(self) -> Float[Array, " 3"]:
        """$\\Omega^\\infty = \\tfrac12 \\nabla\\times u^\\infty$, shape `(3,)`, rad/time."""
        L = self.velocity_gradient
        return 0.5 * jnp.stack([L[2, 1] - L[1, 2], L[0, 2] - L[2, 0], L[1, 0] - L[0, 1]])

    def velocity(self, x: Float[ArrayLike, "n 3"]) -> Float[Array, "n 3"]:
        """$u^\\infty(x) = L\\cdot x$ at points `x` (shape `(n, 3)`, length) → `(n, 3)`, length/time."""
        return jnp.asarray(x) @ self.velocity_gradient.T


def simple_shear(shear_rate: float | ArrayLike, dtype=None) -> LinearFlow:
    """Simple shear $u = \\dot\\gamma\\, y\\, e_x$ (flow x, gradient y, vorticity −z); `shear_rate` in 1/time."""
    dtype = dtype if dtype is not None else float_dtype(shear_rate)
    g = jnp.asarray(shear_rate, dtype=dtype)
    return LinearFlow(jnp.zeros((3, 3), dtype).at[0, 1].set(g))


def planar_extension(rate: float | ArrayLike, dtype=None) -> LinearFlow:
    """Planar extension $u = \\dot\\epsilon(x, -y, 0)$; `rate` in 1/time."""
    dtype = dtype if dtype is not None else float_dtype(rate)
    e = jnp.asarray(rate, dtype=dtype)
    return LinearFlow(jnp.diag(jnp.stack([e, -e, jnp.zeros_like(e)])))


def uniaxial_extension(rate: float | ArrayLike, dtype=None) -> LinearFlow:
    """Uniaxial extension along x, $u = \\dot\\epsilon(x, -y/2, -z/2)$; `rate` in 1/time."""
    dtype = dtype if dtype is not None else float_dtype(rate)
    e = jnp.asarray(rate, dtype=dtype)
    return LinearFlow(jnp.diag(jnp.stack([e, -0.5 * e, -0.5 * e])))


def quiescent(dtype=None) -> LinearFlow:
    """No imposed flow."""
    dtype = dtype if dtype is not None else float_dtype()
    return LinearFlow(jnp.zeros((3, 3), dtype))


def _trace_rtol(dtype) -> float:
    return max(_TRACE_RTOL, 30 * float(jnp.finfo(dtype).eps))  # round-off of the dtype


def checked_flow(flow: LinearFlow) -> LinearFlow:
    """`flow` with its velocity gradient checked finite and traceless at run time when it is traced.

    A concrete gradient was checked by `LinearFlow` (a `ValueError` with its values). A traced one (a gradient
    passed into `jit`, `vmap` or `grad`) gets the same check as an `eqx.error_if` on the returned flow's gradient,
    so that a compiled call cannot return numbers for a compressible flow. Public entry points call this once on
    what the user gave; `LinearFlow` itself does not, since the library builds flows inside every traced step.
    """
    L = flow.velocity_gradient
    if is_concrete(L):
        return flow
    rtol = _trace_rtol(L.dtype)

    def bad(m):
        return ~jnp.all(jnp.isfinite(m)) | (jnp.abs(jnp.trace(m)) > rtol * jnp.max(jnp.abs(m)) * 3)

    message = (
        "`velocity_gradient` must be finite and traceless (incompressible flow); subtract trace/3 from the diagonal."
    )
    return LinearFlow(check_value(L, bad, message), dtype=L.dtype)


def as_flow(velocity_gradient, dtype) -> LinearFlow:
    """Accept a `LinearFlow`, a `(3, 3)` velocity gradient (1/time) or `None` (quiescent), checked finite and
    traceless: a `ValueError` for concrete values, a run-time error (`checked_flow`) for traced ones."""
    if velocity_gradient is None:
        return quiescent(dtype)
    if isinstance(velocity_gradient, LinearFlow):
        velocity_gradient = velocity_gradient.velocity_gradient
    return checked_flow(LinearFlow(velocity_gradient, dtype=dtype))
