"""Benchmark: one right-hand-side evaluation and one full rotation of the default scene, per level.

The default scene (`jf.scene.default_scene()`: a flexible fiber of 10 touching beads of radius 1 (length),
E = 500 (force/length²), simple shear γ̇ = 1 (1/time), started 0.3 rad from the flow axis, tsit5 at rtol 1e-6 /
atol 1e-8, 60 time units = one rotation) is built with `jf.scene.build` at its own level (FTS) and, for comparison,
at free drain and FT. For each level:

* ``vector_field``: one evaluation of `model.vector_field(t, state)` at the initial state (elastic forces by
  `jax.grad`, mobility solve, non-slip multipliers);
* ``rotation``: `jf.integrate.simulate` over the scene's save times (one full rotation), checked to complete a
  revolution (`jf.analysis.trajectory_rheology` gives its period γ̇T, 1) before it is timed.

Both are compiled apart (`jax.jit(fn).lower(*args).compile()`, the model's arrays passed as arguments), warmed up
once and timed `--repeats` times (median and min, wall seconds).

Each threading mode runs in its own process (XLA reads its flags when its CPU backend starts), one after the other,
`--rounds` times (A B C A B C …):

* ``single``: `OPENBLAS_NUM_THREADS=1` and `XLA_FLAGS=--xla_cpu_multi_thread_eigen=false` in the environment;
* ``configured``: no threading variable set, `jf.configure_cpu()` called after import (one BLAS thread, set at
  run time; what the notebooks and the README's quick start do);
* ``default``: no threading variable set and no call (what a Python user got before `configure_cpu`).

The table gives each mode's figures and their ratio to ``single`` (the issue's target: ``configured`` within 1.3×
at a load of 2–4). Records (with `threads`) go to ``benchmarks/results/bench_scene.jsonl``.

Usage::

    python benchmarks/bench_scene.py            # free drain, FT, FTS; single, configured, default (~4 min)
    python benchmarks/bench_scene.py --quick    # FTS only; single and configured (~50 s, mostly compiling)
    python benchmarks/bench_scene.py --threads configured --levels ft   # one mode, one level
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax

# A benchmark script, not the library: it may choose the global precision. All figures are float64.
jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _timing  # noqa: E402

import jaxfiber as jf  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "bench_scene.jsonl"
LEVELS = ("free_drain", "ft", "fts")


def run_level(level, repeats, env, log):
    scene = jf.scene.default_scene().replace(**{"hydrodynamics.level": level})
    problem = jf.scene.build(scene)
    model, y0, save_times, options = problem.model, problem.y0, problem.save_times, problem.options.as_kwargs()
    params, static = eqx.partition(model, eqx.is_array)
    ts = jnp.asarray(save_times)
    n = int(y0.positions.shape[0])
    records = []

    def vf(params, y):
        return eqx.combine(params, static).vector_field(0.0, y)

    def check_vf(out):
        if not all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree.leaves(out)):
            raise SystemExit(f"{level}: non-finite vector field")

    t = _timing.bench(vf, params, y0, repeats=max(repeats, 20), check=check_vf)
    rec = {
        **env,
        "benchmark": "scene",
        "scene": "default",
        "level": level,
        "path": "vector_field",
        "n_beads": n,
        "batch_size": 1,
        "dtype": "float64",
        **t.record(),
    }
    records.append(rec)
    log(rec)

    def rotation(params, y0, ts):
        return jf.integrate.simulate(eqx.combine(params, static), y0, ts, **options)

    info = {}

    def check_rotation(sol):
        ok, msg = jf.integrate.result_message(sol)
        if not ok:
            raise SystemExit(f"{level}: the default scene failed: {msg}")
        r = jf.analysis.trajectory_rheology(model, np.asarray(sol.ts), sol.ys)
        if not np.isfinite(r["period"]):
            raise SystemExit(f"{level}: no full revolution in {float(ts[-1])} time units")
        info.update(period=r["period"], steps=int(sol.num_steps), rejected=int(sol.num_rejected_steps))

    t = _timing.bench(rotation, params, y0, ts, repeats=repeats, check=check_rotation)
    rec = {
        **env,
        "benchmark": "scene",
        "scene": "default",
        "level": level,
        "path": "rotation",
        "n_beads": n,
        "batch_size": 1,
        "dtype": "float64",
        "duration": float(ts[-1]),
        "solver": options["solver"],
        "rtol": options["rtol"],
        "atol": options["atol"],
        "period": info["period"],
        "solver_steps": info["steps"],
        "rejected_steps": info["rejected"],
        "s_per_step_min": t.min_s / info["steps"],
        "bead_steps_per_s": n * info["steps"] / t.median_s,
        **t.record(),
    }
    records.append(rec)
    log(rec)
    return records


THREADS = ("single", "configured", "default")
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "XLA_FLAGS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")


def mode_environment(mode):
    """The environment of a child process that measures threading mode `mode` (see the module docstring)."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    if mode == "single":
        env.update(OPENBLAS_NUM_THREADS="1", XLA_FLAGS="--xla_cpu_multi_thread_eigen=false")
    return env


def run_child(mode, levels, repeats):
    """Measure `levels` in threading mode `mode` in this process; returns the records."""
    if mode == "configured":
        jf.configure_cpu()
    env = _timing.environment()
    env["threads"] = mode
    env["openblas_num_threads"] = os.environ.get("OPENBLAS_NUM_THREADS", "")
    print(
        f"[{mode}] {env['device_kind']} ({env['platform']}), jax {env['jax_version']}, float64, "
        f"{env['nproc']} CPU(s), load {env['loadavg_1m_at_start']:.2f}, XLA_FLAGS={env['xla_flags']!r}, "
        f"OPENBLAS_NUM_THREADS={env['openblas_num_threads']!r}",
        flush=True,
    )

    def log(rec):
        extra = ""
        if rec["path"] == "rotation":
            extra = (
                f"  {rec['solver_steps']} steps ({rec['rejected_steps']} rejected), "
                f"{_timing.format_seconds(rec['s_per_step_min'])}/step, γ̇T = {rec['period']:.4f}"
            )
        print(
            f"  [{mode}] {rec['level']:>10} {rec['path']:<13} compile {rec['compile_s']:.1f} s  median "
            f"{_timing.format_seconds(rec['median_s'])}  min {_timing.format_seconds(rec['min_s'])}{extra}",
            flush=True,
        )

    records = []
    for level in levels:
        records += run_level(level, repeats, env, log)
    return records


def summary_rows(records, modes):
    """One row per (level, path): each mode's min and median (best over rounds) and its ratio to `single`."""
    rows = []
    keys = dict.fromkeys((r["level"], r["path"]) for r in records)
    for level, path in keys:
        best = {}
        for m in modes:
            mine = [r for r in records if (r["level"], r["path"], r["threads"]) == (level, path, m)]
            if mine:
                best[m] = (min(r["min_s"] for r in mine), min(r["median_s"] for r in mine))
        row = {"level": level, "path": path}
        for m, (lo, med) in best.items():
            row[m] = f"{_timing.format_seconds(lo)} / {_timing.format_seconds(med)}"
            if m != "single" and "single" in best:
                row[m + "_ratio"] = f"{lo / best['single'][0]:.2f}× / {med / best['single'][1]:.2f}×"
        rows.append(row)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="FTS only; threading modes single and configured")
    p.add_argument("--levels", nargs="+", choices=LEVELS)
    p.add_argument("--threads", nargs="+", choices=THREADS, help="threading modes (default: all; --quick: two)")
    p.add_argument("--rounds", type=int, default=1, help="times each mode is measured, modes alternating")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--output", type=Path, default=RESULTS)
    p.add_argument("--no-write", action="store_true")
    p.add_argument("--child", choices=THREADS, help=argparse.SUPPRESS)  # internal: measure one mode here
    p.add_argument("--child-records", type=Path, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    levels = args.levels or (["fts"] if args.quick else list(LEVELS))
    if args.child:
        records = run_child(args.child, levels, args.repeats)
        for rec in records:
            rec["quick"] = bool(args.quick)
        args.child_records.write_text(json.dumps(records))
        return 0
    modes = args.threads or (["single", "configured"] if args.quick else list(THREADS))
    t0 = time.perf_counter()
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        for rnd in range(args.rounds):
            for mode in modes:
                out = Path(tmp) / f"{mode}_{rnd}.json"
                cmd = [sys.executable, __file__, "--child", mode, "--child-records", str(out)]
                cmd += ["--levels", *levels, "--repeats", str(args.repeats)] + (["--quick"] if args.quick else [])
                done = subprocess.run(cmd, env=mode_environment(mode), check=False)
                if done.returncode != 0:
                    print(f"bench_scene: the {mode} run failed (exit {done.returncode})", file=sys.stderr)
                    return done.returncode
                records += json.loads(out.read_text())
    total = time.perf_counter() - t0
    print()
    print("min / median per threading mode, and the ratio to `single` (min / median):")
    columns = [("level", "level"), ("path", "what")]
    for m in modes:
        columns.append((m, m))
        if m != "single" and "single" in modes:
            columns.append((m + "_ratio", f"{m} ÷ single"))
    print(_timing.format_table(summary_rows(records, modes), columns))
    loads = [r["loadavg_1m_at_start"] for r in records if r.get("loadavg_1m_at_start") is not None]
    print(
        f"total wall time {total:.1f} s; 1-min load average at the children's starts {min(loads):.2f}–"
        f"{max(loads):.2f}, at the end {os.getloadavg()[0]:.2f}"
    )
    if not args.no_write:
        _timing.append_jsonl(args.output, records)
        print(f"appended {len(records)} records to {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
