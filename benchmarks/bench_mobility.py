"""Benchmark: hydrodynamic mobility solves and mat-vecs at the three levels (free drain, FT, FTS).

For each bead count N and level it times, in float64 on the default JAX device:

* ``dense_assembly`` (ft, fts): the dense 6N×6N / 11N×11N mobility matrix alone;
* ``dense_solve`` (all): `solve_mobility` on the dense path — assembly plus, at FTS, the Cholesky
  factorisation of the 5N×5N stresslet block and the triangular solves (at FT a dense mat-vec; at
  free drain the diagonal drag, no matrix at all);
* ``matrix_free_apply`` (all): one matrix-free product of the mobility with a generalized-force
  vector (O(N) memory);
* ``matrix_free_solve`` (ft, fts): `solve_mobility` with ``matrix_free=True`` (at FTS a
  conjugate-gradient solve for the stresslets, rtol = atol = 1e-12).

Before anything is timed every result is checked: each solve against the residual of the mobility
equations (evaluated with the matrix-free product), dense against matrix-free solves, and the
matrix-free product against the dense matrix (or, where the dense matrix is skipped, against 8 rows
built from the dense pair blocks). Compilation is timed apart; one warm-up; ≥ 5 timed repeats;
median and minimum are reported.

Usage::

    python benchmarks/bench_mobility.py          # N = 10, 30, 100, 300, 1000 (minutes, 2 cores)
    python benchmarks/bench_mobility.py --quick  # N = 10, 30 only (~20 s, mostly compiling)

Results are printed as a table and appended as JSON lines to
``benchmarks/results/bench_mobility.jsonl``.
"""

from __future__ import annotations

import argparse
import os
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
from jaxfiber._hydro import to_five  # noqa: E402
from jaxfiber._hydro._pair import ft_block, fts_block  # noqa: E402

FULL_SIZES = (10, 30, 100, 300, 1000)
QUICK_SIZES = (10, 30)
LEVELS = ("free_drain", "ft", "fts")
# Dense limits on a 2-core CPU: the FTS matrix at N = 1000 is 11000² doubles (0.97 GB) plus
# pair-block intermediates of several GB, and its assembly + Cholesky take tens of seconds per call.
DENSE_MAX_N = {"free_drain": 10**9, "ft": 1000, "fts": 300}
BEAD_RADIUS = 1.0
VISCOSITY = 1.0
SHEAR_RATE = 1.0
RESULTS = Path(__file__).resolve().parent / "results" / "bench_mobility.jsonl"

# Tolerances of the pre-timing checks (relative to the largest entry of the compared quantity).
TOL_EXACT = 1e-12  # same arithmetic, different evaluation order
TOL_CG = 1e-8  # conjugate-gradient solve (rtol = atol = 1e-12) against a direct solve / residual


def fiber(n: int, seed: int = 0) -> np.ndarray:
    """Persistent random-walk bead chain, bond length 2a (touching beads, occasional overlaps)."""
    rng = np.random.default_rng(seed)
    direction = np.array([1.0, 0.0, 0.0])
    bonds = np.zeros((n, 3))
    for i in range(1, n):
        direction = direction + 0.4 * rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        bonds[i] = 2.0 * BEAD_RADIUS * direction
    x = np.cumsum(bonds, axis=0)
    return x - x.mean(axis=0)


def hydrodynamics(level: str, matrix_free: bool):
    if level == "free_drain":
        return jf.FreeDrain()
    cls = jf.ForceTorque if level == "ft" else jf.ForceTorqueStresslet
    return cls(matrix_free=matrix_free)


def _rel_err(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


class CheckFailed(RuntimeError):
    pass


def _require(err: float, tol: float, what: str) -> float:
    if not np.isfinite(err) or err > tol:
        raise CheckFailed(f"{what}: relative error {err:.3e} exceeds {tol:.1e}")
    return err


def residual_error(level, x, forces, torques, flow, result) -> float:
    """Max relative residual of the mobility equations for a solve result (matrix-free product)."""
    n = x.shape[0]
    hydro = hydrodynamics(level, matrix_free=True)
    rel_u = result.velocities - flow.velocity(x)
    rel_w = result.angular_velocities - flow.angular_velocity
    parts = [forces.reshape(-1), torques.reshape(-1)]
    if level == "fts":
        parts.append(to_five(-result.stresslets).reshape(-1))  # S (on the fluid) = −S^H
    applied = hydro.apply(x, jnp.concatenate(parts), BEAD_RADIUS, VISCOSITY)
    err = _rel_err(applied[: 6 * n], jnp.concatenate([rel_u.reshape(-1), rel_w.reshape(-1)]))
    if level == "fts":
        minus_e = -jnp.tile(to_five(flow.strain_rate), n)  # rigid beads: strain rows equal −e∞
        err = max(err, _rel_err(applied[6 * n :], minus_e))
    return err


def partial_dense_product(level, x, v, rows: int = 8):
    """The first `rows` beads of M·v from the dense pair blocks (per-bead layout), for large N."""
    n = x.shape[0]
    if level == "free_drain":
        return None
    fields = (3, 3) if level == "ft" else (3, 3, 5)
    block = ft_block if level == "ft" else fts_block
    offsets = np.cumsum((0,) + fields)
    per_bead = jnp.concatenate(
        [v[o * n : (o + f) * n].reshape(n, f) for o, f in zip(offsets[:-1], fields, strict=True)],
        axis=1,
    )
    targets = x[:rows]
    blocks = jax.vmap(lambda xt: jax.vmap(lambda xs: block(xt - xs, BEAD_RADIUS, VISCOSITY))(x))(
        targets
    )  # (rows, N, k, k)
    return jnp.einsum("tsij,sj->ti", blocks, per_bead)


def per_bead_view(level, n, out, rows):
    fields = (3, 3) if level in ("ft", "free_drain") else (3, 3, 5)
    offsets = np.cumsum((0,) + fields)
    return jnp.concatenate(
        [
            out[o * n : (o + f) * n].reshape(n, f)[:rows]
            for o, f in zip(offsets[:-1], fields, strict=True)
        ],
        axis=1,
    )


def run_level(level, n, repeats, env, log):
    records = []
    x = jnp.asarray(fiber(n))
    rng = np.random.default_rng(1)
    forces = jnp.asarray(rng.normal(size=(n, 3)))
    torques = jnp.asarray(rng.normal(size=(n, 3)))
    flow = jf.simple_shear(SHEAR_RATE)
    grad_u = flow.velocity_gradient
    n_gen = (11 if level == "fts" else 6) * n
    v = jnp.asarray(rng.normal(size=n_gen))
    dense_ok = n <= DENSE_MAX_N[level]

    def solve_fn(hydro):
        return lambda x, f, t: jf.solve_mobility(
            x,
            f,
            t,
            bead_radius=BEAD_RADIUS,
            viscosity=VISCOSITY,
            velocity_gradient=grad_u,
            hydrodynamics=hydro,
        )

    def solve_check(out):
        err = residual_error(level, x, forces, torques, flow, out)
        return _require(err, TOL_EXACT if level != "fts" else TOL_CG, f"{level} N={n} residual")

    timings = {}
    checks = {}

    def timed(path, fn, *args, check=None):
        holder = {}

        def _check(out):
            if check is not None:
                holder["err"] = check(out)

        t = _timing.bench(fn, *args, repeats=repeats, check=_check)
        timings[path] = t
        checks[path] = holder.get("err")
        rec = {
            **env,
            "benchmark": "mobility",
            "level": level,
            "path": path,
            "n_beads": n,
            "batch_size": 1,
            "dtype": str(x.dtype),
            "check_rel_err": checks[path],
            "beads_per_s": n / t.median_s,
            **t.record(),
        }
        records.append(rec)
        log(rec)
        return t

    if dense_ok and level != "free_drain":
        hydro = hydrodynamics(level, matrix_free=False)
        mat = timed("dense_assembly", lambda x: hydro.matrix(x, BEAD_RADIUS, VISCOSITY), x)
        dense_mv = mat.output @ v
    else:
        dense_mv = None
    if dense_ok:
        timed(
            "dense_solve",
            solve_fn(hydrodynamics(level, False)),
            x,
            forces,
            torques,
            check=solve_check,
        )
    hydro_mf = hydrodynamics(level, matrix_free=True)

    def apply_check(out):
        if dense_mv is not None:
            return _require(_rel_err(out, dense_mv), TOL_EXACT, f"{level} N={n} apply vs dense")
        if level == "free_drain":
            diag = hydro_mf.matrix(x[:1], BEAD_RADIUS, VISCOSITY).diagonal()
            expected = jnp.concatenate([jnp.full(3 * n, diag[0]), jnp.full(3 * n, diag[3])]) * v
            return _require(_rel_err(out, expected), TOL_EXACT, f"{level} N={n} apply vs drag")
        rows = 8
        partial = partial_dense_product(level, x, v, rows)
        got = per_bead_view(level, n, out, rows)
        return _require(_rel_err(got, partial), TOL_EXACT, f"{level} N={n} apply vs dense rows")

    timed(
        "matrix_free_apply",
        lambda x, v: hydro_mf.apply(x, v, BEAD_RADIUS, VISCOSITY),
        x,
        v,
        check=apply_check,
    )
    if level != "free_drain":

        def mf_solve_check(out):
            err = solve_check(out)
            if "dense_solve" in timings:
                ref = timings["dense_solve"].output
                for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(ref), strict=True):
                    err = max(err, _require(_rel_err(a, b), TOL_CG, f"{level} N={n} mf vs dense"))
            return err

        timed("matrix_free_solve", solve_fn(hydro_mf), x, forces, torques, check=mf_solve_check)
    return records


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="N = 10, 30 only (~20 s, compiling)")
    parser.add_argument(
        "--sizes", type=int, nargs="+", help="bead counts (overrides the default sweep)"
    )
    parser.add_argument("--levels", nargs="+", choices=LEVELS, default=list(LEVELS))
    parser.add_argument(
        "--repeats", type=int, default=5, help="timed repeats per case (≥ 5 recommended)"
    )
    parser.add_argument("--output", type=Path, default=RESULTS, help="JSON-lines file to append to")
    parser.add_argument("--no-write", action="store_true", help="print only, write no JSON lines")
    args = parser.parse_args(argv)
    sizes = tuple(args.sizes) if args.sizes else (QUICK_SIZES if args.quick else FULL_SIZES)

    env = _timing.environment()
    env["quick"] = bool(args.quick)
    env["jaxfiber_file"] = jf.__file__
    print(
        f"bench_mobility: device {env['device_kind']} ({env['platform']}), "
        f"jax {env['jax_version']}, float64, {env['nproc']} CPU(s) {env['cpu_model']}, "
        f"load {env['loadavg_1m_at_start']}, git {env['git_sha'][:10]}"
        f"{' (dirty)' if env['git_dirty'] else ''}"
    )
    skipped = []
    for level in args.levels:
        big = [n for n in sizes if n > DENSE_MAX_N[level]]
        if big:
            skipped.append(
                f"dense {level} skipped for N = {', '.join(map(str, big))} "
                f"(> {DENSE_MAX_N[level]}: memory/time unreasonable on this CPU); "
                "matrix-free paths still run"
            )
    for line in skipped:
        print("note:", line)

    rows, records = [], []

    def log(rec):
        rows.append(
            {
                "level": rec["level"],
                "n": rec["n_beads"],
                "path": rec["path"],
                "compile": _timing.format_seconds(rec["compile_s"]),
                "median": _timing.format_seconds(rec["median_s"]),
                "min": _timing.format_seconds(rec["min_s"]),
                "beads/s": f"{rec['beads_per_s']:.3g}",
                "check": "—" if rec["check_rel_err"] is None else f"{rec['check_rel_err']:.1e}",
            }
        )
        print(
            f"  {rec['level']:>10}  N={rec['n_beads']:<5} {rec['path']:<18} compile "
            f"{rows[-1]['compile']:>9}  median {rows[-1]['median']:>9}  min {rows[-1]['min']:>9}  "
            f"check {rows[-1]['check']}",
            flush=True,
        )

    t0 = time.perf_counter()
    for n in sizes:
        for level in args.levels:
            records += run_level(level, n, args.repeats, env, log)
    total = time.perf_counter() - t0
    columns = [
        ("level", "level"),
        ("n", "N"),
        ("path", "path"),
        ("compile", "compile"),
        ("median", "median"),
        ("min", "min"),
        ("beads/s", "beads/s (median)"),
        ("check", "check rel err"),
    ]
    print()
    print(_timing.format_table(rows, columns))
    for line in skipped:
        print("note:", line)
    print(f"total wall time {total:.1f} s; 1-min load average at end {os.getloadavg()[0]:.2f}")
    if not args.no_write:
        _timing.append_jsonl(args.output, records)
        print(f"appended {len(records)} records to {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
