r"""Single-fiber rheology in simple shear: particle stresslet, intrinsic viscosity and normal-stress coefficients,
rotation period, orbit constant and Forgacs–Mason orbit classes.

Conventions (physics.md §3.3, §4). Simple shear $u^\infty = \dot\gamma\, y\, e_x$: flow axis x, gradient axis y,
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

from ._fiber import FlexibleFiber, RigidFiber
from ._flow import LinearFlow, simple_shear
from ._hydro import as_hydrodynamics
from ._hydro._levels import sym0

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
        t_start: start of the averaging window (default `ts[0]`).

    Returns:
        dict (NumPy on the host): `"ts"`, `"stresslet"` `(T, 3, 3)`, `"intrinsic_viscosity"`, `"n1"`, `"n2"`,
        `"angle"` `(T,)` (unwrapped in-plane angle of the end-to-end vector, rad), `"period"` (time of the first
        full revolution after `t_start`, NaN if the run is shorter), `"n_periods"` (whole periods averaged) and
        `"mean_intrinsic_viscosity"`, `"mean_n1"`, `"mean_n2"` (averages over whole periods; NaN without one).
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
    t0 = float(ts[0]) if t_start is None else float(t_start)
    period = rotation_period(ts, angle, t_start=t0) if n > 1 else float("nan")
    out = {"ts": ts, "stresslet": np.asarray(s), "angle": angle, "period": period}
    out.update({k: np.asarray(v) for k, v in q.items()})
    m = np.floor((ts[-1] - t0) / period * (1 + 1e-12)) if np.isfinite(period) else 0.0
    out["n_periods"] = int(m)
    for k in ("intrinsic_viscosity", "n1", "n2"):
        out["mean_" + k] = float(period_average(ts, out[k], t0, period)) if m >= 1 else float("nan")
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
        `{"period", "n_periods", "mean_<name>"...}`: the first full revolution after `t_start` (NaN if none),
        the number of whole periods in the saves and the average over them (NaN without one).
    """
    ts = np.asarray(ts, float)
    t0 = float(ts[0]) if t_start is None else float(t_start)
    period = rotation_period(ts, angle, t_start=t0) if ts.size > 1 else float("nan")
    m = int(np.floor((ts[-1] - t0) / period * (1 + 1e-12))) if np.isfinite(period) else 0
    out = {"period": period, "n_periods": m}
    for k, v in series.items():
        out["mean_" + k] = float(period_average(ts, np.asarray(v, float), t0, period)) if m >= 1 else float("nan")
    return out


def format_rheology_summary(r: dict) -> str:
    """One or two lines for a run summary from `trajectory_rheology`'s dict."""
    last = (
        f"[η](t_end) = {r['intrinsic_viscosity'][-1]:.6g}, [N1](t_end) = {r['n1'][-1]:.6g}, "
        f"[N2](t_end) = {r['n2'][-1]:.6g}"
    )
    if r["n_periods"] >= 1:
        return (
            f"rotation period T = {r['period']:.6g}; over {r['n_periods']} period(s): ⟨[η]⟩ = "
            f"{r['mean_intrinsic_viscosity']:.6g}, ⟨[N1]⟩ = {r['mean_n1']:.6g}, ⟨[N2]⟩ = "
            f"{r['mean_n2']:.6g}\n" + last
        )
    return "no full revolution in the run (no period average); " + last


# ----------------------------------------------------------------------------------------------------------
# Kinematics: angle, period, averages, orbit constant


def rotation_angle(positions):
    r"""In-plane angle (rad) of the end-to-end vector $x_N - x_1$, unwrapped along the save axis.

    $\varphi = \mathrm{atan2}(p_y, p_x)$, measured from the flow axis x towards the gradient axis y (projection on
    the shear plane); decreasing in simple shear. `positions` `(T, N, 3)` → `(T,)`; unwrapping assumes the
    saves resolve the rotation (less than π between saves).
    """
    x = jnp.asarray(positions)
    p = x[..., -1, :] - x[..., 0, :]
    return jnp.unwrap(jnp.arctan2(p[..., 1], p[..., 0]), axis=-1)


def _cubic_crossing(ts, y, k, level):
    """Root in [t_k, t_{k+1}] of the cubic through 4 saves around k (2 at the ends) minus `level`."""
    lo, hi = max(k - 1, 0), min(k + 3, len(ts))
    if hi - lo < 4:
        lo, hi = max(hi - 4, 0), min(lo + 4, len(ts))
    tt, yy = ts[lo:hi], y[lo:hi] - level
    tc = tt - ts[k]
    coef = np.polyfit(tc, yy, len(tt) - 1)
    a, b = 0.0, ts[k + 1] - ts[k]
    fa = np.polyval(coef, a)
    for _ in range(80):  # bisection on the interpolant (y_k < level ≤ y_{k+1})
        m = 0.5 * (a + b)
        fm = np.polyval(coef, m)
        if (fm < 0) == (fa < 0):
            a, fa = m, fm
        else:
            b = m
    return ts[k] + 0.5 * (a + b)


def crossing_times(ts, angle, *, t_start=None, max_revolutions=None):
    r"""Times at which the fiber has turned by $2\pi k$, $k = 0, 1, 2, \dots$, since `t_start`.

    With $\psi(t) = \mathrm{sign}\cdot(\varphi(t) - \varphi(t_{start}))$ (sign so that $\psi$ grows overall),
    $t_k$ is the first time $\psi$ reaches $2\pi k$, located by cubic interpolation through the four saves
    around the crossing and bisection (accuracy ~ $h^4$ for save spacing $h$). $t_0 = t_{start}$.
    """
    ts = np.asarray(ts, float)
    phi = np.asarray(angle, float)
    t0 = ts[0] if t_start is None else float(t_start)
    phi0 = float(np.interp(t0, ts, phi))
    sign = 1.0 if phi[-1] >= phi0 else -1.0
    psi = sign * (phi - phi0)
    times = [t0]
    k = 1
    while max_revolutions is None or k <= max_revolutions:
        level = 2 * np.pi * k
        idx = np.nonzero((psi[1:] >= level) & (psi[:-1] < level) & (ts[1:] > times[-1]))[0]
        if idx.size == 0:
            break
        times.append(float(_cubic_crossing(ts, psi, int(idx[0]), level)))
        k += 1
    return np.asarray(times)


def rotation_period(ts, angle, *, t_start=None):
    r"""Time of the first full revolution ($|\Delta\varphi| = 2\pi$ of the end-to-end vector) after `t_start`.

    For a rigid fiber every revolution takes the Jeffery period ($\dot\gamma T = 2\pi(r_e + 1/r_e)$ for the full
    turn, not the half turn after which a symmetric fiber looks the same). For a flexible fiber the first
    revolution includes the growth of buckling from the initial state; use `crossing_times` for later ones.
    NaN if the run never completes a revolution. Host-side (NumPy); see `crossing_times` for the interpolation.
    """
    t = crossing_times(ts, angle, t_start=t_start, max_revolutions=1)
    return float(t[1] - t[0]) if t.size > 1 else float("nan")


def _cumulative_hermite(ts, values):
    """Cumulative integral of the cubic Hermite interpolant (slopes from second-order differences)."""
    d = jnp.gradient(values, ts, axis=0)
    h = jnp.diff(ts).reshape((-1,) + (1,) * (values.ndim - 1))
    seg = h * 0.5 * (values[1:] + values[:-1]) - h**2 / 12.0 * (d[1:] - d[:-1])
    cum = jnp.concatenate([jnp.zeros_like(values[:1]), jnp.cumsum(seg, axis=0)], axis=0)
    return cum, d


def _integral_to(ts, values, cum, d, t):
    """$\\int_{t_0}^{t} f$ for the Hermite interpolant, at one time `t` (clipped to the save range)."""
    k = jnp.clip(jnp.searchsorted(ts, t, side="right") - 1, 0, ts.shape[0] - 2)
    h = ts[k + 1] - ts[k]
    s = jnp.clip((t - ts[k]) / h, 0.0, 1.0)
    h00 = s - s**3 + s**4 / 2
    h10 = s**2 / 2 - 2 * s**3 / 3 + s**4 / 4
    h01 = s**3 - s**4 / 2
    h11 = -(s**3) / 3 + s**4 / 4
    return cum[k] + h * (values[k] * h00 + h * d[k] * h10 + values[k + 1] * h01 + h * d[k + 1] * h11)


def period_average(ts, values, t_start, period, n_periods=None):
    r"""Time average of `values` over a whole number of periods from `t_start`.

    $\langle f\rangle = \frac{1}{mT}\int_{t_s}^{t_s + mT} f\,dt$ with $m$ = `n_periods` or, by default, the most whole
    periods that fit in the saves. The integral is that of the piecewise-cubic Hermite interpolant of the saves
    (slopes by second-order finite differences): the corrected trapezoid rule between saves, $O(h^3)$ or better
    on dense saves. Pure JAX (vmappable over `values`, `t_start`, `period`). NaN if no whole period fits.

    Args:
        ts: `(T,)` increasing save times. values: `(T, ...)`. t_start, period: scalars (time).
    """
    ts = jnp.asarray(ts)
    values = jnp.asarray(values, dtype=ts.dtype)
    period = jnp.asarray(period, ts.dtype)
    if n_periods is None:
        m = jnp.floor((ts[-1] - t_start) / period * (1 + 1e-12))
    else:
        m = jnp.asarray(n_periods, ts.dtype)
    cum, d = _cumulative_hermite(ts, values)
    t1 = t_start + m * period
    total = _integral_to(ts, values, cum, d, t1) - _integral_to(ts, values, cum, d, jnp.asarray(t_start, ts.dtype))
    ok = (m >= 1) & (t1 <= ts[-1] * (1 + 1e-12)) & (t_start >= ts[0])
    return jnp.where(ok, total / jnp.where(ok, m * period, 1.0), jnp.nan)


def orbit_constant(direction, aspect_ratio):
    r"""Jeffery orbit constant $C = \tan\theta\,(r_e^2\sin^2\varphi + \cos^2\varphi)^{1/2}/r_e$.

    $\theta$ is the polar angle of the fiber axis from the vorticity axis (z; $\tan\theta = \sqrt{p_x^2+p_y^2}/|p_z|$)
    and $\varphi$ the azimuth from the flow axis x towards the gradient axis y. From Jeffery's equations
    $\dot\theta = (B\dot\gamma/4)\sin2\theta\sin2\varphi$, $\dot\varphi = -(\dot\gamma/2)(1 - B\cos2\varphi)$ one gets
    $d\ln\tan\theta/d\varphi = -\tfrac12 d\ln(1 - B\cos2\varphi)/d\varphi$, so
    $\tan\theta\,(r_e^2\sin^2\varphi + \cos^2\varphi)^{1/2}$ is conserved; dividing by $r_e$ makes $C = \tan\theta$ where
    the fiber crosses the gradient axis ($\varphi = \pm\pi/2$). $C = 0$: spinning about the vorticity axis (log
    rolling); $C = \infty$: tumbling in the shear plane. `direction` `(..., 3)` need not be unit; $C \ge 0$.
    """
    p = jnp.asarray(direction)
    rho = jnp.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2)
    phi = jnp.arctan2(p[..., 1], p[..., 0])
    r = jnp.asarray(aspect_ratio, p.dtype)
    w = jnp.sqrt(r**2 * jnp.sin(phi) ** 2 + jnp.cos(phi) ** 2)
    return rho * w / (r * jnp.abs(p[..., 2]))


def aspect_ratio_from_period(period_strain):
    """Jeffery's effective aspect ratio $r_e \\ge 1$ from the full-revolution period $\\dot\\gamma T = 2\\pi(r_e + 1/r_e)$."""
    tau = jnp.asarray(period_strain) / (2 * jnp.pi)
    return 0.5 * (tau + jnp.sqrt(jnp.maximum(tau**2 - 4.0, 0.0)))


def jeffery_period(aspect_ratio):
    """$\\dot\\gamma T = 2\\pi(r_e + 1/r_e)$ (full revolution)."""
    r = jnp.asarray(aspect_ratio)
    return 2 * jnp.pi * (r + 1 / r)


def free_drain_aspect_ratio(n_beads):
    """Exact $r_e = \\sqrt{(N^2+1)/2}$ of a free-draining rigid chain of touching beads (physics.md §1.3)."""
    return np.sqrt((np.asarray(n_beads, float) ** 2 + 1) / 2)


def cox_aspect_ratio(fiber_aspect_ratio):
    """Cox (1971) slender cylinder estimate $r_e \\approx 1.24\\,r_p/\\sqrt{\\ln r_p}$ (physics.md §3.3, [R])."""
    rp = np.asarray(fiber_aspect_ratio, float)
    return 1.24 * rp / np.sqrt(np.log(rp))


def free_drain_tumbling_viscosity(n_beads, einstein=True):
    r"""Closed form of physics.md §3.6 for a free-draining rigid chain tumbling in the shear plane.

    $\langle[\eta]\rangle = 5/2 + (3/8)(N^2-1)[(1-B)(1-\langle\sin^2 2\varphi\rangle) + \langle\sin^2 2\varphi\rangle]$,
    $B = (N^2-1)/(N^2+3)$, $q = \sqrt{1-B^2}$, $\langle\sin^2 2\varphi\rangle = q(1-q)/B^2$ (the 5/2 dropped without
    bead stresslets).
    """
    n = np.asarray(n_beads, float)
    b = (n**2 - 1) / (n**2 + 3)
    q = np.sqrt(1 - b**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        s2 = np.where(b > 0, q * (1 - q) / np.where(b > 0, b, 1.0) ** 2, 0.5)
    return (2.5 if einstein else 0.0) + 0.375 * (n**2 - 1) * ((1 - b) * (1 - s2) + s2)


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
# Orbit classes of flexible fibers (Forgacs & Mason 1959, physics.md §1.5)

ORBIT_CLASSES = ("rigid_rotation", "springy_rotation", "s_turn", "complex")
"""Forgacs–Mason classes I–IV, in order of increasing flexibility."""

RIGID_MAX_TURNING = 0.2
"""rad. Rigid rotation: the total absolute turning of the chain $\\sum_b|\\alpha_b|$ (sum of the bond-to-bond
angles) stays below this at every save (≈ 11°, an end-to-end shortening below ~0.2 % for an arc)."""

S_TURN_COUNTER_BEND = 0.6
"""rad. S (snake) turn: at some save the chain carries two opposite bends of at least this much each:
$\\min(\\sum_b\\alpha_b^+, \\sum_b|\\alpha_b^-|) \\ge$ 0.6 rad (≈ 34°) with in-plane signed bond angles $\\alpha_b$."""

COIL_TURNING = 1.5 * np.pi
"""rad. Complex (coiled) orbit: the net signed turning $|\\sum_b\\alpha_b|$ exceeds 3π/2 at some save (the chain
curls past a U into a loop), or the trajectory failed/non-finite."""

SNAKE_MAX_STRAIGHTNESS = 0.8
"""S (snake) turn also needs the chain to fold: end-to-end distance / contour length below 0.8 at some save
(a mild S-shaped bend that re-straightens without folding is a springy rotation)."""

U_FOLD_STRAIGHTNESS = 0.3
"""A fold (U shape): end-to-end distance / contour length below this at some save (reported, not a class)."""


def shape_measures(positions):
    r"""Per-save shape measures of a chain `(T, N, 3)` (NumPy).

    Returns dict of `(T,)` arrays: `"straightness"` = $|x_N - x_1|/\sum_b|r_b|$ (1 when straight),
    `"max_bond_angle"` = largest 3-d angle between consecutive bonds (rad, the discrete curvature × bond length),
    `"total_turning"` = $|\sum_b\alpha_b|$, `"abs_turning"` = $\sum_b|\alpha_b|$, `"counter_bend"` =
    $\min(\sum\alpha^+, \sum|\alpha^-|)$ from the signed in-plane (x–y projection, about +z) bond angles
    $\alpha_b$.
    """
    x = np.asarray(positions, float)
    r = np.diff(x, axis=-2)
    length = np.linalg.norm(r, axis=-1)
    t = r / length[..., None]
    cos3 = np.clip(np.sum(t[..., 1:, :] * t[..., :-1, :], -1), -1.0, 1.0)
    ang3 = np.arccos(cos3)
    cz = t[..., :-1, 0] * t[..., 1:, 1] - t[..., :-1, 1] * t[..., 1:, 0]
    dot2 = t[..., :-1, 0] * t[..., 1:, 0] + t[..., :-1, 1] * t[..., 1:, 1]
    alpha = np.arctan2(cz, dot2)
    pos, neg = np.clip(alpha, 0, None).sum(-1), -np.clip(alpha, None, 0).sum(-1)
    ee = np.linalg.norm(x[..., -1, :] - x[..., 0, :], axis=-1)
    return {
        "straightness": ee / length.sum(-1),
        "max_bond_angle": ang3.max(-1) if ang3.shape[-1] else np.zeros(x.shape[:-2]),
        "total_turning": np.abs(alpha.sum(-1)),
        "abs_turning": np.abs(alpha).sum(-1),
        "counter_bend": np.minimum(pos, neg),
    }


def classify_orbit(positions, *, ok: bool = True):
    r"""Forgacs–Mason class of a flexible-fiber trajectory `(T, N, 3)` in simple shear, with its measures.

    Rules (thresholds are the module constants), applied to the saves in order:

    1. `"complex"`: the run failed or became non-finite (`ok=False`), or the chain coils: net turning
       $|\sum_b\alpha_b|$ > `COIL_TURNING` (3π/2) at some save.
    2. `"rigid_rotation"`: total absolute turning $\sum_b|\alpha_b|$ < `RIGID_MAX_TURNING` (0.2 rad) at every save.
    3. `"s_turn"` (snake turn): at some save two opposite bends of at least `S_TURN_COUNTER_BEND` (0.6 rad) each
       (an S shape), and the chain folds: min end-to-end / contour < `SNAKE_MAX_STRAIGHTNESS` (0.8).
    4. `"springy_rotation"`: otherwise: the chain bends (a C, U or mild S shape; a U fold is flagged by
       `u_fold`) and straightens again while it turns.

    Returns:
        `(name, measures)` with measures `min_straightness`, `max_bond_angle`, `max_abs_turning`,
        `max_total_turning`, `max_counter_bend` (rad unless noted) and `u_fold` (min straightness <
        `U_FOLD_STRAIGHTNESS`).
    """
    x = np.asarray(positions, float)
    finite = np.all(np.isfinite(x.reshape(x.shape[0], -1)), axis=1)
    m = shape_measures(x[finite]) if finite.any() else None
    if m is None:
        return "complex", {}
    meas = {
        "min_straightness": float(m["straightness"].min()),
        "max_bond_angle": float(m["max_bond_angle"].max()),
        "max_abs_turning": float(m["abs_turning"].max()),
        "max_total_turning": float(m["total_turning"].max()),
        "max_counter_bend": float(m["counter_bend"].max()),
    }
    meas["u_fold"] = bool(meas["min_straightness"] < U_FOLD_STRAIGHTNESS)
    return classify_measures(meas, ok=ok and bool(finite.all())), meas


def classify_measures(measures: dict, *, ok: bool = True) -> str:
    """The rules of `classify_orbit` applied to its measures (e.g. re-read from a table)."""
    m = measures
    if not ok or m["max_total_turning"] > COIL_TURNING:
        return "complex"
    if m["max_abs_turning"] < RIGID_MAX_TURNING:
        return "rigid_rotation"
    if m["max_counter_bend"] >= S_TURN_COUNTER_BEND and m["min_straightness"] < SNAKE_MAX_STRAIGHTNESS:
        return "s_turn"
    return "springy_rotation"
