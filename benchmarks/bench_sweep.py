"""Benchmark: sweep throughput — B fibers in one vmapped program vs a Python loop of single runs.

Members differ only in the initial orientation (`fiber.initial.angle` spread over [0, π)), so they take similar
numbers of solver steps. For each batch size B it times

* ``vmap``: the sweep's batched program (`jaxfiber._sweep._run_batch`) on B members at once, compiled apart
  (`jax.jit(fn).lower(*args).compile()`), one warm-up, ≥ 5 timed repeats;
* ``loop``: a Python loop of B single `simulate` calls that reuse one compilation (compiled and warmed up before
  timing), ≥ 3 timed repeats of the whole loop;

and reports fiber-steps per second: the sum over members of each member's own accepted + rejected solver steps,
divided by the wall time (under vmap the batch runs until its slowest member is done; members that finished
early are masked, so their extra iterations are not counted). Before timing, every vmapped member is checked
against its single run (relative 1e-10).

Usage::

    python benchmarks/bench_sweep.py            # B = 1, 4, 16, 64, 256; N = 6, FT, 5 time units
    python benchmarks/bench_sweep.py --quick    # B = 1, 4; 1 time unit

Results are printed and appended as JSON lines to ``benchmarks/results/bench_sweep.jsonl``.
"""

from __future__ import annotations

import argparse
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
from jaxfiber.apps import _sweep  # noqa: E402
from jaxfiber.scene._scene import scene_from_dict

CHECK_RTOL, CHECK_ATOL = 1e-10, 1e-12


def base_scene(n_beads, level, duration):
    return scene_from_dict(
        {
            "fiber": {"n_beads": n_beads, "youngs_modulus": 300.0},
            "flow": {"type": "simple_shear", "rate": 1.0},
            "hydrodynamics": {"level": level},
            "time": {"duration": duration, "save_interval": duration / 10},
        }
    )


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="B = 1, 4 and 1 time unit")
    p.add_argument("--batches", type=int, nargs="+", default=[1, 4, 16, 64, 256])
    p.add_argument("--n-beads", type=int, default=6)
    p.add_argument("--level", default="ft")
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--loop-repeats", type=int, default=3)
    p.add_argument("--output", default=str(Path(__file__).resolve().parent / "results" / "bench_sweep.jsonl"))
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args(argv)
    if args.quick:
        args.batches, args.duration = [1, 4], 1.0
    env = _timing.environment()
    env["openblas_num_threads"] = os.environ.get("OPENBLAS_NUM_THREADS", "")  # see benchmarks/README.md
    scene = base_scene(args.n_beads, args.level, args.duration)
    records, rows = [], []
    single = None
    for b in args.batches:
        angles = list(np.linspace(0.0, np.pi, b, endpoint=False) + 0.1)
        keys, members, _ = _sweep.expand_vary({"fiber.initial.angle": angles})
        scenes = _sweep.member_scenes(scene, keys, members)
        built = [_sweep._build_member(s) for s in scenes]
        _, static, _, save_times, options = built[0]
        dynamic = _sweep._stack([m[0] for m in built])
        y0 = _sweep._stack([m[2] for m in built])
        ts = jnp.asarray(save_times)
        fn = lambda d, y, ts=ts, st=static, op=options: _sweep._run_batch(d, st, y, ts, op)  # noqa: E731
        t0 = time.perf_counter()
        compiled = jax.jit(fn).lower(dynamic, y0).compile()
        compile_s = time.perf_counter() - t0
        sol = jax.block_until_ready(compiled(dynamic, y0))
        steps = int(np.sum(np.asarray(sol.num_steps)))
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(dynamic, y0))
            times.append(time.perf_counter() - t0)
        # loop of single runs, one compilation reused
        kw = dict(options)
        if single is None:
            t0 = time.perf_counter()
            m0 = jax.tree.map(lambda a: a[0], dynamic)
            jax.block_until_ready(jf.simulate(_combine(m0, static), jax.tree.map(lambda a: a[0], y0), save_times, **kw))
            single = time.perf_counter() - t0
        models = [_combine(jax.tree.map(lambda a, i=i: a[i], dynamic), static) for i in range(b)]
        states = [jax.tree.map(lambda a, i=i: a[i], y0) for i in range(b)]
        singles = [
            jax.block_until_ready(jf.simulate(m, y, save_times, **kw)) for m, y in zip(models, states, strict=True)
        ]
        for i, s in enumerate(singles):  # check before reporting a speed
            np.testing.assert_allclose(
                np.asarray(sol.ys.positions)[i],
                np.asarray(s.ys.positions),
                rtol=CHECK_RTOL,
                atol=CHECK_ATOL,
            )
        loop_steps = sum(int(s.num_steps) for s in singles)
        loop_times = []
        for _ in range(args.loop_repeats):
            t0 = time.perf_counter()
            for m, y in zip(models, states, strict=True):
                jax.block_until_ready(jf.simulate(m, y, save_times, **kw))
            loop_times.append(time.perf_counter() - t0)
        vm, lm = statistics.median(times), statistics.median(loop_times)
        rec = dict(
            env,
            benchmark="bench_sweep",
            level=args.level,
            n_beads=args.n_beads,
            dtype="float64",
            batch=b,
            duration=args.duration,
            solver_steps=steps,
            compile_s=compile_s,
            median_s=vm,
            min_s=min(times),
            times_s=times,
            fiber_steps_per_s=steps / vm,
            fiber_steps_per_s_best=steps / min(times),
            loop_median_s=lm,
            loop_min_s=min(loop_times),
            loop_times_s=loop_times,
            loop_fiber_steps_per_s=loop_steps / lm,
            speedup=lm / vm,
            single_compile_s=single,
        )
        records.append(rec)
        rows.append(
            {
                "b": b,
                "steps": steps,
                "compile": f"{compile_s:.1f} s",
                "vmap": _timing.format_seconds(vm),
                "loop": _timing.format_seconds(lm),
                "tv": f"{steps / vm:,.0f}",
                "tl": f"{loop_steps / lm:,.0f}",
                "speedup": f"{lm / vm:.1f}×",
            }
        )
    print(
        f"sweep throughput: N = {args.n_beads}, {args.level}, {args.duration:g} time units, float64, "
        f"{env['device_kind']} (nproc {env['nproc']}); single-run compile {single:.1f} s"
    )
    print(
        _timing.format_table(
            rows,
            [
                ("b", "batch"),
                ("steps", "fiber-steps"),
                ("compile", "vmap compile"),
                ("vmap", "vmap median"),
                ("loop", "loop median"),
                ("tv", "vmap fiber-steps/s"),
                ("tl", "loop fiber-steps/s"),
                ("speedup", "speed-up"),
            ],
        )
    )
    if not args.no_write:
        _timing.append_jsonl(Path(args.output), records)
        print(f"appended {len(records)} records to {args.output}")


def _combine(dynamic, static):
    import equinox as eqx

    return eqx.combine(dynamic, static)


if __name__ == "__main__":
    main()
