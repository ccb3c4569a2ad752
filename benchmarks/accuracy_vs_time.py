"""Benchmark: accuracy against wall time for every hydrodynamic level × solver × tolerance × scene.

Scenes (simple shear γ̇ = 1, a = η = 1, started in the shear plane 0.3 rad from the flow axis, run for
1.1 rigid FTS rotation periods so that every level completes one full revolution):

* ``rigid10``: a rigid straight fiber of 10 beads (Jeffery orbit, γ̇T ≈ 53 at FTS);
* ``flex10``: a flexible fiber of 10 beads at E* = E/(ηγ̇) = 500 (the default scene's stiffness), between the
  S-turn (E* = 300) and springy (E* = 1000) classes of the flexible study: near the buckling threshold;
* ``flex20``: a flexible fiber of 20 beads at E* = 3000, the stiffest of the study's N = 20 sweep (S turn,
  end-to-end / contour down to 0.57 at FTS); its rigid rotation needs E* ≳ 3·10⁴, out of reach of explicit steps.

Flexible fibers start with the study's 1 %-of-a-radius in-plane C+S perturbation
(`jf.apps.study.perturbed_initial_state`) so that buckling is seeded deterministically, not by round-off.

For each scene and level (free drain, FT, FTS) and each solver setting — explicit adaptive ``tsit5`` at
rtol = 1e-3 … 1e-8 (atol = rtol·1e-2), implicit ``kvaerno5`` at a few tolerances only (each implicit step does a
full Newton iteration with a dense Jacobian of the vector field: ~1 s per step for a flexible 10-bead FTS fiber
on 2 cores), fixed-step ``tsit5_fixed`` at steps of 1, ½ (and ¼) × the mean accepted step of the loosest
adaptive run — it records the wall time of the solve (compilation timed apart) and the error of what users
read off a run:

* ``period``: the first full revolution (`jf.analysis.trajectory_rheology`), relative error;
* ``eta``: ⟨[η]⟩ over that revolution, relative error;
* ``final_positions``: RMS bead-position difference at the end, in bead radii;
* ``final_shape``: the same after optimal superposition (rigid motion removed; flexible only).

Errors are measured twice: against a tight-tolerance reference of the *same* level (tsit5, rtol 1e-10:
discretisation error of the solver setting), and against the tight FTS reference (what the result differs from
the most complete model: model error + discretisation error). The tsit5 reference is checked against dopri8 at
the same tolerance (``reference_check``) where ``--ref-check`` asks for it (full runs: rigid10, flex10).

Tolerances and fixed steps are passed as arrays, so each (scene, level, solver) compiles once
(`eqx.filter_jit(...).lower(...).compile()`, timed apart) and every tolerance reuses the program.

Usage::

    python benchmarks/accuracy_vs_time.py            # everything (~15–20 min on 2 cores)
    python benchmarks/accuracy_vs_time.py --quick    # rigid10 (free drain, FTS) + flex10 (FTS): each solver kind once
    python benchmarks/accuracy_vs_time.py --scenes flex10 --levels fts --no-write

Records go to ``benchmarks/results/accuracy_vs_time.jsonl``, the Pareto plots (error against run time) to
``benchmarks/results/accuracy_vs_time_{own,fts}.png`` (``--plot-dir`` to change; ``--no-plot`` to skip).
"""

from __future__ import annotations

import os

# Small dense solves on a shared 2-core CPU: XLA's multi-threaded Eigen and OpenBLAS's own pool stall under
# contention (benchmarks/README.md). Single-threaded unless the caller chose otherwise; recorded in every record.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402

# A benchmark script, not the library: it may choose the global precision. All figures are float64.
jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _timing  # noqa: E402

import jaxfiber as jf  # noqa: E402

rh = jf.analysis
study = jf.apps.study

RESULTS = Path(__file__).resolve().parent / "results"
LEVELS = ("free_drain", "ft", "fts")
RIGID_FTS_PERIOD = {10: 53.260, 20: 97.859}  # γ̇T of the rigid chain at FTS (docs results table)
SAVE_INTERVAL = 0.25
REF_RTOL = 1e-10
ATOL_FACTOR = 1e-2  # atol = rtol · 1e-2 (positions in bead radii, quaternions)
MAX_STEPS = 400_000
FIXED_BASE_RTOL = 1e-6
"""Fixed steps are multiples of the mean accepted step of tsit5 at this rtol (the library default)."""

SCENES = {
    "rigid10": {"model": "rigid", "n_beads": 10, "stiffness": None},
    "flex10": {"model": "flexible", "n_beads": 10, "stiffness": 500.0},
    "flex20": {"model": "flexible", "n_beads": 20, "stiffness": 3000.0},
}

FULL = {
    "scenes": ("rigid10", "flex10", "flex20"),
    "levels": LEVELS,
    "tsit5_rtols": {
        "rigid10": (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8),
        "flex10": (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8),
        "flex20": (1e-3, 1e-4, 1e-6, 1e-8),
    },
    # Implicit: ~1 s per step for flex10 at FTS (Newton with a dense 70×70 Jacobian of the vector field per
    # iteration); flex20 would take ~10 min per run, so it is left out.
    "kvaerno5": {
        "rigid10": {lv: (1e-4, 1e-6, 1e-8) for lv in LEVELS},
        "flex10": {"fts": (1e-4,)},
        "flex20": {},
    },
    "fixed_factors": {"rigid10": (1.0, 0.5, 0.25), "flex10": (1.0, 0.5, 0.25), "flex20": (1.0, 0.5)},
    "ref_check": ("rigid10", "flex10"),
}
QUICK = {
    "scenes": ("rigid10", "flex10"),
    "levels": ("free_drain", "fts"),
    "tsit5_rtols": {"rigid10": (1e-3, 1e-6), "flex10": (1e-3, 1e-6)},
    "kvaerno5": {"rigid10": {"fts": (1e-4,)}, "flex10": {}},
    "fixed_factors": {"rigid10": (1.0,), "flex10": ()},
    "ref_check": (),
    "levels_by_scene": {"flex10": ("fts",)},
}


# ------------------------------------------------------------------------------------------------
# Scenes and runs


def make_problem(scene: str, level: str):
    """(model, y0, save_times) of a scene at a level."""
    spec = SCENES[scene]
    n = spec["n_beads"]
    t1 = 1.1 * RIGID_FTS_PERIOD[n]
    n_save = int(round(t1 / SAVE_INTERVAL))
    ts = jnp.asarray(SAVE_INTERVAL * np.arange(n_save + 1))
    angle = study.INITIAL_ANGLE
    if spec["model"] == "rigid":
        s = jf.scene.scene_from_dict(
            {
                "fiber": {
                    "model": "rigid",
                    "n_beads": n,
                    "initial": {"direction": [np.cos(angle), np.sin(angle), 0.0]},
                },
                "flow": {"type": "simple_shear", "rate": 1.0},
                "hydrodynamics": {"level": level},
                "time": {"duration": float(ts[-1]), "save_interval": SAVE_INTERVAL},
            }
        )
        problem = jf.scene.build(s)
        model, y0 = problem.model, problem.y0
    else:
        rest, y0 = study.perturbed_initial_state(n, angle=angle)
        model, _ = study.flexible_model(rest, level, spec["stiffness"])
    return model, y0, ts


def _positions(model, ys):
    if isinstance(ys, jf.RigidState):
        return np.asarray(jax.vmap(model.bead_positions)(ys))
    return np.asarray(ys.positions)


def _kabsch_rms(x, y):
    """RMS distance between bead sets `(N, 3)` after the best rotation + translation of `x` onto `y`."""
    xc, yc = x - x.mean(0), y - y.mean(0)
    u, _, vt = np.linalg.svd(xc.T @ yc)
    d = np.sign(np.linalg.det(u @ vt))
    r = u @ np.diag([1.0, 1.0, d]) @ vt
    return float(np.sqrt(np.mean(np.sum((xc @ r - yc) ** 2, axis=1))))


def observables(model, ts, sol) -> dict:
    """What users read off the run: period, ⟨[η]⟩ over it, the final bead positions."""
    ok, msg = jf.integrate.result_message(sol)
    out = {"ok": ok, "status": msg}
    if not ok:
        return out
    r = rh.trajectory_rheology(model, ts, sol.ys)
    out["period"] = r["period"]
    out["eta"] = r["mean_intrinsic_viscosity"]
    out["final_positions"] = _positions(model, sol.ys)[-1]
    return out


def errors(obs, ref, rigid: bool) -> dict:
    """Errors of `obs` against `ref`: relative (period, eta), in bead radii (positions, shape)."""
    if not obs.get("ok") or not ref.get("ok"):
        return {k: None for k in ("period", "eta", "final_positions", "final_shape")}
    x, y = obs["final_positions"], ref["final_positions"]
    return {
        "period": abs(obs["period"] - ref["period"]) / abs(ref["period"]),
        "eta": abs(obs["eta"] - ref["eta"]) / abs(ref["eta"]),
        "final_positions": float(np.sqrt(np.mean(np.sum((x - y) ** 2, axis=1)))),
        "final_shape": None if rigid else _kabsch_rms(x, y),
    }


class Program:
    """One compiled `simulate` for (scene, level, solver): tolerances / dt are traced arguments."""

    def __init__(self, model, y0, ts, solver):
        self.solver = solver
        self.fixed = solver.endswith("_fixed")
        self.args = (model, y0, ts)

        def run(model, y0, ts, rtol, atol, dt0):
            return jf.simulate(
                model,
                y0,
                ts,
                solver=solver,
                rtol=rtol,
                atol=atol,
                dt0=dt0 if self.fixed else None,
                max_steps=MAX_STEPS,
            )

        one = jnp.asarray(1e-6)
        t0 = time.perf_counter()
        self.compiled = eqx.filter_jit(run).lower(model, y0, ts, one, one, one).compile()
        self.compile_s = time.perf_counter() - t0

    def __call__(self, rtol, atol, dt0, repeats_if_fast: int):
        """Solve; repeat (up to `repeats_if_fast` times in all) when a run is under 2 s. Seconds of each."""
        args = (*self.args, jnp.asarray(rtol), jnp.asarray(atol), jnp.asarray(dt0))
        times = []
        while True:
            t0 = time.perf_counter()
            sol = jax.block_until_ready(self.compiled(*args))
            times.append(time.perf_counter() - t0)
            if len(times) >= repeats_if_fast or sum(times) > 2.0:
                return sol, times


# ------------------------------------------------------------------------------------------------
# The sweep


def sweep(plan, levels, scenes, repeats, env, log):
    records = []
    for scene in scenes:
        lv = tuple(x for x in levels if x in plan.get("levels_by_scene", {}).get(scene, levels))
        records += sweep_scene(plan, scene, lv, repeats, env, log)
    return records


def sweep_scene(plan, scene, levels, repeats, env, log):
    """Records of one scene: references, every setting, model errors."""
    records = []
    rigid = SCENES[scene]["model"] == "rigid"
    refs = {}
    progs = {}
    fixed_base = {}
    problems = {lv: make_problem(scene, lv) for lv in set(levels) | {"fts"}}

    def program(level, solver):
        key = (level, solver)
        if key not in progs:
            progs[key] = Program(*problems[level], solver)
            log(f"  {scene} {level} {solver}: compiled in {progs[key].compile_s:.1f} s")
        return progs[key]

    # references: tsit5 at REF_RTOL for each level (FTS first: it is also the cross-level reference)
    for level in ["fts"] + [lv for lv in levels if lv != "fts"]:
        prog = program(level, "tsit5")
        sol, times = prog(REF_RTOL, REF_RTOL * ATOL_FACTOR, 0.0, 1)
        obs = observables(problems[level][0], problems[level][2], sol)
        if not obs["ok"]:
            raise SystemExit(f"{scene} {level}: reference run failed ({obs['status']})")
        refs[level] = (obs, sol, times)
        log(
            f"  {scene} {level} reference (tsit5 rtol {REF_RTOL:g}): {int(sol.num_steps)} steps, "
            f"{_timing.format_seconds(min(times))}; γ̇T = {obs['period']:.8f}, ⟨[η]⟩ = {obs['eta']:.8f}"
        )
    ref_check = {}
    if scene in plan["ref_check"]:
        for level in ["fts"]:
            prog = program(level, "dopri8")
            sol, _ = prog(REF_RTOL, REF_RTOL * ATOL_FACTOR, 0.0, 1)
            obs = observables(problems[level][0], problems[level][2], sol)
            ref_check[level] = errors(obs, refs[level][0], rigid)
            log(f"  {scene} {level} reference check (dopri8 vs tsit5 at {REF_RTOL:g}): {ref_check[level]}")

    settings = []  # (level, solver, rtol, dt0)
    for level in levels:
        settings += [(level, "tsit5", r, None) for r in plan["tsit5_rtols"][scene]]
        settings += [(level, "kvaerno5", r, None) for r in plan["kvaerno5"][scene].get(level, ())]
    for level, solver, rtol, dt0 in settings + [
        (lv, "tsit5_fixed", None, f) for lv in levels for f in plan["fixed_factors"][scene]
    ]:
        prog = program(level, solver)
        if solver == "tsit5_fixed":
            factor = dt0
            base = fixed_base[level]
            dt0 = base * factor
            sol, times = prog(1e-6, 1e-8, dt0, repeats)
        else:
            factor = None
            sol, times = prog(rtol, rtol * ATOL_FACTOR, 0.0, repeats)
        model, _, ts = problems[level]
        obs = observables(model, ts, sol)
        rec = {
            **env,
            "benchmark": "accuracy_vs_time",
            "scene": scene,
            "model": SCENES[scene]["model"],
            "n_beads": SCENES[scene]["n_beads"],
            "stiffness": SCENES[scene]["stiffness"],
            "level": level,
            "solver": solver,
            "rtol": rtol,
            "atol": None if rtol is None else rtol * ATOL_FACTOR,
            "dt0": dt0,
            "dt_factor": factor,
            "t_end": float(ts[-1]),
            "dtype": "float64",
            "batch_size": 1,
            "steps": int(sol.num_steps),
            "accepted_steps": int(sol.num_accepted_steps),
            "rejected_steps": int(sol.num_rejected_steps),
            "ok": obs["ok"],
            "status": obs["status"],
            "compile_s": prog.compile_s,
            "median_s": statistics.median(times),
            "min_s": min(times),
            "times_s": times,
            "repeats": len(times),
            "period": obs.get("period"),
            "eta": obs.get("eta"),
            "error_own": errors(obs, refs[level][0], rigid),
            "error_fts": errors(obs, refs["fts"][0], rigid),
            "reference_rtol": REF_RTOL,
            "reference_steps": int(refs[level][1].num_steps),
            "reference_min_s": min(refs[level][2]),
            "reference_check": ref_check.get("fts"),
            "loadavg_1m": os.getloadavg()[0],
        }
        if solver == "tsit5" and rtol == FIXED_BASE_RTOL:
            fixed_base[level] = float(ts[-1]) / max(int(sol.num_accepted_steps), 1)
        records.append(rec)
        log(rec)
    # model error: each level's tight reference against the FTS one
    for level in levels:
        if level == "fts":
            continue
        records.append(
            {
                **env,
                "benchmark": "accuracy_vs_time",
                "scene": scene,
                "level": level,
                "solver": "reference",
                "rtol": REF_RTOL,
                "kind": "model_error",
                "error_fts": errors(refs[level][0], refs["fts"][0], rigid),
                "period": refs[level][0]["period"],
                "eta": refs[level][0]["eta"],
                "min_s": min(refs[level][2]),
            }
        )
        log(f"  {scene} {level}: model error vs FTS {records[-1]['error_fts']}")
    records.append(
        {
            **env,
            "benchmark": "accuracy_vs_time",
            "scene": scene,
            "level": "fts",
            "solver": "reference",
            "rtol": REF_RTOL,
            "kind": "reference",
            "period": refs["fts"][0]["period"],
            "eta": refs["fts"][0]["eta"],
            "min_s": min(refs["fts"][2]),
            "steps": int(refs["fts"][1].num_steps),
            "reference_check": ref_check.get("fts"),
        }
    )
    return records


# ------------------------------------------------------------------------------------------------
# Summaries: Pareto plot and recommendations

METRICS = (
    ("period", "period (rel.)"),
    ("eta", "⟨[η]⟩ (rel.)"),
    ("final_positions", "final positions (RMS / a)"),
)
COLORS = {"free_drain": "tab:green", "ft": "tab:blue", "fts": "tab:red"}
MARKERS = {"tsit5": "o", "kvaerno5": "s", "tsit5_fixed": "^", "dopri8": "D"}
FLOOR = 1e-13


def _runs(records):
    return [r for r in records if r.get("solver") in MARKERS and "error_own" in r]


def pareto_front(points):
    """(time, error) points on the lower-left front, sorted by time."""
    front, best = [], np.inf
    for t, e in sorted(points):
        if e < best:
            front.append((t, e))
            best = e
    return front


def plot(records, path: Path, which: str):
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = _runs(records)
    scenes = [sc for sc in SCENES if any(r["scene"] == sc for r in runs)]
    fig, axes = plt.subplots(len(scenes), len(METRICS), figsize=(4.2 * len(METRICS), 3.3 * len(scenes)), squeeze=False)
    for i, scene in enumerate(scenes):
        for j, (metric, label) in enumerate(METRICS):
            ax = axes[i, j]
            for level in LEVELS:
                pts = []
                for r in runs:
                    err = (r[f"error_{which}"] or {}).get(metric)
                    if r["scene"] != scene or r["level"] != level or err is None:
                        continue
                    e = max(err, FLOOR)
                    pts.append((r["min_s"], e))
                    ax.loglog(
                        r["min_s"],
                        e,
                        MARKERS[r["solver"]],
                        color=COLORS[level],
                        mfc="none" if r["solver"] != "tsit5" else COLORS[level],
                        ms=5,
                    )
                if pts:
                    f = pareto_front(pts)
                    ax.step(*zip(*f, strict=True), where="post", color=COLORS[level], lw=0.8, alpha=0.6)
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.set_title(f"{scene}: {label}", fontsize=9)
            ax.grid(True, which="both", lw=0.3)
            if i == len(scenes) - 1:
                ax.set_xlabel("run time (s, min; compile apart)")
            if j == 0:
                ax.set_ylabel(f"error vs {'own-level' if which == 'own' else 'FTS'} reference")
    handles = [
        plt.Line2D([], [], color=c, marker="o", ls="", label=lv.replace("_", " ")) for lv, c in COLORS.items()
    ] + [
        plt.Line2D([], [], color="k", marker=m, ls="", mfc="none" if s != "tsit5" else "k", label=s)
        for s, m in MARKERS.items()
        if s != "dopri8"
    ]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=8, frameon=False)
    fig.suptitle(
        "accuracy against run time — error vs "
        + (
            "the same level's tight reference (discretisation)"
            if which == "own"
            else "the tight FTS reference (model + discretisation)"
        ),
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


TARGETS = (1e-2, 1e-4, 1e-6)


def recommendations(records):
    """Cheapest setting per (scene, level, target) whose period and ⟨[η]⟩ errors vs own reference ≤ target."""
    rows = []
    runs = _runs(records)
    for scene in [sc for sc in SCENES if any(r["scene"] == sc for r in runs)]:
        for level in LEVELS:
            cand = [r for r in runs if r["scene"] == scene and r["level"] == level and r["ok"]]
            if not cand:
                continue
            for target in TARGETS:
                good = [r for r in cand if max(r["error_own"]["period"], r["error_own"]["eta"]) <= target]
                if not good:
                    rows.append({"scene": scene, "level": level, "target": f"{target:g}", "setting": "none"})
                    continue
                best = min(good, key=lambda r: r["min_s"])
                setting = best["solver"] + (
                    f" rtol {best['rtol']:g}" if best["rtol"] is not None else f" dt {best['dt0']:.3g}"
                )
                rows.append(
                    {
                        "scene": scene,
                        "level": level,
                        "target": f"{target:g}",
                        "setting": setting,
                        "time": _timing.format_seconds(best["min_s"]),
                        "steps": best["steps"],
                        "err_period": f"{best['error_own']['period']:.1e}",
                        "err_eta": f"{best['error_own']['eta']:.1e}",
                        "err_x": f"{best['error_own']['final_positions']:.1e}",
                        "vs_fts_period": f"{best['error_fts']['period']:.1e}",
                        "vs_fts_eta": f"{best['error_fts']['eta']:.1e}",
                    }
                )
    return rows


def print_recommendations(records):
    rows = recommendations(records)
    print()
    print("cheapest setting with period and ⟨[η]⟩ errors (vs the same level's reference) ≤ target:")
    print(
        _timing.format_table(
            rows,
            [
                ("scene", "scene"),
                ("level", "level"),
                ("target", "target"),
                ("setting", "setting"),
                ("time", "run time"),
                ("steps", "steps"),
                ("err_period", "T err"),
                ("err_eta", "⟨[η]⟩ err"),
                ("err_x", "x err / a"),
                ("vs_fts_period", "T vs FTS"),
                ("vs_fts_eta", "⟨[η]⟩ vs FTS"),
            ],
        )
    )


def last_run(path: Path) -> list[dict]:
    """For each scene, its records from the most recent full (not --quick) run in a JSON-lines file."""
    import json

    recs = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    recs = [r for r in recs if r.get("benchmark") == "accuracy_vs_time" and not r.get("quick")]
    if not recs:
        raise SystemExit(f"no accuracy_vs_time records of a full run in {path}")
    latest = {r["scene"]: r["timestamp"] for r in recs}
    return [r for r in recs if r["timestamp"] == latest[r["scene"]]]


def _fmt_err(e):
    return "—" if e is None else f"{e:.1e}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="rigid10 (free drain, FTS) + flex10 (FTS), 2 tolerances")
    p.add_argument("--scenes", nargs="+", choices=list(SCENES))
    p.add_argument("--levels", nargs="+", choices=LEVELS)
    p.add_argument("--repeats", type=int, default=3, help="timed repeats of runs shorter than 2 s")
    p.add_argument("--ref-check", action="store_true", help="dopri8 check of every FTS reference")
    p.add_argument("--output", type=Path, default=RESULTS / "accuracy_vs_time.jsonl")
    p.add_argument("--plot-dir", type=Path, default=RESULTS)
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--no-write", action="store_true")
    p.add_argument(
        "--replot",
        action="store_true",
        help="redraw plots and tables from --output (each scene's latest full run); run nothing",
    )
    args = p.parse_args(argv)
    if args.replot:
        records = last_run(args.output)
        print_recommendations(records)
        for which in ("own", "fts"):
            plot(records, args.plot_dir / f"accuracy_vs_time_{which}.png", which)
        stamps = sorted({r["timestamp"] for r in records})
        print(f"replotted {len(records)} records (runs of {', '.join(stamps)}) into {args.plot_dir}")
        return 0
    plan = dict(QUICK if args.quick else FULL)
    scenes = tuple(args.scenes or plan["scenes"])
    levels = tuple(args.levels or plan["levels"])
    if args.levels:
        plan["levels_by_scene"] = {}
    if args.ref_check:
        plan["ref_check"] = scenes
    for key in ("tsit5_rtols", "kvaerno5", "fixed_factors"):
        for s in scenes:
            plan[key].setdefault(s, FULL[key][s])
    env = _timing.environment()
    env["quick"] = bool(args.quick)
    env["openblas_num_threads"] = os.environ.get("OPENBLAS_NUM_THREADS", "")
    print(
        f"accuracy_vs_time: {env['device_kind']} ({env['platform']}), jax {env['jax_version']}, float64, "
        f"{env['nproc']} CPU(s), load {env['loadavg_1m_at_start']}, XLA_FLAGS={env['xla_flags']!r}, "
        f"OPENBLAS_NUM_THREADS={env['openblas_num_threads']!r}, git {env['git_sha'][:10]}"
        f"{' (dirty)' if env['git_dirty'] else ''}",
        flush=True,
    )

    def log(item):
        if isinstance(item, str):
            print(item, flush=True)
            return
        r = item
        eo, ef = r["error_own"], r["error_fts"]
        what = f"rtol {r['rtol']:g}" if r["rtol"] is not None else f"dt {r['dt0']:.4g}"
        print(
            f"{r['scene']:>8} {r['level']:>10} {r['solver']:>11} {what:>12}  "
            f"{_timing.format_seconds(r['min_s']):>9} {r['steps']:>7} steps  "
            f"own: T {_fmt_err(eo['period'])} η {_fmt_err(eo['eta'])} x {_fmt_err(eo['final_positions'])}  "
            f"FTS: T {_fmt_err(ef['period'])} η {_fmt_err(ef['eta'])} x {_fmt_err(ef['final_positions'])}"
            f"{'' if r['ok'] else '  FAILED: ' + r['status']}",
            flush=True,
        )

    t0 = time.perf_counter()
    records = sweep(plan, levels, scenes, args.repeats, env, log)
    total = time.perf_counter() - t0
    print_recommendations(records)
    print(f"total wall time {total:.1f} s; 1-min load average at end {os.getloadavg()[0]:.2f}")
    if not args.no_plot:
        for which in ("own", "fts"):
            path = args.plot_dir / f"accuracy_vs_time_{which}.png"
            plot(records, path, which)
            print(f"wrote {path}")
    if not args.no_write:
        for r in records:
            r["total_wall_s"] = total
        _timing.append_jsonl(args.output, records)
        print(f"appended {len(records)} records to {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
