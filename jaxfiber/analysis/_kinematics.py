"""Orbit kinematics in simple shear: in-plane angle, crossing times and period, period averages, Jeffery's orbit
constant and period, and the rigid fiber's exact in-plane orbit (conventions: `jaxfiber.analysis._stress`)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

# ----------------------------------------------------------------------------------------------------------
# Stress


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


def period_average_from(ts, values, t_start, period, n_periods=None) -> float:
    """`period_average` on the host of the saves from the last one at or before `t_start` on: the saves before it
    do not enter, not even through the interpolant's finite-difference slopes. (A stiff fiber's start, off its slow
    manifold, has an elastic stress ∝ E*: through the slope at `ts[1]` it moved ⟨[η]⟩ of N = 6, E* = 1e7 by −0.6 %
    with 260 saves.) `ts`, `values`: NumPy; `t_start`, `period`: floats."""
    ts = np.asarray(ts, float)
    k = max(int(np.searchsorted(ts, t_start, side="right")) - 1, 0)
    return float(period_average(ts[k:], np.asarray(values)[k:], t_start, period, n_periods))


COARSE_ANGLE_STEP = 0.5
"""rad: the largest in-plane angle change between saves above which a period average is flagged as coarsely
sampled. The stress is a smooth function of the orientation and peaks in the flip, where the angle changes fastest,
so it is the angle that the saves must resolve. The rigid chain's exact orbit sampled uniformly in time
(benchmarks/flip_sampling.py, free drain) errs in ⟨[η]⟩ by ≤ 4e-5 at a largest step of 0.22–0.44 rad (N = 10, 20 at
200 saves per period), 1.3e-3 at 0.67 rad (N = 30), 3 % at 1.1 rad and 25 % at 2.2 rad (N = 100)."""


def max_angle_step(ts, angle, t_start) -> float:
    """The largest |Δφ| (rad) between consecutive saves from the last one at or before `t_start` on (host, NumPy):
    above `COARSE_ANGLE_STEP` the flip is coarsely sampled and the period averages of the stress are not to be
    trusted to 1e-4 (save more often). NaN with fewer than two saves in the window."""
    ts, angle = np.asarray(ts, float), np.asarray(angle, float)
    k = max(int(np.searchsorted(ts, t_start, side="right")) - 1, 0)
    return float(np.max(np.abs(np.diff(angle[k:])))) if angle.size - k >= 2 else float("nan")


def orbit_constant(direction, aspect_ratio):
    r"""Jeffery orbit constant $C = \tan\theta\,(r_e^2\sin^2\varphi + \cos^2\varphi)^{1/2}/r_e$.

    $\theta$ is the polar angle of the fiber axis from the vorticity axis (z; $\tan\theta = \sqrt{p_x^2+p_y^2}/|p_z|$)
    and $\varphi$ the azimuth from the flow axis x towards the gradient axis y. From Jeffery's equations
    $\dot\theta = (B\dot\gamma/4)\sin2\theta\sin2\varphi$, $\dot\varphi = -(\dot\gamma/2)(1 - B\cos2\varphi)$ one gets
    $d\ln\tan\theta/d\varphi = -\tfrac12 d\ln(1 - B\cos2\varphi)/d\varphi$, so
    $\tan\theta\,(r_e^2\sin^2\varphi + \cos^2\varphi)^{1/2}$ is conserved; dividing by $r_e$ makes
    $C = \tan\theta$ where the fiber crosses the gradient axis ($\varphi = \pm\pi/2$). $C = 0$: spinning about
    the vorticity axis (log rolling); $C = \infty$: tumbling in the shear plane. `direction` `(..., 3)` need not
    be unit; $C \ge 0$.
    """
    p = jnp.asarray(direction)
    rho = jnp.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2)
    phi = jnp.arctan2(p[..., 1], p[..., 0])
    r = jnp.asarray(aspect_ratio, p.dtype)
    w = jnp.sqrt(r**2 * jnp.sin(phi) ** 2 + jnp.cos(phi) ** 2)
    return rho * w / (r * jnp.abs(p[..., 2]))


def aspect_ratio_from_period(period_strain):
    """Jeffery's effective aspect ratio $r_e \\ge 1$ from the full-revolution period.

    Inverts $\\dot\\gamma T = 2\\pi(r_e + 1/r_e)$; `period_strain` is $\\dot\\gamma T$ (dimensionless).
    """
    tau = jnp.asarray(period_strain) / (2 * jnp.pi)
    return 0.5 * (tau + jnp.sqrt(jnp.maximum(tau**2 - 4.0, 0.0)))


def jeffery_period(aspect_ratio):
    """$\\dot\\gamma T = 2\\pi(r_e + 1/r_e)$ (full revolution)."""
    r = jnp.asarray(aspect_ratio)
    return 2 * jnp.pi * (r + 1 / r)


def free_drain_aspect_ratio(n_beads):
    """Exact $r_e = \\sqrt{(N^2+1)/2}$ of a free-draining rigid chain of touching beads (docs/physics.md §1.3)."""
    return np.sqrt((np.asarray(n_beads, float) ** 2 + 1) / 2)


def cox_aspect_ratio(fiber_aspect_ratio):
    """Cox (1971) slender cylinder estimate $r_e \\approx 1.24\\,r_p/\\sqrt{\\ln r_p}$ (docs/physics.md §3.3, [R])."""
    rp = np.asarray(fiber_aspect_ratio, float)
    return 1.24 * rp / np.sqrt(np.log(rp))


def free_drain_tumbling_viscosity(n_beads, einstein=True):
    r"""Closed form of docs/physics.md §3.6 for a free-draining rigid chain tumbling in the shear plane.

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
