r"""The eleven scalar functions of the equal-sphere far-field grand mobility, overlap-regularised.

Durlofsky–Brady–Bossis normalisation (prefactors $1/(6\pi\eta a^n)$ are applied by the caller), $\rho = r/a$.
For $\rho \ge 2$ the Rotne–Prager–Yamakawa (+Faxén) forms; for $\rho < 2$ the generalized RPY overlap forms of
Wajnryb et al. (2013) / Zuk et al. (2014). All eleven are continuous and C¹ at $\rho = 2$; at $\rho = 0$ the overlap
branch equals the self mobility ($x^a = y^a = 1$, $x^c = y^c = 3/4$, $x^m = y^m = z^m = 9/10$, others 0).
Reference: docs/physics.md §2.4.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


class PairScalars(NamedTuple):
    xa: jnp.ndarray
    ya: jnp.ndarray
    yb: jnp.ndarray
    xc: jnp.ndarray
    yc: jnp.ndarray
    xg: jnp.ndarray
    yg: jnp.ndarray
    yh: jnp.ndarray
    xm: jnp.ndarray
    ym: jnp.ndarray
    zm: jnp.ndarray


def far_scalars(rho) -> PairScalars:
    """Far branch ($\\rho \\ge 2$); singular at $\\rho = 0$, so only evaluate it on safe inputs."""
    i1, i2, i3, i4, i5 = 1 / rho, 1 / rho**2, 1 / rho**3, 1 / rho**4, 1 / rho**5
    return PairScalars(
        xa=1.5 * i1 - i3,
        ya=0.75 * i1 + 0.5 * i3,
        yb=-0.75 * i2,
        xc=0.75 * i3,
        yc=-0.375 * i3,
        xg=2.25 * i2 - 3.6 * i4,
        yg=1.2 * i4,
        yh=-1.125 * i3,
        xm=-4.5 * i3 + 10.8 * i5,
        ym=2.25 * i3 - 7.2 * i5,
        zm=1.8 * i5,
    )


def overlap_scalars(rho) -> PairScalars:
    """Overlap branch ($\\rho < 2$): polynomials, finite everywhere."""
    r2, r3 = rho**2, rho**3
    return PairScalars(
        xa=1 - 3 * rho / 16,
        ya=1 - 9 * rho / 32,
        yb=-3 * rho / 8 + 9 * r2 / 64,
        xc=0.75 - 27 * rho / 64 + 3 * r3 / 128,
        yc=0.75 - 81 * rho / 128 + 15 * r3 / 256,
        xg=9 * rho / 20 - 9 * r2 / 64,
        yg=9 * rho / 40 - 3 * r2 / 32,
        yh=-27 * rho / 128 + 9 * r3 / 256,
        xm=0.9 - 27 * rho / 32 + 9 * r3 / 128,
        ym=0.9 - 45 * rho / 64 + 9 * r3 / 128,
        zm=0.9 - 9 * rho / 16 + 9 * r3 / 256,
    )


def pair_scalars(rho) -> PairScalars:
    """Both branches joined at $\\rho = 2$, with NaN-safe gradients (the far branch never sees $\\rho < 2$)."""
    far = rho >= 2
    far_vals = far_scalars(jnp.where(far, rho, 2 * jnp.ones_like(rho)))
    near_vals = overlap_scalars(jnp.where(far, 2 * jnp.ones_like(rho), rho))
    return PairScalars(*(jnp.where(far, f, n) for f, n in zip(far_vals, near_vals, strict=True)))
