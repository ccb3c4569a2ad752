"""Benchmark: the flexible fiber's right-hand side against N, at every level, beside one mobility solve (the floor).

The default scene (`jf.scene.default_scene()`: touching beads of radius 1 (length), E = 500 (force/length²),
simple shear γ̇ = 1 (1/time), straight, 0.3 rad from the flow axis) with `fiber.n_beads` = N, built with
`jf.scene.build` at each level. For every (level, N) it times

* ``vector_field``: one `model.vector_field(t, state)` at the initial state: elastic forces by `jax.grad`, the
  non-slip and held-end Jacobian as per-bead blocks, the constraint solve structured by the level (block tridiagonal
  at free drain; gathered columns and one `(m, m)` Cholesky at FT; one bordered SPD system of size 5N + m at FTS);
* ``tsit5_step``: one `diffrax.Tsit5().step` of dt = 1e-3 from that state (six new vector-field evaluations);
* ``floor``: one `jf.hydro.solve_mobility` at the same positions and level (the FT mobility formed and applied; at
  FTS its stresslet block M_ss formed and factored), with the vector field's elastic forces and torques.

The dense levels are used up to `DENSE_MAX_N` beads, the matrix-free ones (conjugate gradients, the level's
`rtol`) beyond. Before timing, every vector field at N ≤ 160 is checked against the dense formulation (the level's
effective mobility and the dense Jacobian, `AbstractHydrodynamics.solve_constrained`'s generic version) to 1e-10.
Protocol as `_timing.bench`: compiled apart, one warm-up, `--repeats` timed calls, median and min (wall seconds).

Threading: with `--threads both` (the default) the script runs itself in subprocesses, single-threaded
(``OPENBLAS_NUM_THREADS=1``, ``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false``) and ``configured`` (neither variable,
`jf.configure_cpu()` called after import, as the README and the notebooks do); `--threads all` adds ``default``
(neither variable, no call), and prints them side by side. Records go to ``benchmarks/results/bench_rhs.jsonl``.

Usage::

    python benchmarks/bench_rhs.py                 # N = 10 … 1000, three levels, single + configured (~15 min)
    python benchmarks/bench_rhs.py --quick         # N = 10, 160; vector field and floor, single-threaded (< 60 s)
    python benchmarks/bench_rhs.py --levels fts --n 40 160 400 --threads single
    python benchmarks/bench_rhs.py --threads single --memory default retained shared --rounds 2 --parts floor

Memory: each child keeps freed memory in the process (`--memory retained`, the default: `jf._cpu.retain_freed_memory`
before the first computation, as `jf.configure_cpu()` and the CLI do), also shares one malloc arena among threads
(`shared`: `shared_arena=True`, opt-in for long chains) or leaves glibc's malloc as it is (`default`); several modes
are alternated `--rounds` times and the least of each is reported.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

SINGLE = {"OPENBLAS_NUM_THREADS": "1", "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false"}
if "--child" in sys.argv and "--threads=single" in sys.argv:
    os.environ.update(SINGLE)  # before jax is imported

import jax

# A benchmark script, not the library: it may choose the global precision. All figures are float64.
jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _timing  # noqa: E402

import jaxfiber as jf  # noqa: E402
from jaxfiber.hydro import AbstractHydrodynamics  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "bench_rhs.jsonl"
LEVELS = ("free_drain", "ft", "fts")
NS = (10, 40, 80, 160, 400, 1000)
QUICK_NS = (10, 160)
DENSE_MAX_N = {"ft": 1000, "fts": 400}
"""Largest N at which a level runs dense (FTS at N = 1000: a 7000² Cholesky per call, ~1 GB of blocks)."""
CHECK_N, CHECK_RTOL = 160, 1e-10
STEP_MAX_VF_S = 3.0
"""The tsit5 step (six vector fields) is skipped where one vector field takes longer (matrix-free FTS at N = 1000)."""


def _level(level, n):
    if level != "free_drain" and n > DENSE_MAX_N[level]:
        return jf.hydro.as_hydrodynamics(level).__class__(matrix_free=True), "matrix_free"
    return jf.hydro.as_hydrodynamics(level), "dense"


def _finite(out):
    if not all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree.leaves(out)):
        raise SystemExit("non-finite output")


def _check_against_dense(model, y0, out):
    """The vector field against the dense formulation (generic `solve_constrained`, dense M_eff and J)."""

    class Dense(type(model.hydrodynamics)):
        solve_constrained = AbstractHydrodynamics.solve_constrained

    dense = eqx.tree_at(lambda m: m.hydrodynamics, model, Dense())
    ref = dense.vector_field(0.0, y0)
    for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(ref), strict=True):
        err = float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b)))
        if err > CHECK_RTOL:
            raise SystemExit(f"vector field differs from the dense formulation by {err:.1e} (relative)")


def run_case(level, n, repeats, parts, env, log):
    hydro, path = _level(level, n)
    scene = jf.scene.default_scene().replace(**{"hydrodynamics.level": level, "fiber.n_beads": n})
    model = eqx.tree_at(lambda m: m.hydrodynamics, jf.scene.build(scene).model, hydro)
    y0 = jf.scene.build(scene).y0
    params, static = eqx.partition(model, eqx.is_array)
    base = {**env, "benchmark": "rhs", "level": level, "n_beads": n, "path": path, "dtype": "float64"}
    records = []

    def vf(params, y):
        return eqx.combine(params, static).vector_field(0.0, y)

    def check_vf(out):
        _finite(out)
        if n <= CHECK_N and path == "dense":
            _check_against_dense(model, y0, out)

    repeats = repeats if n < 400 else max(3, repeats // 3)
    timings = {"vector_field": _timing.bench(vf, params, y0, repeats=repeats, check=check_vf)}
    if "step" in parts and timings["vector_field"].min_s > STEP_MAX_VF_S:
        print(f"  {level:>10} N={n:<5d} tsit5_step skipped: one vector field takes > {STEP_MAX_VF_S} s", flush=True)
    elif "step" in parts:
        term = dfx.ODETerm(lambda t, y, m: m.vector_field(t, y))
        solver = dfx.Tsit5()

        def step(params, y):
            m = eqx.combine(params, static)
            state = solver.init(term, 0.0, 1e-3, y, m)
            return solver.step(term, 0.0, 1e-3, y, m, state, made_jump=False)[0]

        timings["tsit5_step"] = _timing.bench(step, params, y0, repeats=repeats, check=_finite)
    if "floor" in parts:
        elastic = model.elastic_forces(y0)
        forces, torques = elastic[: 3 * n].reshape(n, 3), elastic[3 * n :].reshape(n, 3)

        def floor(x, f, t):
            return jf.hydro.solve_mobility(
                x, f, t, bead_radius=1.0, viscosity=1.0, velocity_gradient=model.flow, hydrodynamics=hydro
            )

        timings["floor"] = _timing.bench(floor, y0.positions, forces, torques, repeats=repeats, check=_finite)
    for what, t in timings.items():
        rec = {**base, "what": what, **t.record()}
        if what != "floor" and "floor" in timings:
            rec["ratio_to_floor_min"] = t.min_s / timings["floor"].min_s
        records.append(rec)
        log(rec)
    return records


def _mode(threads, memory, args):
    """The summary's column label: the threading, and the memory mode where both are compared."""
    return f"{threads}, {memory}" if len(set(args.memory)) > 1 else threads


def child(args) -> int:
    # before the first computation: the shared malloc arena applies only to threads that have not allocated yet
    mode = args.memory[0]  # a child runs one mode
    retain, shared = mode in ("retained", "shared"), mode == "shared"
    if args.threads == "configured":
        memory = jf.configure_cpu(retain_memory=retain, shared_arena=shared)["memory"]
    else:
        memory = jf._cpu.retain_freed_memory(shared_arena=shared) if retain else None
    if memory is not None and (memory["skipped"] or (shared and memory["late"])):
        print(f"  memory not retained as asked: {memory}", flush=True)
    env = _timing.environment()
    env.update(
        quick=bool(args.quick),
        threads=args.threads,
        memory=mode,
        openblas_num_threads=os.environ.get("OPENBLAS_NUM_THREADS", ""),
    )
    print(
        f"bench_rhs [{args.threads} threading, {mode} memory]: {env['device_kind']}, "
        f"jax {env['jax_version']}, float64, "
        f"{env['nproc']} CPU(s), load {env['loadavg_1m_at_start']}, XLA_FLAGS={env['xla_flags']!r}",
        flush=True,
    )

    def log(rec):
        ratio = f"  {rec['ratio_to_floor_min']:.2f}× floor" if "ratio_to_floor_min" in rec else ""
        print(
            f"  {rec['level']:>10} N={rec['n_beads']:<5d} {rec['path']:<11} {rec['what']:<12} compile "
            f"{rec['compile_s']:5.1f} s  median {_timing.format_seconds(rec['median_s']):>10}  min "
            f"{_timing.format_seconds(rec['min_s']):>10}{ratio}",
            flush=True,
        )
        print("RECORD " + json.dumps(rec), flush=True)

    records = []
    for level in args.levels:
        for n in args.n:
            records += run_case(level, n, args.repeats, args.parts, env, log)
    print(f"  load average at end {os.getloadavg()[0]:.2f}", flush=True)
    if not args.no_write:
        _timing.append_jsonl(args.output, records)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="N = 10, 160; vector field and floor; single-threaded")
    p.add_argument("--levels", nargs="+", choices=LEVELS, default=list(LEVELS))
    p.add_argument("--n", nargs="+", type=int, help=f"bead counts (default {NS})")
    p.add_argument(
        "--parts", nargs="+", choices=("step", "floor", "none"), help="besides the vector field (default both)"
    )
    p.add_argument("--repeats", type=int, default=None, help="timed calls per case (default 10, quick 5)")
    p.add_argument(
        "--threads",
        choices=("single", "configured", "default", "both", "all"),
        default=None,
        help="single: the two variables set; configured: none set, `jf.configure_cpu()` called (what the README and "
        "notebooks do); default: neither; both = single + configured; all = the three (default: both; quick: single)",
    )
    p.add_argument(
        "--memory",
        nargs="+",
        choices=("retained", "default", "shared"),
        default=["retained"],
        help="retained: freed memory kept in the process (`jf._cpu.retain_freed_memory`, what `configure_cpu()` "
        "and the CLI do; the default); shared: also one malloc arena (`shared_arena=True`); default: glibc's malloc "
        "as it is. Several: alternated, `--rounds` times",
    )
    p.add_argument("--rounds", type=int, default=1, help="alternations of the --memory modes (default 1)")
    p.add_argument("--output", type=Path, default=RESULTS)
    p.add_argument("--no-write", action="store_true")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    args.n = args.n or list(QUICK_NS if args.quick else NS)
    args.parts = args.parts if args.parts is not None else (["floor"] if args.quick else ["step", "floor"])
    args.parts = [v for v in args.parts if v != "none"]
    args.repeats = args.repeats or (5 if args.quick else 10)
    args.threads = args.threads or ("single" if args.quick else "both")
    if args.child:
        return child(args)
    t0 = time.perf_counter()
    runs = {"both": ["single", "configured"], "all": ["single", "configured", "default"]}.get(
        args.threads, [args.threads]
    )
    summary = {}
    memories = list(dict.fromkeys(args.memory))
    jobs = [(t, m) for _ in range(args.rounds) for t in runs for m in memories]
    for threads, memory in jobs:
        env = dict(os.environ)
        if threads in ("configured", "default"):
            for key in SINGLE:
                env.pop(key, None)
        cmd = [sys.executable, __file__, "--child", f"--threads={threads}", f"--memory={memory}"]
        cmd += ["--levels", *args.levels, "--n"]
        cmd += [str(n) for n in args.n] + ["--repeats", str(args.repeats), "--output", str(args.output)]
        cmd += ["--parts", *(args.parts or ["none"])] + (["--no-write"] if args.no_write else [])
        cmd += ["--quick"] if args.quick else []
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)
        for line in proc.stdout:
            if line.startswith("RECORD "):
                rec = json.loads(line[7:])
                key = (rec["level"], rec["n_beads"], rec["what"], _mode(threads, memory, args))
                if key not in summary or rec["min_s"] < summary[key]["min_s"]:  # the least over the rounds
                    summary[key] = rec
            else:
                print(line, end="", flush=True)
        if proc.wait() != 0:
            return proc.returncode
    print()
    rows = []
    for level in args.levels:
        for n in args.n:
            row = {"level": level, "n": str(n)}
            for (lv, nn, what, threads), rec in summary.items():
                if (lv, nn) == (level, n):
                    row[f"{what}/{threads}"] = _timing.format_seconds(rec["min_s"])
                    row["path"] = rec["path"]
                    if what == "vector_field" and "ratio_to_floor_min" in rec:
                        row[f"ratio/{threads}"] = f"{rec['ratio_to_floor_min']:.2f}"
            rows.append(row)
    columns = [("level", "level"), ("n", "N"), ("path", "path")]
    modes = [_mode(t, m, args) for t in runs for m in memories]
    for threads in modes:
        columns += [(f"vector_field/{threads}", f"vf ({threads})"), (f"floor/{threads}", f"floor ({threads})")]
        columns += [(f"ratio/{threads}", f"vf÷floor ({threads})")]
        if "step" in args.parts:
            columns += [(f"tsit5_step/{threads}", f"tsit5 step ({threads})")]
    print(_timing.format_table(rows, columns))
    print(
        f"minima; total wall time {time.perf_counter() - t0:.1f} s; 1-min load average at end {os.getloadavg()[0]:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
