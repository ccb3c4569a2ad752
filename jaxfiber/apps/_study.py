r"""Rheology studies of single fibers in simple shear: rigid chains, flexible chains, and the stiff limit.

Each study writes CSV tables and PNG figures into an output folder and returns its rows:

* `study_rigid`: straight rigid chains of N touching beads tumbling in the shear plane, at the three levels of
  hydrodynamics, by the exact quadrature over the orientation angle (`rigid_in_plane_orbit`): period, effective
  aspect ratio, orbit-averaged $[\eta]$, $[N_1]$, $[N_2]$ → `rigid.csv`, `rigid.png`.
* `study_flexible`: flexible PSM chains over a sweep of the dimensionless stiffness $E^* = E/(\eta\dot\gamma)$ at
  free drain and FTS: Forgacs–Mason orbit class, period, minimum end-to-end distance, $\langle[\eta]\rangle$,
  $\langle[N_1]\rangle$ → `flexible.csv`, `flexible_hi.csv` (free drain vs FTS), `flexible.png`.
* `study_stiff_limit`: the flexible model with growing $E^*$ against the rigid model at each level →
  `stiff_limit.csv`, `stiff_limit.png`.

**Stiffness.** Spring constants come from `psm_stiffness(E, G, a)` with $G = E/(2(1+\nu))$, $\nu$ =
`POISSON_RATIO`: $k_s = \pi aE/2$, $k_b = \pi a^3E/8$, $k_t = \pi a^3G/4$. The swept number is
$E^* = E/(\eta\dot\gamma)$ (PSM / Forgacs–Mason style, physics.md §1.4); with $L = 2aN$ and $I = \pi a^4/4$ the
effective stiffness of Switzer & Klingenberg is $S_{eff} = EI/(\eta\dot\gamma L^4) = (\pi/64)E^*/N^4$
(`effective_stiffness`), and the bond bending constant is $k_b/(\eta\dot\gamma a^3) = (\pi/8)E^*$.

Run from Python (`study_rigid(out_dir, quick=True)`) or as `jaxfiber study rigid --out DIR --quick`
(the command line enables float64). All three need float64 (`jax.config.update("jax_enable_x64", True)`).
"""

from __future__ import annotations

import csv
import os
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import analysis as rh
from ..dynamics import POISSON_RATIO, flexible_fiber, psm_stiffness, shear_modulus
from ..flow import simple_shear
from ..geometry._shapes import frames_along_bonds, straight_positions
from ..geometry._states import FiberState
from ..integrate import result_message, simulate

BEAD_RADIUS = 1.0
VISCOSITY = 1.0
SHEAR_RATE = 1.0
"""ν of the fiber material: $G = E/(2(1+\\nu))$, i.e. $k_t = k_b/1.3$."""
INITIAL_ANGLE = 0.3
"""rad. Flexible runs start in the shear plane at φ0 = 0.3 from the flow axis (in the extensional quadrant, so
the fiber first aligns and then enters the compressional quadrant)."""
PERTURBATION = 0.01
"""Amplitude (in bead radii) of the in-plane shape perturbation that seeds buckling: the bead offsets normal to
the chain are PERTURBATION·a·[cos(πs/2) + sin(πs)], s ∈ [−1, 1] along the chain (a C and an S component). A
perfectly straight chain in shear stays straight by symmetry."""
SAVES_PER_ROTATION = 400
LEVELS = ("free_drain", "ft", "fts")

RIGID_N = (2, 3, 5, 8, 10, 15, 20, 30)
RIGID_N_QUICK = (2, 5)

FLEXIBLE_SWEEP = {
    10: (100.0, 300.0, 1000.0, 3000.0),
    20: (300.0, 1000.0, 3000.0),
}
"""E* values per N of the full flexible study (free drain and FTS). Explicit time steps scale as 1/E*, so the
stiff end is what costs; rigid rotation is already reached at E* = 3000 for N = 10."""
FLEXIBLE_SWEEP_QUICK = {5: (30.0, 300.0)}
FLEXIBLE_LEVELS = ("free_drain", "fts")

RELAXATION_TIMES = 10.0
"""Stiff-limit averages start after this many bending relaxation times $8\\pi\\eta a^3/k_b = 64/E^*$ (units 1/γ̇)."""
STIFF_N = 5
STIFF_RTOL = 1e-9
STIFF_SWEEP = (1000.0, 3000.0, 10000.0, 30000.0)
STIFF_N_QUICK = 4
STIFF_SWEEP_QUICK = (300.0, 3000.0)


def effective_stiffness(stiffness, n_beads):
    """$S_{eff} = EI/(\\eta\\dot\\gamma L^4) = (\\pi/64)E^*/N^4$ for touching beads ($L = 2aN$, $I = \\pi a^4/4$)."""
    return np.pi / 64 * np.asarray(stiffness, float) / np.asarray(n_beads, float) ** 4


def forgacs_mason_critical_stiffness(n_beads):
    """Forgacs–Mason buckling estimate $E^*_{crit} = 2r_p^4/(\\ln 2r_p - 1.75)$, $r_p = N$ (physics.md §1.4, [R])."""
    rp = np.asarray(n_beads, float)
    return 2 * rp**4 / (np.log(2 * rp) - 1.75)


def _check_x64():
    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            "The studies need float64: call jax.config.update('jax_enable_x64', True) before running them."
        )


def _write_csv(path, rows):
    keys = list(rows[0])
    for r in rows[1:]:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k, "")) for k in keys})


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    return v


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _rigid_period(n, level, n_angles=64):
    """Full-revolution period γ̇T and ⟨[η]⟩ of the rigid chain (quadrature)."""
    o = rh.rigid_in_plane_orbit(
        straight_positions(n, 2 * BEAD_RADIUS),
        bead_radius=BEAD_RADIUS,
        viscosity=VISCOSITY,
        shear_rate=SHEAR_RATE,
        hydrodynamics=level,
        n_angles=n_angles,
    )
    return float(o["period_strain"]), float(o["mean_intrinsic_viscosity"]), o


# ----------------------------------------------------------------------------------------------------------
# Rigid study


def study_rigid(out_dir, quick: bool = False, *, n_beads=None, levels=LEVELS, n_angles=None, verbose=True):
    r"""Rigid straight chains of touching beads tumbling in the shear plane at each level (exact quadrature).

    For each (N, level) one compiled program evaluates the rigid-body response at `n_angles` orientations
    (vmapped) and integrates over the orbit (`rigid_in_plane_orbit`). Writes `out_dir/rigid.csv` (one row per
    (N, level): `n_beads, hydrodynamics, period_strain` (γ̇T, full revolution), `intrinsic_viscosity`
    (⟨[η]⟩ per bead volume), `effective_aspect_ratio` ($r_e$ from γ̇T = 2π(r_e + 1/r_e)), `n1`, `n2` (⟨[N1]⟩,
    ⟨[N2]⟩), `jeffery_b`, reference columns) and `out_dir/rigid.png`. Returns the rows.
    """
    _check_x64()
    os.makedirs(out_dir, exist_ok=True)
    ns = n_beads or (RIGID_N_QUICK if quick else RIGID_N)
    rows = []
    for level in levels:
        for n in ns:
            # trapezoid error ~ exp(−2M Im φ*), Im φ* ≈ acosh(1/B)/2 ≈ 1/(2 r_e): 512 angles give < 1e-12 to N = 30
            m = n_angles or (128 if n <= 5 else 256 if n <= 10 else 512)
            t = time.perf_counter()
            o = jax.tree.map(np.asarray, _rigid_period(n, level, n_angles=m)[2])
            re_fd = float(rh.free_drain_aspect_ratio(n))
            re_cox = float(rh.cox_aspect_ratio(n))
            row = {
                "n_beads": n,
                "hydrodynamics": level,
                "period_strain": float(o["period_strain"]),
                "intrinsic_viscosity": float(o["mean_intrinsic_viscosity"]),
                "effective_aspect_ratio": float(o["effective_aspect_ratio"]),
                "n1": float(o["mean_n1"]),
                "n2": float(o["mean_n2"]),
                "jeffery_b": float(o["jeffery_b"]),
                "re_free_drain_formula": re_fd,
                "re_cox": re_cox,
                "period_strain_jeffery_free_drain": float(rh.jeffery_period(re_fd)),
                "period_strain_jeffery_cox": float(rh.jeffery_period(re_cox)),
                "intrinsic_viscosity_free_drain_closed_form": float(rh.free_drain_tumbling_viscosity(n, einstein=True)),
                "n_angles": m,
                "seconds": time.perf_counter() - t,
            }
            rows.append(row)
            if verbose:
                print(
                    f"rigid N={n:2d} {level:10s} γ̇T={row['period_strain']:9.4f} "
                    f"r_e={row['effective_aspect_ratio']:7.4f} ⟨[η]⟩={row['intrinsic_viscosity']:8.4f} "
                    f"⟨[N1]⟩={row['n1']:+.1e} ({row['seconds']:.1f} s)",
                    flush=True,
                )
    _write_csv(os.path.join(out_dir, "rigid.csv"), rows)
    _plot_rigid(rows, os.path.join(out_dir, "rigid.png"))
    return rows


_LEVEL_STYLE = {"free_drain": ("C0", "o"), "ft": ("C1", "s"), "fts": ("C2", "^")}


def _plot_rigid(rows, path):
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    ns_all = sorted({r["n_beads"] for r in rows})
    nn = np.linspace(min(ns_all), max(ns_all), 200)
    ax[0].plot(
        nn,
        rh.jeffery_period(rh.free_drain_aspect_ratio(nn)),
        "k-",
        lw=1,
        label=r"Jeffery, $r_e=\sqrt{(N^2+1)/2}$ (free drain)",
    )
    ax[0].plot(
        nn,
        rh.jeffery_period(rh.cox_aspect_ratio(nn)),
        "k--",
        lw=1,
        label=r"Jeffery, Cox $r_e=1.24N/\sqrt{\ln N}$",
    )
    for level, (c, mk) in _LEVEL_STYLE.items():
        sel = [r for r in rows if r["hydrodynamics"] == level]
        if not sel:
            continue
        n = [r["n_beads"] for r in sel]
        ax[0].plot(n, [r["period_strain"] for r in sel], mk, color=c, label=level)
        ax[1].plot(n, [r["intrinsic_viscosity"] for r in sel], mk + "-", color=c, label=level)
    ax[1].plot(nn, rh.free_drain_tumbling_viscosity(nn), "k:", lw=1, label="free drain closed form")
    ax[0].set_xlabel("N (beads) = aspect ratio $r_p$")
    ax[0].set_ylabel(r"period $\dot\gamma T$ (full revolution)")
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("N (beads)")
    ax[1].set_ylabel(r"orbit-averaged $\langle[\eta]\rangle$ (per bead volume)")
    ax[1].legend(fontsize=8)
    ax[0].set_title("Rigid chains tumbling in the shear plane")
    ax[1].set_title(r"$[\eta] = S_{xy}/(\eta\dot\gamma V_p)$, $V_p = N\frac{4}{3}\pi a^3$")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ----------------------------------------------------------------------------------------------------------
# Flexible fibers


def perturbed_initial_state(n_beads, angle=INITIAL_ANGLE, amplitude=PERTURBATION):
    """Straight chain at `angle` in the shear plane plus the in-plane perturbation of `PERTURBATION`.

    Returns `(rest_positions, state)`: the straight rest shape along `angle` and the perturbed `FiberState`
    (frames along the bonds).
    """
    d = np.array([np.cos(angle), np.sin(angle), 0.0])
    normal = np.array([-np.sin(angle), np.cos(angle), 0.0])
    x = straight_positions(n_beads, 2 * BEAD_RADIUS, direction=d)
    s = (np.arange(n_beads) - (n_beads - 1) / 2) / max((n_beads - 1) / 2, 1)
    xp = x + amplitude * BEAD_RADIUS * (np.cos(np.pi * s / 2) + np.sin(np.pi * s))[:, None] * normal
    return x, FiberState(jnp.asarray(xp), jnp.asarray(frames_along_bonds(xp)))


def flexible_model(rest_positions, level, stiffness):
    """`FlexibleFiber` in simple shear with PSM springs for $E = E^*\\eta\\dot\\gamma$ (traceable `stiffness`)."""
    e = stiffness * VISCOSITY * SHEAR_RATE
    ks, kb, kt = psm_stiffness(e, shear_modulus(e, POISSON_RATIO), BEAD_RADIUS)
    model, rest = flexible_fiber(
        rest_positions,
        bead_radius=BEAD_RADIUS,
        viscosity=VISCOSITY,
        stretch_stiffness=ks,
        bend_stiffness=kb,
        twist_stiffness=kt,
        flow=simple_shear(SHEAR_RATE),
        hydrodynamics=level,
    )
    return model, rest


def simulate_sweep(rest_positions, level, stiffnesses, y0, save_times, *, batched=False, **kw):
    r"""Simulate one flexible chain at several $E^*$: one vmapped program (`batched`) or a loop on one compilation.

    The models differ only in array values (the spring constants), so `eqx.filter_vmap` over the stiffness of
    "build the model, then `simulate`" is a single jitted computation whose adaptive loop runs until the
    slowest member is done: every member pays the step count of the stiffest one. Explicit steps scale as
    $1/E^*$, so for a log-spaced sweep the loop (one compilation reused: the tree structure does not change)
    costs about the sum instead of `len(stiffnesses)` × the maximum; batching pays off for members of similar
    stiffness (or on an accelerator).

    Returns:
        `(solutions, seconds)`: one `Solution` per stiffness and the wall time of each (batched: the total
        shared equally).
    """
    es = jnp.asarray(np.asarray(stiffnesses, float))
    if batched:

        def one(e):
            model, _ = flexible_model(rest_positions, level, e)
            return simulate(model, y0, save_times, **kw)

        t = time.perf_counter()
        sols = jax.block_until_ready(eqx.filter_vmap(one)(es))
        dt = (time.perf_counter() - t) / len(stiffnesses)
        return [jax.tree.map(lambda a, i=i: a[i], sols) for i in range(len(stiffnesses))], [dt] * len(stiffnesses)
    out, secs = [], []
    for e in stiffnesses:
        t = time.perf_counter()
        model, _ = flexible_model(rest_positions, level, float(e))
        out.append(jax.block_until_ready(simulate(model, y0, save_times, **kw)))
        secs.append(time.perf_counter() - t)
    return out, secs


def _flexible_row(n, level, e, sol, rest, seconds, rigid, batched):
    model, _ = flexible_model(rest, level, float(e))
    ok, msg = result_message(sol)
    ts = np.asarray(sol.ts)
    pos = np.asarray(sol.ys.positions)
    finite = np.all(np.isfinite(pos.reshape(len(ts), -1)), axis=1)
    last = int(np.nonzero(finite)[0][-1]) + 1 if finite.any() else 0
    ys = jax.tree.map(lambda a: a[:last], sol.ys)
    cls, meas = rh.classify_orbit(pos[:last], ok=ok)
    r = rh.trajectory_rheology(model, ts[:last], ys)
    window = "first_revolution"
    if r["n_periods"] < 1:  # no full revolution: average over the whole run instead (flagged)
        window = "whole_run"
        for k in ("intrinsic_viscosity", "n1", "n2"):
            r["mean_" + k] = float(rh.period_average(ts[:last], r[k], ts[0], ts[last - 1] - ts[0], 1))
    row = {
        "n_beads": n,
        "hydrodynamics": level,
        "stiffness": float(e),
        "s_eff": float(effective_stiffness(e, n)),
        "orbit_class": cls,
        "period_strain": r["period"] * SHEAR_RATE,
        "min_end_to_end": meas.get("min_straightness", np.nan),
        "intrinsic_viscosity": r["mean_intrinsic_viscosity"],
        "n1": r["mean_n1"],
        "n2": r["mean_n2"],
        "average_window": window,
        "max_bond_angle": meas.get("max_bond_angle", np.nan),
        "max_abs_turning": meas.get("max_abs_turning", np.nan),
        "max_counter_bend": meas.get("max_counter_bend", np.nan),
        "max_total_turning": meas.get("max_total_turning", np.nan),
        "u_fold": meas.get("u_fold", False),
        "rigid_period_strain": rigid[0],
        "rigid_intrinsic_viscosity": rigid[1],
        "steps": int(sol.num_steps),
        "status": msg,
        "batched": batched,
        "seconds": seconds,
    }
    snap = pos[int(np.argmin(rh.shape_measures(pos[:last])["straightness"]))] if last else None
    return row, snap


def run_flexible_sweep(n, level, stiffnesses, *, rotations=1.0, batched=False, verbose=True):
    """Rows (and the most bent snapshot of each run) of a stiffness sweep at one (N, level)."""
    rigid = _rigid_period(n, level)
    rest, y0 = perturbed_initial_state(n)
    t1 = 1.15 * rotations * rigid[0] / SHEAR_RATE
    ts = jnp.linspace(0.0, t1, int(SAVES_PER_ROTATION * 1.15 * rotations) + 1)
    sols, secs = simulate_sweep(rest, level, stiffnesses, y0, ts, batched=batched, max_steps=4_000_000)
    total = sum(secs)
    rows, snaps = [], []
    for e, sol, sec in zip(stiffnesses, sols, secs, strict=True):
        row, snap = _flexible_row(n, level, e, sol, rest, sec, rigid, batched)
        rows.append(row)
        snaps.append(snap)
    if verbose:
        for row in rows:
            print(
                f"flexible N={n:2d} {level:10s} E*={row['stiffness']:8.1f} S_eff={row['s_eff']:.3g} "
                f"{row['orbit_class']:16s} γ̇T={row['period_strain']:8.3f} min|R|/L={row['min_end_to_end']:.3f} "
                f"⟨[η]⟩={row['intrinsic_viscosity']:7.4f} ⟨[N1]⟩={row['n1']:+.4f} steps={row['steps']}",
                flush=True,
            )
        print(
            f"  sweep N={n} {level}: {total:.1f} s ({'one vmapped program' if batched else 'loop, one compilation'})",
            flush=True,
        )
    return rows, snaps


def study_flexible(
    out_dir,
    quick: bool = False,
    *,
    sweep=None,
    levels=FLEXIBLE_LEVELS,
    rotations=1.0,
    batched=None,
    verbose=True,
):
    r"""Flexible chains in shear over a stiffness sweep at free drain and FTS (see the module docstring for $E^*$).

    Each run starts at φ0 = `INITIAL_ANGLE` in the shear plane with the small in-plane shape perturbation
    `PERTURBATION` and lasts 1.15 × `rotations` rigid periods (explicit Tsit5). Writes `flexible.csv` (one row
    per (N, level, E*): orbit class, period γ̇T of the first revolution, minimum end-to-end distance / contour
    length, ⟨[η]⟩, ⟨[N1]⟩, ⟨[N2]⟩ over that revolution, shape measures, cost), `flexible_hi.csv` (free drain vs
    FTS at equal N and E*) and `flexible.png`. `batched` (default: on in quick mode) runs each sweep as one
    vmapped program. Returns `(rows, hi_rows)`.
    """
    _check_x64()
    os.makedirs(out_dir, exist_ok=True)
    sweep = sweep or (FLEXIBLE_SWEEP_QUICK if quick else FLEXIBLE_SWEEP)
    batched = quick if batched is None else batched
    rows, snaps = [], {}
    for n, es in sweep.items():
        for level in levels:
            r, s = run_flexible_sweep(n, level, es, rotations=rotations, batched=batched, verbose=verbose)
            rows += r
            for row, snap in zip(r, s, strict=True):
                snaps[(n, level, row["stiffness"])] = snap
            _write_csv(os.path.join(out_dir, "flexible.csv"), rows)  # partial results survive an interruption
    hi = _hi_table(rows)
    _write_csv(os.path.join(out_dir, "flexible.csv"), rows)
    if hi:
        _write_csv(os.path.join(out_dir, "flexible_hi.csv"), hi)
    np.savez(
        os.path.join(out_dir, "flexible_shapes.npz"),
        **{f"N{n}_{lvl}_E{e:g}": x for (n, lvl, e), x in snaps.items() if x is not None},
    )
    _plot_flexible(rows, snaps, os.path.join(out_dir, "flexible.png"))
    return rows, hi


def replot_flexible(out_dir):
    """Re-classify `flexible.csv` with the current rules, rewrite it, `flexible_hi.csv` and `flexible.png`
    (shapes from `flexible_shapes.npz`, if present) without re-running the simulations."""
    with open(os.path.join(out_dir, "flexible.csv")) as f:
        rows = [_parse(r) for r in csv.DictReader(f)]
    for r in rows:
        meas = {
            "min_straightness": r["min_end_to_end"],
            "max_abs_turning": r["max_abs_turning"],
            "max_counter_bend": r["max_counter_bend"],
            "max_total_turning": r.get("max_total_turning", 0.0),
        }
        r["orbit_class"] = rh.classify_measures(meas, ok=r["status"] == "successful")
    snaps = {}
    path = os.path.join(out_dir, "flexible_shapes.npz")
    if os.path.exists(path):
        with np.load(path) as z:
            shapes = dict(z)
        for r in rows:
            key = f"N{r['n_beads']}_{r['hydrodynamics']}_E{r['stiffness']:g}"
            snaps[(r["n_beads"], r["hydrodynamics"], r["stiffness"])] = shapes.get(key)
    hi = _hi_table(rows)
    _write_csv(os.path.join(out_dir, "flexible.csv"), rows)
    if hi:
        _write_csv(os.path.join(out_dir, "flexible_hi.csv"), hi)
    _plot_flexible(rows, snaps, os.path.join(out_dir, "flexible.png"))
    return rows, hi


def replot_stiff_limit(out_dir):
    """Redraw `stiff_limit.png` from `stiff_limit.csv`."""
    with open(os.path.join(out_dir, "stiff_limit.csv")) as f:
        rows = [_parse(r) for r in csv.DictReader(f)]
    _plot_stiff(rows, os.path.join(out_dir, "stiff_limit.png"))
    return rows


def _parse(row):
    out = {}
    for k, v in row.items():
        if k in ("hydrodynamics", "orbit_class", "status", "average_window", "batched", "u_fold"):
            out[k] = v
            continue
        try:
            f = float(v)
            out[k] = int(f) if k in ("n_beads", "steps") else f
        except ValueError:
            out[k] = v
    return out


def _hi_table(rows):
    """Free drain vs FTS at equal (N, E*): class change and ratios of period, ⟨[η]⟩, differences of ⟨[N1]⟩."""
    by = {(r["n_beads"], r["stiffness"], r["hydrodynamics"]): r for r in rows}
    out = []
    for (n, e, level), fd in sorted(by.items()):
        if level != "free_drain" or (n, e, "fts") not in by:
            continue
        fts = by[(n, e, "fts")]
        out.append(
            {
                "n_beads": n,
                "stiffness": e,
                "s_eff": fd["s_eff"],
                "class_free_drain": fd["orbit_class"],
                "class_fts": fts["orbit_class"],
                "class_changed": fd["orbit_class"] != fts["orbit_class"],
                "period_strain_free_drain": fd["period_strain"],
                "period_strain_fts": fts["period_strain"],
                "period_ratio_fts_over_fd": fts["period_strain"] / fd["period_strain"],
                "intrinsic_viscosity_free_drain": fd["intrinsic_viscosity"],
                "intrinsic_viscosity_fts": fts["intrinsic_viscosity"],
                "viscosity_ratio_fts_over_fd": fts["intrinsic_viscosity"] / fd["intrinsic_viscosity"],
                "n1_free_drain": fd["n1"],
                "n1_fts": fts["n1"],
                "min_end_to_end_free_drain": fd["min_end_to_end"],
                "min_end_to_end_fts": fts["min_end_to_end"],
            }
        )
    return out


_CLASS_MARK = {"rigid_rotation": "o", "springy_rotation": "s", "s_turn": "^", "complex": "X"}


def _plot_flexible(rows, snaps, path):
    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(12, 8.5))
    keys = sorted({(r["n_beads"], r["hydrodynamics"]) for r in rows})
    ylab = [f"N={n} {lvl}" for n, lvl in keys]
    for j, (n, lvl) in enumerate(keys):
        sel = [r for r in rows if (r["n_beads"], r["hydrodynamics"]) == (n, lvl)]
        c = _LEVEL_STYLE[lvl][0]
        for r in sel:
            ax[0, 0].scatter(
                r["stiffness"],
                j,
                marker=_CLASS_MARK[r["orbit_class"]],
                s=90,
                color=c,
                edgecolor="k",
            )
        e = [r["stiffness"] for r in sel]
        ls = ("-", "--", ":", "-.")[sorted({k[0] for k in keys}).index(n) % 4]
        mk = _LEVEL_STYLE[lvl][1]
        ax[0, 1].plot(
            e,
            [r["intrinsic_viscosity"] / r["rigid_intrinsic_viscosity"] for r in sel],
            ls,
            marker=mk,
            color=c,
            label=f"N={n} {lvl}",
        )
        ax[1, 0].plot(e, [r["n1"] for r in sel], ls, marker=mk, color=c, label=f"N={n} {lvl}")
    for name, mk in _CLASS_MARK.items():
        ax[0, 0].scatter([], [], marker=mk, color="w", edgecolor="k", label=name.replace("_", " "))
    ax[0, 0].set_yticks(range(len(keys)), ylab)
    ax[0, 0].set_ylim(-0.7, len(keys) - 0.3)
    for n in sorted({k[0] for k in keys}):
        fc = forgacs_mason_critical_stiffness(n)
        ax[0, 0].axvline(fc, color="0.6", lw=0.8, ls=":")
        ax[0, 0].annotate(f"FM $E^*_c$ N={n}", (fc, len(keys) - 0.5), fontsize=7, rotation=90, va="top")
    ax[0, 0].legend(fontsize=8, loc="lower right")
    ax[0, 0].set_title("Orbit class (Forgacs–Mason)")
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.set_xscale("log")
        a.set_xlabel(r"stiffness $E^* = E/(\eta\dot\gamma)$  [$S_{eff} = (\pi/64)E^*/N^4$]")
    ax[0, 1].axhline(1, color="k", lw=0.8)
    ax[0, 1].set_ylabel(r"$\langle[\eta]\rangle$ / rigid value (same N, level)")
    ax[0, 1].legend(fontsize=8)
    ax[1, 0].axhline(0, color="k", lw=0.8)
    ax[1, 0].set_ylabel(r"$\langle[N_1]\rangle$ over the first revolution")
    ax[1, 0].legend(fontsize=8)
    # most-bent shapes: one row per (N, level), one column per E*
    a = ax[1, 1]
    nmax = max(k[0] for k in keys)
    dx, dy = 2.3 * nmax * BEAD_RADIUS, 1.5 * nmax * BEAD_RADIUS
    cols = sorted({e for (_, _, e) in snaps})
    for j, (n, lvl) in enumerate(keys):
        for (nn, ll, e), x in snaps.items():
            if (nn, ll) != (n, lvl) or x is None:
                continue
            xc = np.asarray(x) - np.asarray(x).mean(0)
            a.plot(xc[:, 0] + cols.index(e) * dx, xc[:, 1] + j * dy, "-o", ms=1.5, lw=1, color=_LEVEL_STYLE[lvl][0])
        a.annotate(f"N={n} {lvl}", (-0.6 * dx, j * dy), fontsize=7, ha="right", va="center")
    for c, e in enumerate(cols):
        a.annotate(f"E*={e:g}", (c * dx, (len(keys) - 0.45) * dy), fontsize=7, ha="center")
    a.set_xlim(-1.6 * dx, (len(cols) - 0.4) * dx)
    a.set_ylim(-0.6 * dy, (len(keys) - 0.2) * dy)
    a.set_aspect("equal")
    a.set_title("Most bent shape of each run (min end-to-end distance)")
    a.axis("off")
    for b in (ax[0, 0], ax[0, 1], ax[1, 0]):
        import matplotlib.ticker as mticker

        b.xaxis.set_minor_formatter(mticker.NullFormatter())
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ----------------------------------------------------------------------------------------------------------
# Stiff limit


def study_stiff_limit(out_dir, quick: bool = False, *, n_beads=None, stiffnesses=None, levels=LEVELS, verbose=True):
    r"""Flexible chain with growing $E^*$ against the rigid chain, at each level: period and ⟨[η]⟩ converge.

    The flexible chain starts straight (no perturbation: a straight chain stays straight by symmetry) at
    φ0 = `INITIAL_ANGLE`; after `RELAXATION_TIMES` bending times (the springs load), its next full revolution
    gives γ̇T and ⟨[η]⟩, ⟨[N1]⟩, compared with the exact rigid
    values (`rigid_in_plane_orbit`). Writes `stiff_limit.csv` and `stiff_limit.png`; returns the rows.
    """
    _check_x64()
    os.makedirs(out_dir, exist_ok=True)
    n = n_beads or (STIFF_N_QUICK if quick else STIFF_N)
    es = stiffnesses or (STIFF_SWEEP_QUICK if quick else STIFF_SWEEP)
    rows = []
    for level in levels:
        rigid_t, rigid_eta, o = _rigid_period(n, level, n_angles=256)
        rest, y0 = perturbed_initial_state(n, amplitude=0.0)
        period = rigid_t / SHEAR_RATE
        dt = period / SAVES_PER_ROTATION
        for e in es:
            t = time.perf_counter()
            # skip the start-up transient (the springs load within a few bending times 8πηa³/k_b)
            t_start = dt * np.ceil(RELAXATION_TIMES * 64.0 / (e * SHEAR_RATE) / dt)
            ts = jnp.arange(int(round(t_start / dt)) + int(SAVES_PER_ROTATION * 1.05) + 1) * dt
            model, _ = flexible_model(rest, level, float(e))
            # tight tolerances: the explicit step is stability-limited (∝ 1/E*) anyway, and the stress carries
            # k·(position error), an error floor ∝ E*·rtol
            sol = simulate(model, y0, ts, rtol=STIFF_RTOL, atol=STIFF_RTOL * 1e-2, max_steps=4_000_000)
            ok, msg = result_message(sol)
            r = rh.trajectory_rheology(model, sol.ts, sol.ys, t_start=t_start)
            row = {
                "n_beads": n,
                "hydrodynamics": level,
                "stiffness": float(e),
                "s_eff": float(effective_stiffness(e, n)),
                "period_strain": r["period"] * SHEAR_RATE,
                "intrinsic_viscosity": r["mean_intrinsic_viscosity"],
                "n1": r["mean_n1"],
                "n2": r["mean_n2"],
                "rigid_period_strain": rigid_t,
                "rigid_intrinsic_viscosity": rigid_eta,
                "rigid_n1": float(o["mean_n1"]),
                "rel_diff_period": r["period"] * SHEAR_RATE / rigid_t - 1,
                "rel_diff_viscosity": r["mean_intrinsic_viscosity"] / rigid_eta - 1,
                "steps": int(sol.num_steps),
                "status": msg,
                "seconds": time.perf_counter() - t,
            }
            rows.append(row)
            if verbose:
                print(
                    f"stiff N={n} {level:10s} E*={e:8.0f} γ̇T={row['period_strain']:.6f} (rigid {rigid_t:.6f}, "
                    f"{row['rel_diff_period']:+.2e}) ⟨[η]⟩={row['intrinsic_viscosity']:.6f} (rigid {rigid_eta:.6f}, "
                    f"{row['rel_diff_viscosity']:+.2e}) ⟨[N1]⟩={row['n1']:+.2e} steps={row['steps']} "
                    f"({row['seconds']:.1f} s)",
                    flush=True,
                )
    _write_csv(os.path.join(out_dir, "stiff_limit.csv"), rows)
    _plot_stiff(rows, os.path.join(out_dir, "stiff_limit.png"))
    return rows


def _plot_stiff(rows, path):
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    for level, (c, mk) in _LEVEL_STYLE.items():
        sel = [r for r in rows if r["hydrodynamics"] == level]
        if not sel:
            continue
        e = np.array([r["stiffness"] for r in sel])
        ax[0].loglog(e, [abs(r["rel_diff_period"]) for r in sel], mk + "-", color=c, label=f"{level}: period")
        ax[0].loglog(
            e,
            [abs(r["rel_diff_viscosity"]) for r in sel],
            mk + "--",
            color=c,
            mfc="none",
            label=f"{level}: ⟨[η]⟩",
        )
        ax[1].semilogx(e, [r["intrinsic_viscosity"] for r in sel], mk + "-", color=c, label=level)
        ax[1].axhline(sel[0]["rigid_intrinsic_viscosity"], color=c, lw=0.8, ls=":")
        ax[2].loglog(e, [abs(r["n1"]) for r in sel], mk + "-", color=c, label=level)
    e = np.array(sorted({r["stiffness"] for r in rows}))
    ref = [r for r in rows if r["stiffness"] == e[0]]
    y0 = max(abs(r["rel_diff_period"]) for r in ref)
    ax[0].loglog(e, 2 * y0 * (e[0] / e) ** 2, "k:", lw=1, label=r"$\propto 1/E^{*2}$")
    ax[0].loglog(e, 2 * y0 * e[0] / e, "k-.", lw=0.8, label=r"$\propto 1/E^*$")
    n0 = max(abs(r["n1"]) for r in ref)
    ax[2].loglog(e, 1.3 * n0 * e[0] / e, "k:", lw=1, label=r"$\propto 1/E^*$")
    ax[0].set_ylabel("|flexible / rigid − 1|")
    ax[1].set_ylabel(r"$\langle[\eta]\rangle$ (dotted: rigid)")
    ax[2].set_ylabel(r"$|\langle[N_1]\rangle|$ (rigid: 0)")
    import matplotlib.ticker as mticker

    for a in ax:
        a.set_xlabel(r"$E^* = E/(\eta\dot\gamma)$")
        a.xaxis.set_minor_formatter(mticker.NullFormatter())
        a.legend(fontsize=7)
    ax[0].set_title(f"Stiff limit, N = {rows[0]['n_beads']}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ----------------------------------------------------------------------------------------------------------
# Command line


STUDIES = {"rigid": study_rigid, "flexible": study_flexible, "stiff-limit": study_stiff_limit}


def add_study_parser(subparsers):
    """Add the `study` subcommand to an `argparse` subparsers object (for the `jaxfiber` CLI)."""
    p = subparsers.add_parser("study", help="run a rheology study (rigid, flexible, stiff-limit) → CSV + PNG")
    _add_arguments(p)
    return p


def _add_arguments(p):
    p.add_argument("which", choices=[*STUDIES, "all"], help="which study")
    p.add_argument("--out", default="study", help="output folder for CSV tables and PNG figures")
    p.add_argument("--quick", action="store_true", help="a tiny subset (a minute or two)")


def run_study_command(args) -> int:
    """Run the study named by parsed `args` (`which`, `out`, `quick`); float64 must already be on."""
    names = list(STUDIES) if args.which == "all" else [args.which]
    for name in names:
        t = time.perf_counter()
        STUDIES[name](args.out, quick=args.quick)
        print(f"study {name}: {time.perf_counter() - t:.1f} s → {args.out}", flush=True)
    return 0
