"""The rigid fiber's exact in-plane orbit in simple shear: its rheology by quadrature over the angle."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..flow import simple_shear
from ..hydro import as_hydrodynamics
from ._kinematics import aspect_ratio_from_period
from ._stress import _map, intrinsic_quantities

# ----------------------------------------------------------------------------------------------------------
# Rigid fibers: exact in-plane orbit by quadrature over the angle


def _in_plane_rotation(phi, dtype):
    c, s = jnp.cos(phi), jnp.sin(phi)
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])]).astype(dtype)


def rigid_in_plane_orbit(
    body_positions,
    *,
    bead_radius,
    viscosity,
    shear_rate=1.0,
    hydrodynamics="fts",
    n_angles: int = 512,
    half_turn_symmetric: bool = True,
    batch_size: int | None = 64,
):
    r"""Exact period and orbit averages of a rigid body tumbling in the shear plane, by quadrature over its angle.

    A rigid body with a mirror plane at z = 0 (e.g. beads in the x–y plane) in simple shear keeps its z axis along
    the vorticity and its angular velocity $\dot\varphi(\varphi)$ depends only on its orientation $\varphi$ about z.
    Then $T = \oint d\varphi/|\dot\varphi(\varphi)|$ and the time average of any orientation function is
    $\langle f\rangle = \frac1T\oint f(\varphi)\,d\varphi/|\dot\varphi(\varphi)|$. The rigid-body response is
    evaluated at `n_angles` equally spaced angles (vmapped, in batches of `batch_size`) and the periodic integrals
    are done by the trapezoid rule, which converges exponentially for these analytic periodic integrands
    (1e-12 at the default for N ≤ 30 touching beads). With `half_turn_symmetric` (a body unchanged by a half turn
    about z, like a straight chain) only $[0, \pi)$ is evaluated.

    Args:
        body_positions: `(N, 3)` bead positions in the body frame (length), in the x–y plane; $\varphi = 0$ is
            this orientation.

    Returns:
        dict of arrays: `"phi"` `(M,)`, `"phi_dot"` `(M,)` (rad/time), `"stresslet"` `(M, 3, 3)`,
        `"intrinsic_viscosity"`, `"n1"`, `"n2"` `(M,)`, `"period"` (time), `"period_strain"` ($\dot\gamma T$),
        `"mean_intrinsic_viscosity"`, `"mean_n1"`, `"mean_n2"`, `"effective_aspect_ratio"` (from the period),
        `"jeffery_b"` ($B$ from $\dot\varphi(0) = -\dot\gamma(1 - B)/2$).
    """
    x = jnp.asarray(body_positions)
    x = x - jnp.mean(x, axis=0)
    level = as_hydrodynamics(hydrodynamics)
    return _rigid_orbit(x, bead_radius, viscosity, shear_rate, level, n_angles, half_turn_symmetric, batch_size)


@eqx.filter_jit
def _rigid_orbit(x, bead_radius, viscosity, shear_rate, level, n_angles, half_turn_symmetric, batch_size):
    dtype = x.dtype
    a = jnp.asarray(bead_radius, dtype)
    eta = jnp.asarray(viscosity, dtype)
    gamma = jnp.asarray(shear_rate, dtype)
    flow = simple_shear(gamma, dtype=dtype)
    span = jnp.pi if half_turn_symmetric else 2 * jnp.pi
    phi = jnp.arange(n_angles, dtype=dtype) * (span / n_angles)
    zero = jnp.zeros(3, dtype)

    def one(p):
        r = level.rigid_body(x @ _in_plane_rotation(p, dtype).T, flow, a, eta, zero, zero)
        return r.angular_velocity[2], r.stresslet

    phi_dot, s = _map(one, phi, batch_size)
    q = intrinsic_quantities(s, eta, gamma, x.shape[0], a)
    w = 1.0 / jnp.abs(phi_dot)
    period = (2 * jnp.pi / span) * jnp.sum(w) * (span / n_angles)
    mean = lambda f: jnp.sum(f * w) / jnp.sum(w)
    out = {
        "phi": phi,
        "phi_dot": phi_dot,
        "stresslet": s,
        "period": period,
        "period_strain": period * gamma,
    }
    out.update(q)
    for k, v in q.items():
        out["mean_" + k] = mean(v)
    out["effective_aspect_ratio"] = aspect_ratio_from_period(period * gamma)
    out["jeffery_b"] = 1.0 + 2.0 * phi_dot[0] / gamma
    return out


# ----------------------------------------------------------------------------------------------------------
