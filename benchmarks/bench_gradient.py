"""Benchmark: the cost of a gradient through `simulate` with each adjoint, against the forward solve.

For a helical fiber in simple shear (the fit tests' scene, larger: beads of radius 1 (length), shear rate 1
(1/time), stiffnesses k_s in force/length, k_b and k_t in force·length), it times

* ``forward``: the fit's loss (`jf.apps.FitObjective.loss_value`: a positions loss over every saved state,
  dimensionless) — one solve;
* ``gradient/<adjoint>``: `jax.value_and_grad` of that loss with respect to the log-stiffnesses
  (k_s, k_b, k_t) with each adjoint of `jf.integrate.ADJOINTS` (`recursive_checkpoint`, the default,
  `direct`, `backsolve`),

with compilation timed apart (`jax.jit(fn).lower(*args).compile()`), one warm-up and ≥ 5 timed repeats (median
and min, wall seconds), and reports the ratio gradient/forward (target ≤ 5× for the default adjoint) and the memory
XLA plans for each compiled program (`compiled.memory_analysis()`: temporary buffers in bytes, i.e. the peak working
memory beyond arguments and outputs — on CPU this is the figure that grows with stored checkpoints or steps).

Before timing, the gradients of the three adjoints are checked against central finite differences of the
forward loss (relative 1e-4: backsolve integrates a continuous adjoint with its own tolerance).

Usage::

    python benchmarks/bench_gradient.py                 # N = 10, FT and FTS, 10 time units (minutes)
    python benchmarks/bench_gradient.py --quick         # N = 5, free drain, 2 time units, default adjoint only
                                                        # (~1 min, nearly all of it compiling)
    python benchmarks/bench_gradient.py --quick --adjoints recursive_checkpoint direct backsolve

Results are printed and appended as JSON lines to ``benchmarks/results/bench_gradient.jsonl``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time
from pathlib import Path

import jax

# A benchmark script, not the library: it may choose the global precision. All figures are float64.
jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _timing  # noqa: E402

import jaxfiber as jf  # noqa: E402

GRAD_CHECK_RTOL = 1e-4


def helix_scene(n_beads, level, duration, max_steps, **stiffness):
    """A helix (radius 1.2, pitch 5, lengths in bead radii) at 37° in simple shear, 10 saves over `duration`."""
    return jf.scene.scene_from_dict(
        {
            "fiber": {
                "n_beads": n_beads,
                "rest_shape": "helix",
                "helix_radius": 1.2,
                "helix_pitch": 5.0,
                "initial": {"direction": [0.8, 0.6, 0.0]},
                **stiffness,
            },
            "flow": {"type": "simple_shear", "rate": 1.0},
            "hydrodynamics": {"level": level},
            "time": {"duration": duration, "save_interval": duration / 10},
            "integrator": {"rtol": 1e-8, "atol": 1e-10, "max_steps": max_steps},
        }
    )


TRUE = {"stretch_stiffness": 100.0, "bend_stiffness": 10.0, "twist_stiffness": 2.0}


def problem_for(n_beads, level, duration, max_steps, adjoint):
    """The fit's objective from 30 % too stiff towards the true trajectory, its log-stiffnesses and the solver steps."""
    sol = jf.scene.build(helix_scene(n_beads, level, duration, max_steps, **TRUE)).simulate()
    target = np.asarray(sol.ys.positions)
    start = helix_scene(
        n_beads,
        level,
        duration,
        max_steps,
        stretch_stiffness=130.0,
        bend_stiffness=13.0,
        twist_stiffness=2.6,
    )
    problem = jf.apps.FitObjective.create(jf.scene.build(start), target, loss="positions", adjoint=adjoint)
    assert problem.terms == ("stretch", "bend", "twist"), problem.terms
    log_k = jnp.asarray(problem.log_stiffness(), problem.save_times.dtype)
    return problem, log_k, int(sol.num_steps)


def timed(fn, args, repeats):
    """Compile apart, read XLA's memory plan, warm up, then time `repeats` calls."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    memory = None
    if mem is not None:
        memory = {
            k: int(getattr(mem, k))
            for k in (
                "temp_size_in_bytes",
                "argument_size_in_bytes",
                "output_size_in_bytes",
                "generated_code_size_in_bytes",
            )
            if hasattr(mem, k)
        }
    out = jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return out, {
        "compile_s": compile_s,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "repeats": repeats,
        "times_s": times,
        "memory": memory,
    }


def fmt_bytes(n):
    if n is None:
        return "—"
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="N = 5, free drain, 2 time units")
    p.add_argument("--n-beads", type=int, default=10)
    p.add_argument("--levels", nargs="+", default=["ft", "fts"])
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--max-steps", type=int, default=4096)
    p.add_argument("--adjoints", nargs="+", default=None, help="default: all (--quick: recursive_checkpoint)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument(
        "--output",
        default=str(Path(__file__).resolve().parent / "results" / "bench_gradient.jsonl"),
    )
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args(argv)
    if args.quick:
        args.n_beads, args.levels, args.duration = 5, ["free_drain"], 2.0
    if args.adjoints is None:
        args.adjoints = ["recursive_checkpoint"] if args.quick else list(jf.integrate.ADJOINTS)
    env = _timing.environment()
    env["openblas_num_threads"] = os.environ.get("OPENBLAS_NUM_THREADS", "")  # see benchmarks/README.md
    records, rows = [], []
    for level in args.levels:
        base, log_k, n_steps = problem_for(args.n_beads, level, args.duration, args.max_steps, "recursive_checkpoint")
        forward_value, fwd = timed(lambda lk, pr: pr.loss_value(lk), (log_k, base), args.repeats)
        f = jax.jit(lambda lk, pr: pr.loss_value(lk))
        h = 1e-4
        fd = []
        for i in range(3):
            e = jnp.zeros(3, log_k.dtype).at[i].set(h)
            fd.append((float(f(log_k + e, base)) - float(f(log_k - e, base))) / (2 * h))
        fd = np.asarray(fd)
        common = dict(
            env,
            benchmark="bench_gradient",
            level=level,
            n_beads=args.n_beads,
            dtype="float64",
            duration=args.duration,
            n_save=int(base.save_times.shape[0]),
            solver_steps=n_steps,
            max_steps=args.max_steps,
            batch=1,
        )
        records.append(dict(common, path="forward", **fwd))
        rows.append(
            {
                "level": level,
                "what": "forward",
                "median": _timing.format_seconds(fwd["median_s"]),
                "min": _timing.format_seconds(fwd["min_s"]),
                "ratio": "1",
                "compile": f"{fwd['compile_s']:.1f} s",
                "temp": fmt_bytes((fwd["memory"] or {}).get("temp_size_in_bytes")),
            }
        )
        for adjoint in args.adjoints:
            problem = dataclasses.replace(base, adjoint=adjoint)
            (value, grad), res = timed(
                jax.value_and_grad(lambda lk, pr: pr.loss_value(lk)), (log_k, problem), args.repeats
            )
            err = float(np.max(np.abs(np.asarray(grad) - fd) / np.maximum(np.abs(fd), 1e-300)))
            if not err < GRAD_CHECK_RTOL:
                raise SystemExit(
                    f"{level}/{adjoint}: gradient differs from finite differences by {err:.2e} "
                    f"(grad {np.asarray(grad)}, fd {fd})"
                )
            ratio = res["median_s"] / fwd["median_s"]
            ratio_min = res["min_s"] / fwd["min_s"]
            records.append(
                dict(
                    common,
                    path=f"gradient/{adjoint}",
                    adjoint=adjoint,
                    ratio_median=ratio,
                    ratio_min=ratio_min,
                    check_rel_err=err,
                    **res,
                )
            )
            rows.append(
                {
                    "level": level,
                    "what": f"gradient/{adjoint}",
                    "median": _timing.format_seconds(res["median_s"]),
                    "min": _timing.format_seconds(res["min_s"]),
                    "ratio": f"{ratio:.1f} ({ratio_min:.1f})",
                    "compile": f"{res['compile_s']:.1f} s",
                    "temp": fmt_bytes((res["memory"] or {}).get("temp_size_in_bytes")),
                    "err": f"{err:.1e}",
                }
            )
        del forward_value
    print(
        f"gradient vs forward, N = {args.n_beads}, {args.duration:g} time units ({n_steps} solver steps at the "
        f"last level), float64, {env['device_kind']}"
    )
    print(
        _timing.format_table(
            rows,
            [
                ("level", "level"),
                ("what", "program"),
                ("median", "median"),
                ("min", "min"),
                ("ratio", "× forward (min)"),
                ("compile", "compile"),
                ("temp", "XLA temp"),
                ("err", "grad vs FD"),
            ],
        )
    )
    default = [r for r in records if r.get("adjoint") == "recursive_checkpoint"]
    worst = max((r["ratio_min"] for r in default), default=0.0)
    print(f"default adjoint (recursive_checkpoint): gradient/forward ≤ {worst:.1f}× (min times); target ≤ 5×")
    if not args.no_write:
        _timing.append_jsonl(Path(args.output), records)
        print(f"appended {len(records)} records to {args.output}")


if __name__ == "__main__":
    main()
