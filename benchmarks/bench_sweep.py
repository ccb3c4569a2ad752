"""Benchmark: sweep throughput — B fibers in one vmapped program vs a Python loop of single runs.

Members differ only in the initial orientation (`fiber.initial.angle` spread over [0, π)), so they take similar
numbers of solver steps. For each batch size B it times

* ``vmap``: the sweep engine's batched program (`jf.apps.solve_batch` of a `jf.apps.ProblemBatch`) on B members
  at once, compiled apart (`solve_batch.lower(batch).compile()`), one warm-up, ≥ 5 timed repeats;
* ``loop``: a Python loop of B single runs (`Problem.simulate()`) that reuse one compilation (compiled and warmed
  up before timing), ≥ 3 timed repeats of the whole loop;

and reports fiber-steps per second: the sum over members of each member's own accepted + rejected solver steps,
divided by the wall time (under vmap the batch runs until its slowest member is done; members that finished
early are masked, so their extra iterations are not counted). Before timing, every vmapped member is checked
against its single run (relative 1e-10).

Beside it, the ceiling of what batching can buy on this device: one vector-field evaluation of every member at its
initial state, in one compiled program, either under ``jax.vmap`` (batched) or in a ``lax.map`` (one member after
the other, unbatched, no Python dispatch); their ratio (``vf map÷vmap``) bounds the sweep's speed-up over a loop
once the loop's per-call overhead is gone (~85 % of a tsit5 step is its six vector-field evaluations here).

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

import math  # noqa: E402

import equinox as eqx  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _timing  # noqa: E402

import jaxfiber as jf  # noqa: E402

CHECK_RTOL, CHECK_ATOL = 1e-10, 1e-12


def base_scene(n_beads, level, duration):
    return jf.scene.scene_from_dict(
        {
            "fiber": {"n_beads": n_beads, "youngs_modulus": 300.0},
            "flow": {"type": "simple_shear", "rate": 1.0},
            "hydrodynamics": {"level": level},
            "time": {"duration": duration, "save_interval": duration / 10},
        }
    )


def member_problems(scene, angles):
    """The members' `Problem`s: `scene` with the fiber axis at each angle (rad) from e_x in the x-y plane."""
    return [
        jf.scene.build(scene.replace(**{"fiber.initial.direction": (math.cos(a), math.sin(a), 0.0)}))
        for a in map(float, angles)
    ]


def vector_field_per_member(batch, repeats):
    """Seconds per member of one vector-field evaluation of every member: `(under vmap, in a lax.map)`, min."""
    dynamic, static = eqx.partition(batch.models, eqx.is_array)

    def one(dyn, y):
        return eqx.combine(dyn, static).vector_field(0.0, y)

    b = jax.tree.leaves(batch.y0)[0].shape[0]
    t_vmap = _timing.bench(jax.vmap(one), dynamic, batch.y0, repeats=repeats)
    t_map = _timing.bench(lambda d, y: jax.lax.map(lambda dy: one(*dy), (d, y)), dynamic, batch.y0, repeats=repeats)
    np.testing.assert_allclose(t_vmap.output.positions, t_map.output.positions, rtol=1e-12, atol=1e-14)
    return t_vmap.min_s / b, t_map.min_s / b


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
    env["configure_cpu"] = jf.configure_cpu()["skipped"] or "one BLAS thread"  # what a notebook does
    scene = base_scene(args.n_beads, args.level, args.duration)
    records, rows = [], []
    single = None
    for b in args.batches:
        angles = np.linspace(0.0, np.pi, b, endpoint=False) + 0.1
        problems = member_problems(scene, angles)
        batch = jf.apps.ProblemBatch.stack(problems)
        t0 = time.perf_counter()
        compiled = jf.apps.solve_batch.lower(batch).compile()
        compile_s = time.perf_counter() - t0
        sol = jax.block_until_ready(compiled(batch))
        steps = int(np.sum(np.asarray(sol.num_steps)))
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(batch))
            times.append(time.perf_counter() - t0)
        # loop of single runs, one compilation reused
        if single is None:
            t0 = time.perf_counter()
            jax.block_until_ready(problems[0].simulate())
            single = time.perf_counter() - t0
        singles = [jax.block_until_ready(p.simulate()) for p in problems]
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
            for p in problems:
                jax.block_until_ready(p.simulate())
            loop_times.append(time.perf_counter() - t0)
        vm, lm = statistics.median(times), statistics.median(loop_times)
        vf_vmap, vf_map = vector_field_per_member(batch, max(args.repeats, 20))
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
            vf_vmap_per_member_s=vf_vmap,
            vf_map_per_member_s=vf_map,
            vf_ceiling=vf_map / vf_vmap,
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
                "vf": f"{_timing.format_seconds(vf_vmap)} / {_timing.format_seconds(vf_map)}",
                "ceiling": f"{vf_map / vf_vmap:.1f}×",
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
                ("vf", "vf per member vmap / map"),
                ("ceiling", "vf map÷vmap"),
            ],
        )
    )
    if not args.no_write:
        _timing.append_jsonl(Path(args.output), records)
        print(f"appended {len(records)} records to {args.output}")


if __name__ == "__main__":
    main()
