r"""Orthonormal basis of symmetric traceless 3×3 tensors (the 5-vector form of stresslets and strain rates).

$Y_1 = (e_xe_y + e_ye_x)/\sqrt2$, $Y_2 = -(e_ye_z + e_ze_y)/\sqrt2$, $Y_3 = (2e_ze_z - e_xe_x - e_ye_y)/\sqrt6$,
$Y_4 = -(e_xe_z + e_ze_x)/\sqrt2$, $Y_5 = (e_xe_x - e_ye_y)/\sqrt2$ (the basis of GRPY). With $Y_m:Y_n = \delta_{mn}$,
$s_m = Y_m:S$, $S = \sum_m s_m Y_m$ and $S:E = s\cdot e$, so the grand mobility is symmetric in these coordinates.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

_r2 = np.sqrt(2.0)
_r6 = np.sqrt(6.0)
BASIS = np.zeros((5, 3, 3))
BASIS[0, 0, 1] = BASIS[0, 1, 0] = 1 / _r2
BASIS[1, 1, 2] = BASIS[1, 2, 1] = -1 / _r2
BASIS[2] = np.diag([-1.0, -1.0, 2.0]) / _r6
BASIS[3, 0, 2] = BASIS[3, 2, 0] = -1 / _r2
BASIS[4] = np.diag([1.0, -1.0, 0.0]) / _r2


def basis(dtype):
    """The basis as a `(5, 3, 3)` array of `dtype`."""
    return jnp.asarray(BASIS, dtype=dtype)


def to_five(tensor):
    """Symmetric traceless `(..., 3, 3)` → `(..., 5)` coordinates $s_m = Y_m : S$."""
    tensor = jnp.asarray(tensor)
    return jnp.einsum("mij,...ij->...m", basis(tensor.dtype), tensor)


def from_five(s):
    """`(..., 5)` coordinates → symmetric traceless `(..., 3, 3)` tensor $\\sum_m s_m Y_m$."""
    s = jnp.asarray(s)
    return jnp.einsum("mij,...m->...ij", basis(s.dtype), s)
