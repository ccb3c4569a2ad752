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
once and timed `--repeats` times (median and min, wall seconds). Records go to
``benchmarks/results/bench_scene.jsonl``.

Usage::

    python benchmarks/bench_scene.py            # free drain, FT, FTS (~1 min)
    python benchmarks/bench_scene.py --quick    # FTS only (~20 s, mostly compiling)
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# On a shared 2-core CPU OpenBLAS's own thread pool and XLA's multi-threaded Eigen stall the small dense
# solves (measured here at a load of ~5: one FTS vector field 22.6 ms with the default threading, the rotation
# not finished after 10 minutes). Single-threaded unless --default-threads; recorded in every record.
if "--default-threads" not in sys.argv:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="FTS only")
    p.add_argument("--levels", nargs="+", choices=LEVELS)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--default-threads", action="store_true", help="leave OpenBLAS / XLA threading as it is")
    p.add_argument("--output", type=Path, default=RESULTS)
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args(argv)
    levels = args.levels or (["fts"] if args.quick else list(LEVELS))
    env = _timing.environment()
    env["quick"] = bool(args.quick)
    env["openblas_num_threads"] = os.environ.get("OPENBLAS_NUM_THREADS", "")
    print(
        f"bench_scene: {env['device_kind']} ({env['platform']}), jax {env['jax_version']}, float64, "
        f"{env['nproc']} CPU(s), load {env['loadavg_1m_at_start']}, XLA_FLAGS={env['xla_flags']!r}, "
        f"OPENBLAS_NUM_THREADS={env['openblas_num_threads']!r}"
    )
    rows = []

    def log(rec):
        extra = ""
        if rec["path"] == "rotation":
            extra = (
                f"  {rec['solver_steps']} steps ({rec['rejected_steps']} rejected), "
                f"{_timing.format_seconds(rec['s_per_step_min'])}/step, γ̇T = {rec['period']:.4f}"
            )
        rows.append(
            {
                "level": rec["level"],
                "path": rec["path"],
                "compile": f"{rec['compile_s']:.1f} s",
                "median": _timing.format_seconds(rec["median_s"]),
                "min": _timing.format_seconds(rec["min_s"]),
                "extra": extra.strip(),
            }
        )
        print(
            f"  {rec['level']:>10} {rec['path']:<13} compile {rec['compile_s']:.1f} s  median "
            f"{_timing.format_seconds(rec['median_s'])}  min {_timing.format_seconds(rec['min_s'])}{extra}",
            flush=True,
        )

    t0 = time.perf_counter()
    records = []
    for level in levels:
        records += run_level(level, args.repeats, env, log)
    total = time.perf_counter() - t0
    print()
    print(
        _timing.format_table(
            rows,
            [
                ("level", "level"),
                ("path", "what"),
                ("compile", "compile"),
                ("median", "median"),
                ("min", "min"),
                ("extra", "rotation"),
            ],
        )
    )
    print(f"total wall time {total:.1f} s; 1-min load average at end {os.getloadavg()[0]:.2f}")
    if not args.no_write:
        _timing.append_jsonl(args.output, records)
        print(f"appended {len(records)} records to {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
