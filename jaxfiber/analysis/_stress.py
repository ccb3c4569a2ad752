r"""Single-fiber rheology in simple shear: particle stresslet, intrinsic viscosity and normal-stress coefficients,
rotation period, orbit constant and Forgacs–Mason orbit classes.

Conventions (docs/physics.md §3.3, §4). Simple shear $u^\infty = \dot\gamma\, y\, e_x$: flow axis x, gradient axis y,
vorticity axis z ($\Omega^\infty = -\tfrac12\dot\gamma e_z$), so a fiber in the shear plane turns *clockwise*: its
in-plane angle $\varphi$ (from the flow axis towards the gradient axis) decreases,
$\dot\varphi = -\dot\gamma(r_e^2\sin^2\varphi + \cos^2\varphi)/(r_e^2 + 1)$ for a Jeffery body.

* Particle stresslet $S_p = \sum_i [S^H_i + \mathrm{sym}_0((x_i - x_c)F^H_i)]$, $x_c$ the mean bead position,
  $F^H_i$ the hydrodynamic force on bead $i$ and $S^H_i$ its hydrodynamic stresslet (Einstein term
  $(20/3)\pi\eta a^3E^\infty$ at free drain, zero at FT, solved at FTS).
* Per volume of beads $V_p = N\tfrac43\pi a^3$: $[\eta] = S_{xy}/(\eta\dot\gamma V_p)$,
  $[N_1] = (S_{xx} - S_{yy})/(\eta\dot\gamma V_p)$, $[N_2] = (S_{yy} - S_{zz})/(\eta\dot\gamma V_p)$, so that a
  dilute suspension of volume fraction $\phi$ has $\eta_{eff} = \eta(1 + \phi[\eta])$, $N_1 = \eta\dot\gamma\phi[N_1]$.
  One sphere: $[\eta] = 5/2$.

The stress functions (`particle_stresslet`, `intrinsic_quantities`, `rotation_angle`, `period_average`,
`orbit_constant`, `rigid_in_plane_orbit`) are pure JAX, jit- and vmap-able. `rotation_period` and
`classify_orbit` look for data-dependent events (crossings, shapes) and run on the host with NumPy.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics import FlexibleFiber, RigidFiber
from ..flow import LinearFlow
from ..hydro import sym0
from ._kinematics import max_angle_step, period_average_from, rotation_angle, rotation_period

# ----------------------------------------------------------------------------------------------------------
# Stress


# ----------------------------------------------------------------------------------------------------------
# Stress


def particle_stresslet(positions, hydrodynamic_forces, bead_stresslets):
    r"""Particle stresslet $\sum_i [S^H_i + \mathrm{sym}_0((x_i - x_c)F^H_i)]$ (force·length).

    Args:
        positions: `(..., N, 3)` bead centres (length); $x_c$ is their mean.
        hydrodynamic_forces: `(..., N, 3)` force of the fluid on each bead (force).
        bead_stresslets: `(..., N, 3, 3)` hydrodynamic bead stresslets (force·length).

    Returns:
        `(..., 3, 3)` symmetric traceless particle stresslet.
    """
    x = jnp.asarray(positions)
    rel = x - jnp.mean(x, axis=-2, keepdims=True)
    dipole = jnp.einsum("...ni,...nj->...ij", rel, jnp.asarray(hydrodynamic_forces))
    return jnp.sum(jnp.asarray(bead_stresslets), axis=-3) + sym0(dipole)


def bead_volume(n_beads, bead_radius):
    """$V_p = N\\tfrac43\\pi a^3$ (length³), the volume the intrinsic quantities are normalised by."""
    return n_beads * 4.0 / 3.0 * jnp.pi * jnp.asarray(bead_radius) ** 3


def intrinsic_quantities(stresslet, viscosity, shear_rate, n_beads, bead_radius):
    r"""Intrinsic viscosity and normal-stress coefficients per bead volume, for simple shear $u = \dot\gamma y e_x$.

    Args:
        stresslet: `(..., 3, 3)` particle stresslet (force·length).
        viscosity: $\eta$ (force·time/length²). shear_rate: $\dot\gamma$ (1/time). n_beads: $N$.
        bead_radius: $a$ (length).

    Returns:
        dict of `(...)` arrays: `"intrinsic_viscosity"` $[\eta] = S_{xy}/(\eta\dot\gamma V_p)$, `"n1"`
        $[N_1] = (S_{xx} - S_{yy})/(\eta\dot\gamma V_p)$, `"n2"` $[N_2] = (S_{yy} - S_{zz})/(\eta\dot\gamma V_p)$,
        with $V_p = N(4/3)\pi a^3$ (all dimensionless).
    """
    s = jnp.asarray(stresslet)
    scale = jnp.asarray(viscosity) * jnp.asarray(shear_rate) * bead_volume(n_beads, bead_radius)
    return {
        "intrinsic_viscosity": s[..., 0, 1] / scale,
        "n1": (s[..., 0, 0] - s[..., 1, 1]) / scale,
        "n2": (s[..., 1, 1] - s[..., 2, 2]) / scale,
    }


def shear_rate_of(flow: LinearFlow | None):
    """$\\dot\\gamma = L_{xy}$ of a simple-shear `LinearFlow` (the rate the intrinsic quantities refer to)."""
    if flow is None:
        raise ValueError("The model has no imposed flow; pass `shear_rate` explicitly.")
    return flow.velocity_gradient[0, 1]


def _map(fn, xs, batch_size):
    """`jax.lax.map` over the leading axis in batches (`vmap` inside a batch): bounded memory."""
    n = jax.tree_util.tree_leaves(xs)[0].shape[0]
    if batch_size is None or batch_size >= n:
        return jax.vmap(fn)(xs)
    return jax.lax.map(fn, xs, batch_size=batch_size)


@eqx.filter_jit
def _flexible_series(model: FlexibleFiber, states, batch_size):
    def one(state):
        d = model.dynamics(state)
        return particle_stresslet(state.positions, d.hydrodynamic_forces, d.stresslets)

    return _map(one, states, batch_size)


@eqx.filter_jit
def _rigid_series(model: RigidFiber, states, batch_size):
    def one(state):
        return model.response(state).stresslet, model.bead_positions(state)

    return _map(one, states, batch_size)


def stresslet_series(model, states, *, batch_size: int | None = 64):
    """Particle stresslet `(T, 3, 3)` at each saved state (leading axis) of a flexible or rigid trajectory.

    Flexible: `model.dynamics` mapped over the states (`hydrodynamic_forces`, `stresslets` → `particle_stresslet`);
    rigid: `model.response(state).stresslet`. `batch_size` bounds memory (states per vectorised batch).

    Returns:
        `(stresslets (T, 3, 3), positions (T, N, 3))`.
    """
    if isinstance(model, FlexibleFiber):
        return _flexible_series(model, states, batch_size), states.positions
    if isinstance(model, RigidFiber):
        return _rigid_series(model, states, batch_size)
    raise TypeError(f"Expected a FlexibleFiber or RigidFiber, got {type(model).__name__}.")


def trajectory_rheology(model, ts, states, *, shear_rate=None, t_start=None, batch_size: int | None = 64):
    r"""Stress series and period averages of a saved trajectory in simple shear (what a run summary prints).

    Args:
        model: the `FlexibleFiber` / `RigidFiber` that produced the trajectory.
        ts: `(T,)` save times. states: the saved states (leading axis T), e.g. `solution.ys`.
        shear_rate: $\dot\gamma$; default $L_{xy}$ of `model.flow`.
        t_start: start of the averaging window (default `ts[0]`); saves before the last one at or before it do not
            enter the averages (not even through the interpolant's slopes).

    Returns:
        dict (NumPy on the host): `"ts"`, `"stresslet"` `(T, 3, 3)`, `"intrinsic_viscosity"`, `"n1"`, `"n2"`,
        `"angle"` `(T,)` (unwrapped in-plane angle of the end-to-end vector, rad), `"period"` (time of the first
        full revolution after `t_start`, NaN if the run is shorter), `"n_periods"` (whole periods averaged) and
        `"mean_intrinsic_viscosity"`, `"mean_n1"`, `"mean_n2"` (averages over whole periods; NaN without one) and
        `"max_angle_step"` (rad: the largest angle change between saves in the window; above
        `COARSE_ANGLE_STEP` = 0.5 rad the flip is coarsely sampled and the averages can be off by more than 1e-4 (tens
        of per cent at 2 rad), `analysis._kinematics.COARSE_ANGLE_STEP`).
    """
    gamma = shear_rate_of(model.flow) if shear_rate is None else shear_rate
    if float(gamma) == 0.0:
        raise ValueError(
            "The intrinsic viscosity and normal-stress coefficients refer to simple shear u = γ̇ y e_x; the "
            "flow has L_xy = 0 (pass `shear_rate` to normalise by another rate)."
        )
    s, x = stresslet_series(model, states, batch_size=batch_size)
    n = x.shape[-2]
    q = intrinsic_quantities(s, model.viscosity, gamma, n, model.bead_radius)
    ts = np.asarray(ts, float)
    angle = np.asarray(rotation_angle(x)) if n > 1 else np.zeros_like(ts)
    out = {"ts": ts, "stresslet": np.asarray(s), "angle": angle}
    out.update({k: np.asarray(v) for k, v in q.items()})
    # one bead has no end-to-end vector: its angle is 0, so it has no period and no averages (NaN)
    series = {k: out[k] for k in ("intrinsic_viscosity", "n1", "n2")}
    out.update(period_summary(ts, angle, series, t_start=t_start))
    return out


def saved_rheology_rows(positions, hydrodynamic_forces, bead_stresslets, *, viscosity, bead_radius, shear_rate):
    r"""Rheology datasets of a run's saved states, on the host (NumPy: no compilation).

    Args:
        positions, hydrodynamic_forces: `(T, N, 3)` (length, force). bead_stresslets: `(T, N, 3, 3)` (force·length).
        viscosity: $\eta$ (force·time/length²). bead_radius: $a$ (length).
        shear_rate: $\dot\gamma = L_{xy}$ (1/time); with 0 only the particle stresslet is returned (the
            intrinsic quantities refer to simple shear).

    Returns:
        dict of NumPy arrays: `"particle_stresslet"` `(T, 3, 3)` and, for $\dot\gamma \ne 0$,
        `"intrinsic_viscosity"`, `"n1"`, `"n2"` `(T,)` (dimensionless, per bead volume $V_p$).
    """
    x = np.asarray(positions, float)
    rel = x - x.mean(axis=-2, keepdims=True)
    d = np.einsum("...ni,...nj->...ij", rel, np.asarray(hydrodynamic_forces, float))
    d = 0.5 * (d + np.swapaxes(d, -1, -2))
    d = d - np.trace(d, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) / 3.0
    s = np.asarray(bead_stresslets, float).sum(axis=-3) + d
    out = {"particle_stresslet": s}
    if float(shear_rate) != 0.0:
        scale = float(viscosity) * float(shear_rate) * x.shape[-2] * 4.0 / 3.0 * np.pi * float(bead_radius) ** 3
        out["intrinsic_viscosity"] = s[..., 0, 1] / scale
        out["n1"] = (s[..., 0, 0] - s[..., 1, 1]) / scale
        out["n2"] = (s[..., 1, 1] - s[..., 2, 2]) / scale
    return out


def continued_angle(positions, previous=None):
    """In-plane end-to-end angle (rad) of `(T, N, 3)` saves, unwrapped and continuing `previous` (the last
    stored angle, or `None`), so that a run written segment by segment has one continuous angle (NumPy)."""
    x = np.asarray(positions, float)
    p = x[..., -1, :] - x[..., 0, :]
    raw = np.arctan2(p[..., 1], p[..., 0])
    if previous is None:
        return np.unwrap(raw)
    return np.unwrap(np.concatenate([[float(previous)], raw]))[1:]


def period_summary(ts, angle, series: dict, *, t_start=None) -> dict:
    """Rotation period from the angle and averages over whole periods of each series (host side).

    Args:
        ts: `(T,)` save times. angle: `(T,)` unwrapped in-plane angle (rad). series: name → `(T,)` values.

    Returns:
        `{"period", "n_periods", "mean_<name>"..., "max_angle_step"}`: the first full revolution after
        `t_start` (NaN if none), the number of whole periods in the saves, the average over them (NaN without
        one), and the largest angle change between saves (rad; above 0.5 the flip is coarsely sampled,
        `trajectory_rheology`).
    """
    ts = np.asarray(ts, float)
    t0 = float(ts[0]) if t_start is None else float(t_start)
    period = rotation_period(ts, angle, t_start=t0) if ts.size > 1 else float("nan")
    m = int(np.floor((ts[-1] - t0) / period * (1 + 1e-12))) if np.isfinite(period) else 0
    out = {"period": period, "n_periods": m}
    for k, v in series.items():
        out["mean_" + k] = period_average_from(ts, np.asarray(v, float), t0, period) if m >= 1 else float("nan")
    out["max_angle_step"] = max_angle_step(ts, angle, t0)
    return out
