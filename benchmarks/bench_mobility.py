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

Two further parts (``--parts``), measured side by side in the same process:

* ``floor``: the FTS dense solve (``dense_solve`` = assembly + Cholesky of the 5N×5N stresslet block + solves)
  and its pieces (``dense_assembly``, ``cholesky``) against the floor ``cholesky_solve``: a bare Cholesky of the
  same 5N×5N block plus the two triangular solves, for N = 10 … 400; ratios of the minima in the same run;
* ``apply``: the matrix-free product at FT and FTS for N = 100 … 4000 (O(N) memory) against the dense path
  (``dense_matvec`` on a pre-assembled matrix, and ``dense_assembly`` + mat-vec) and against the independent
  NumPy oracle ``tests/reference.py`` (a pure-Python double loop; N ≤ 100), with the FLOP rate reached: flops
  per bead pair from XLA's `cost_analysis` of the vmapped pair mat-vec, times N², over the time; the machine's
  float64 peak is estimated by a timed 2048² DGEMM (``jnp.dot``) in the same run.

and ``products`` (issue 14): the matrix-free products on a straight chain at spacing 2.2a (FT N = 100, 1000, 4000;
FTS N = 100, 1000) beside the peers' recorded figures (``PEERS``: PyStokes 2.3.2 at FT, JFSD 0.2.2 at FTS) — the
former per-pair products (``ft_apply_all_pairwise``, ``fts_apply_all_pairwise``) and the matrix-product ones
(``ft_apply_all``, ``fts_apply_all``) side by side in one process, alternating A B A B over several rounds (min and
median, `os.getloadavg()` each round), with the FLOP rate against a DGEMM timed in the same process; once with
default threading and once with ``OPENBLAS_NUM_THREADS=1 XLA_FLAGS=--xla_cpu_multi_thread_eigen=false``, each in its
own subprocess (``--quick``: N = 100 in this process only).

Usage::

    python benchmarks/bench_mobility.py          # all parts (minutes, 2 cores)
    python benchmarks/bench_mobility.py --quick  # N = 10, 30 (+ floor at 10, 30; apply at 100): < 1 min
    python benchmarks/bench_mobility.py --parts floor --single-thread   # XLA and OpenBLAS on one thread

Results are printed as a table and appended as JSON lines to
``benchmarks/results/bench_mobility.jsonl``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

if "--single-thread" in sys.argv:  # must act before JAX (and NumPy's OpenBLAS) initialise
    os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false"
    os.environ["OPENBLAS_NUM_THREADS"] = "1"

import jax

# A benchmark script, not the library: it may choose the global precision. All figures are float64.
jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _timing  # noqa: E402

import jaxfiber as jf  # noqa: E402
from jaxfiber.hydro import cho_solve, ft_apply, ft_block, fts_apply, fts_block, fts_matrix, to_five
from jaxfiber.hydro._assembly import ft_apply_all, ft_apply_all_pairwise, fts_apply_all, fts_apply_all_pairwise
from jaxfiber.hydro._products import _ft_chunk, _fts_chunk, ft_chunk_size, fts_chunk_size

FULL_SIZES = (10, 30, 100, 300, 1000)
QUICK_SIZES = (10, 30)
FLOOR_SIZES = (10, 30, 100, 200, 400)
FLOOR_QUICK = (10, 30)
APPLY_SIZES = (100, 300, 1000, 2000, 4000)
APPLY_QUICK = (30,)
APPLY_DENSE_MAX_N = {"ft": 1000, "fts": 400}  # dense comparison (memory: 11N² doubles + pair blocks)
NUMPY_REFERENCE_MAX_N = 100  # the oracle's Python double loop: ~4 ms per pair block (~40 s at N = 100)
PARTS = ("solves", "floor", "apply", "products")
PRODUCT_SIZES = {"ft": (100, 1000, 4000), "fts": (100, 1000)}
PRODUCT_QUICK = {"ft": (100,), "fts": (100,)}
PRODUCT_SPACING = 2.2  # straight chain, centre-to-centre in bead radii (the issue's configuration)
PEER_SOURCE = "issue 14, measured on this 2-core machine, Dec 2026 (2 threads, minima, straight chain at 2.2a)"
PEERS = {  # (level, N) → (peer, seconds): recorded constants, not measured by this script
    ("ft", 100): ("PyStokes 2.3.2", 0.12e-3),
    ("ft", 1000): ("PyStokes 2.3.2", 15.5e-3),
    ("ft", 4000): ("PyStokes 2.3.2", 181e-3),
    ("fts", 100): ("JFSD 0.2.2", 1.04e-3),
    ("fts", 1000): ("JFSD 0.2.2", 240e-3),
}
ISSUE_JAXFIBER = {("ft", 100): 0.68e-3, ("ft", 1000): 88e-3, ("ft", 4000): 886e-3, ("fts", 100): 1.71e-3}
ISSUE_JAXFIBER[("fts", 1000)] = 166e-3  # the per-pair products as quoted in the issue (same source)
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
        [out[o * n : (o + f) * n].reshape(n, f)[:rows] for o, f in zip(offsets[:-1], fields, strict=True)],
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


def _record(env, level, path, n, t, check, **extra):
    return {
        **env,
        "benchmark": "mobility",
        "level": level,
        "path": path,
        "n_beads": n,
        "batch_size": 1,
        "dtype": "float64",
        "check_rel_err": check,
        "beads_per_s": n / t.median_s,
        **extra,
        **t.record(),
    }


def run_floor(n, repeats, env, log):
    """FTS dense solve and its pieces against a bare Cholesky + solves of the 5N×5N block (same run)."""
    x = jnp.asarray(fiber(n))
    rng = np.random.default_rng(1)
    forces = jnp.asarray(rng.normal(size=(n, 3)))
    torques = jnp.asarray(rng.normal(size=(n, 3)))
    flow = jf.simple_shear(SHEAR_RATE)
    k = 6 * n
    mss = fts_matrix(x, BEAD_RADIUS, VISCOSITY)[k:, k:]
    b = jnp.asarray(rng.normal(size=5 * n))

    def solve(x, f, t):
        return jf.solve_mobility(
            x,
            f,
            t,
            bead_radius=BEAD_RADIUS,
            viscosity=VISCOSITY,
            velocity_gradient=flow.velocity_gradient,
            hydrodynamics=jf.ForceTorqueStresslet(),
        )

    def check_solve(out):
        return _require(residual_error("fts", x, forces, torques, flow, out), TOL_CG, f"fts N={n} residual")

    def check_chol(chol):
        return _require(_rel_err(chol @ chol.T, mss), TOL_EXACT, f"N={n} cholesky")

    def check_floor(z):
        return _require(_rel_err(mss @ z, b), 1e-10, f"N={n} cholesky solve")

    cases = [
        ("dense_solve", solve, (x, forces, torques), check_solve),
        ("dense_assembly", lambda x: fts_matrix(x, BEAD_RADIUS, VISCOSITY), (x,), None),
        ("cholesky", jnp.linalg.cholesky, (mss,), check_chol),
        ("cholesky_solve", lambda a, b: cho_solve(jnp.linalg.cholesky(a), b), (mss, b), check_floor),
    ]
    timings, checks = {}, {}
    for path, fn, args, check in cases:
        holder = {}

        def _check(out, check=check, holder=holder):
            if check is not None:
                holder["err"] = check(out)

        timings[path] = _timing.bench(fn, *args, repeats=repeats, check=_check)
        checks[path] = holder.get("err")
    floor = timings["cholesky_solve"]
    m5 = 5 * n
    flops = {  # assembly: XLA's count for `fts_matrix` per pair × N²; Cholesky m³/3, two solves 2m²
        "dense_assembly": assembly_flops_per_pair() * n * n,
        "cholesky": m5**3 / 3,
        "cholesky_solve": m5**3 / 3 + 2 * m5**2,
    }
    records = []
    for path, t in timings.items():
        extra = {}
        if path in flops:
            extra = {"flops": flops[path], "gflops_per_s_min": flops[path] / t.min_s / 1e9}
        rec = _record(
            env,
            "fts",
            f"floor/{path}",
            n,
            t,
            checks[path],
            ratio_to_floor_min=t.min_s / floor.min_s,
            ratio_to_floor_median=t.median_s / floor.median_s,
            **extra,
        )
        records.append(rec)
        log(rec)
    return records


def assembly_flops_per_pair() -> float:
    """XLA's flop count of the dense 11N×11N FTS assembly (`fts_matrix`), per pair (N = 64)."""
    n = 64
    x = jnp.asarray(fiber(n))
    cost = jax.jit(lambda x: fts_matrix(x, BEAD_RADIUS, VISCOSITY)).lower(x).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost["flops"]) / n**2


def flops_per_pair(level) -> float:
    """XLA's flop count of the pair mat-vec, per pair (vmapped over 64 pairs; overlap branch included)."""
    m = 64
    d = jnp.tile(jnp.asarray([2.1, 0.3, 0.1]), (m, 1))
    vec = lambda k: jnp.ones((m, k))
    if level == "ft":
        fn = jax.vmap(lambda d, f, t: ft_apply(d, BEAD_RADIUS, VISCOSITY, f, t))
        args = (d, vec(3), vec(3))
    else:
        fn = jax.vmap(lambda d, f, t, s: fts_apply(d, BEAD_RADIUS, VISCOSITY, f, t, s))
        args = (d, vec(3), vec(3), vec(5))
    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost["flops"]) / m


def dgemm_rate(repeats, size=2048) -> tuple[float, _timing.Timing]:
    """Measured float64 matrix-product rate (flop/s) of `jnp.dot` on size² matrices: the practical peak."""
    rng = np.random.default_rng(3)
    a = jnp.asarray(rng.normal(size=(size, size)))
    bm = jnp.asarray(rng.normal(size=(size, size)))
    t = _timing.bench(jnp.dot, a, bm, repeats=repeats)
    return 2.0 * size**3 / t.min_s, t


_REFERENCE_CACHE: dict = {}


def run_apply(level, n, repeats, env, log, peak_flops, fpp):
    """Matrix-free product against the dense path and the NumPy oracle, with the FLOP rate."""
    x = jnp.asarray(fiber(n))
    rng = np.random.default_rng(1)
    v = jnp.asarray(rng.normal(size=(11 if level == "fts" else 6) * n))
    hydro_mf = hydrodynamics(level, matrix_free=True)
    hydro = hydrodynamics(level, matrix_free=False)
    records = []
    dense_ok = n <= APPLY_DENSE_MAX_N[level]
    expected, what = None, None
    if dense_ok:
        expected = hydro.matrix(x, BEAD_RADIUS, VISCOSITY) @ v
        what = "dense"
    ref_s = None
    if n <= NUMPY_REFERENCE_MAX_N:
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
        import reference

        if n not in _REFERENCE_CACHE:  # the FT mobility is the U/Ω part of the same matrix: built once per N
            t0 = time.perf_counter()
            _REFERENCE_CACHE[n] = reference.grand_mobility(np.asarray(x), BEAD_RADIUS, VISCOSITY)
            _REFERENCE_CACHE[n, "s"] = time.perf_counter() - t0
        m_ref = _REFERENCE_CACHE[n]
        if level == "ft":
            m_ref = m_ref[: 6 * n, : 6 * n]
        t0 = time.perf_counter()
        y_ref = m_ref @ np.asarray(v)
        ref_s = _REFERENCE_CACHE[n, "s"] + (time.perf_counter() - t0)
        expected, what = y_ref, "numpy reference"

    def check(out):
        if expected is not None:
            return _require(_rel_err(out, expected), TOL_EXACT, f"{level} N={n} apply vs {what}")
        rows = 8
        partial = partial_dense_product(level, x, v, rows)
        got = per_bead_view(level, n, out, rows)
        return _require(_rel_err(got, partial), TOL_EXACT, f"{level} N={n} apply vs dense rows")

    holder = {}
    t_mf = _timing.bench(
        lambda x, v: hydro_mf.apply(x, v, BEAD_RADIUS, VISCOSITY),
        x,
        v,
        repeats=repeats,
        check=lambda out: holder.__setitem__("err", check(out)),
    )
    flops = fpp * n * n
    rate = flops / t_mf.min_s
    rec = _record(
        env,
        level,
        "apply/matrix_free",
        n,
        t_mf,
        holder.get("err"),
        flops_per_pair=fpp,
        flops=flops,
        gflops_per_s_min=rate / 1e9,
        fraction_of_dgemm_peak=rate / peak_flops,
        checked_against=what or "dense pair-block rows",
    )
    records.append(rec)
    log(rec)
    if dense_ok:
        mat = hydro.matrix(x, BEAD_RADIUS, VISCOSITY)
        for path, fn, args in (
            ("apply/dense_matvec", lambda m, v: m @ v, (mat, v)),
            ("apply/dense_assembly_matvec", lambda x, v: hydro.matrix(x, BEAD_RADIUS, VISCOSITY) @ v, (x, v)),
        ):
            h = {}
            t = _timing.bench(
                fn,
                *args,
                repeats=repeats,
                check=lambda out, h=h: h.__setitem__("err", _rel_err(out, t_mf.output)),
            )
            _require(h["err"], TOL_EXACT, f"{level} N={n} {path} vs matrix-free")
            rec = _record(env, level, path, n, t, h["err"], ratio_to_matrix_free_min=t.min_s / t_mf.min_s)
            records.append(rec)
            log(rec)
    if ref_s is not None:
        t = _timing.Timing(0.0, ref_s, ref_s, [ref_s], None)
        rec = _record(
            env,
            level,
            "apply/numpy_reference",
            n,
            t,
            holder.get("err"),
            ratio_to_matrix_free_min=ref_s / t_mf.min_s,
            note="tests/reference.py: assemble the grand mobility by a Python double loop, then M @ v (1 run)",
        )
        records.append(rec)
        log(rec)
    return records


def alternate(fns: dict, args, rounds: int, repeats: int):
    """Compile each of `fns`, warm up, then `rounds` × (each fn `repeats` times, in turn): A B A B in one process.

    Returns the warm-up outputs, all times per fn and the 1-min load average at the start of every round."""
    compiled = {k: jax.jit(f).lower(*args).compile() for k, f in fns.items()}
    outputs = {k: jax.block_until_ready(c(*args)) for k, c in compiled.items()}
    times, loads = {k: [] for k in fns}, []
    for _ in range(rounds):
        loads.append(os.getloadavg()[0])
        for k, c in compiled.items():
            for _ in range(repeats):
                t0 = time.perf_counter()
                jax.block_until_ready(c(*args))
                times[k].append(time.perf_counter() - t0)
    return outputs, times, loads


def new_flops(level, n) -> float:
    """XLA's flop count of the matrix-product mat-vec (FT or FTS): one chunk's program × the number of chunks."""
    m = min(ft_chunk_size(n) if level == "ft" else fts_chunk_size(n), n)
    y, s = jnp.zeros((m, 3)), jnp.asarray(straight_chain(n))
    if level == "ft":
        fn = lambda y, s, f, t: _ft_chunk(y, s, f, t, BEAD_RADIUS, VISCOSITY)
        args = (y, s, s, s)
    else:
        fn = lambda y, s, f, t, s5: _fts_chunk(y, s, f, t, s5, BEAD_RADIUS, VISCOSITY)
        args = (y, s, s, s, jnp.zeros((n, 5)))
    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost["flops"]) * -(-n // m)


def straight_chain(n: int) -> np.ndarray:
    x = np.zeros((n, 3))
    x[:, 0] = PRODUCT_SPACING * BEAD_RADIUS * (np.arange(n) - (n - 1) / 2)
    return x


def run_products(level, n, rounds, repeats, env, log, peak_flops, fpp):
    """Former per-pair vs matrix-product mat-vec (FT and FTS), alternating, beside the peer's recorded figure."""
    x = jnp.asarray(straight_chain(n))
    rng = np.random.default_rng(1)
    f, t, s5 = (jnp.asarray(rng.normal(size=(n, k))) for k in (3, 3, 5))
    if level == "ft":
        fns = {
            "pairwise": lambda x, f, t: ft_apply_all_pairwise(x, f, t, BEAD_RADIUS, VISCOSITY, None),
            "matrix_products": lambda x, f, t: ft_apply_all(x, f, t, BEAD_RADIUS, VISCOSITY, None),
        }
        args = (x, f, t)
    else:
        fns = {
            "pairwise": lambda x, f, t, s: fts_apply_all_pairwise(x, f, t, s, BEAD_RADIUS, VISCOSITY, None),
            "matrix_products": lambda x, f, t, s: fts_apply_all(x, f, t, s, BEAD_RADIUS, VISCOSITY, None),
        }
        args = (x, f, t, s5)
    outputs, times, loads = alternate(fns, args, rounds, repeats)
    got, want = (
        np.concatenate([np.asarray(o).reshape(-1) for o in outputs[k]]) for k in ("matrix_products", "pairwise")
    )
    err = _require(_rel_err(got, want), TOL_EXACT, f"{level} N={n} matrix products vs per-pair")
    peer, peer_s = PEERS[(level, n)]
    records = []
    for path, ts in times.items():
        tm = _timing.Timing(0.0, float(np.median(ts)), min(ts), ts, None)
        flops = fpp * n * n  # the per-pair kernel's count: the same product, so a like-for-like "effective" rate
        extra = {}
        if path == "matrix_products":
            executed = new_flops(level, n)
            extra = {"flops_executed": executed, "gflops_per_s_executed_min": executed / tm.min_s / 1e9}
            extra["ratio_old_over_new_min"] = min(times["pairwise"]) / tm.min_s
            extra["ratio_old_over_new_median"] = float(np.median(times["pairwise"]) / tm.median_s)
        rec = _record(
            env,
            level,
            f"products/{path}",
            n,
            tm,
            err,
            rounds=rounds,
            loadavg_1m_per_round=loads,
            peer=peer,
            peer_min_s=peer_s,
            peer_source=PEER_SOURCE,
            ratio_to_peer_min=tm.min_s / peer_s,
            issue_jaxfiber_min_s=ISSUE_JAXFIBER[(level, n)],
            flops_effective=flops,
            gflops_per_s_effective_min=flops / tm.min_s / 1e9,
            fraction_of_dgemm_effective=flops / tm.min_s / peak_flops,
            **extra,
        )
        if "gflops_per_s_executed_min" in extra:
            rec["fraction_of_dgemm_executed"] = extra["gflops_per_s_executed_min"] * 1e9 / peak_flops
        records.append(rec)
        log(rec)
    return records


def products_in_subprocesses(args) -> list[dict]:
    """The products part once per threading mode, each in a fresh interpreter (the flags act at JAX start)."""
    import subprocess
    import tempfile

    records = []
    for single in (False, True):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "products.jsonl"
            cmd = [sys.executable, __file__, "--parts", "products", "--products-here", "--output", str(out)]
            cmd += ["--repeats", str(args.repeats), "--rounds", str(args.rounds), "--levels", *args.levels]
            cmd += ["--single-thread"] if single else []
            subprocess.run(cmd, check=True)
            records += [json.loads(line) for line in out.read_text().splitlines() if line.strip()]
    return records


def print_products(records):
    rows = []
    fmt = _timing.format_seconds
    for r in records:
        if not r["path"].startswith("products/"):
            continue
        single = "single" if r["xla_flags"] else "default"
        ratio = r.get("ratio_old_over_new_min")
        rows.append(
            {
                "threads": single,
                "level": r["level"],
                "n": r["n_beads"],
                "path": r["path"].split("/", 1)[1],
                "t": f"{fmt(r['min_s'])} ({fmt(r['median_s'])})",
                "peer": f"{r['peer']} {fmt(r['peer_min_s'])}",
                "vs": f"{r['ratio_to_peer_min']:.2f}",
                "old": "—" if ratio is None else f"{ratio:.1f}×",
                "eff": f"{100 * r['fraction_of_dgemm_effective']:.0f} %",
                "exe": "—"
                if "fraction_of_dgemm_executed" not in r
                else f"{100 * r['fraction_of_dgemm_executed']:.0f} %",
                "load": "/".join(f"{v:.1f}" for v in r["loadavg_1m_per_round"]),
            }
        )
    if rows:
        print("\nmatrix-free products beside the peers (min (median) over rounds × repeats, A B alternating):")
        cols = [("threads", "threads"), ("level", "level"), ("n", "N"), ("path", "product"), ("t", "time")]
        cols += [("peer", "peer (recorded)"), ("vs", "time/peer"), ("old", "per-pair/new")]
        cols += [("eff", "of DGEMM (effective)"), ("exe", "of DGEMM (executed)"), ("load", "load per round")]
        print(_timing.format_table(rows, cols))


def print_summaries(records):
    """Side-by-side tables of the floor and apply parts (minima; medians in brackets)."""
    fmt = _timing.format_seconds
    by = {(r["path"], r["level"], r["n_beads"]): r for r in records}
    floor_n = sorted({r["n_beads"] for r in records if r["path"].startswith("floor/")})
    if floor_n:
        rows = []
        for n in floor_n:
            g = lambda p, n=n: by[(f"floor/{p}", "fts", n)]
            fl = g("cholesky_solve")
            rows.append(
                {
                    "n": n,
                    "solve": f"{fmt(g('dense_solve')['min_s'])} ({fmt(g('dense_solve')['median_s'])})",
                    "asm": f"{fmt(g('dense_assembly')['min_s'])} ({fmt(g('dense_assembly')['median_s'])})",
                    "chol": f"{fmt(g('cholesky')['min_s'])}",
                    "floor": f"{fmt(fl['min_s'])} ({fmt(fl['median_s'])})",
                    "r_solve": f"{g('dense_solve')['ratio_to_floor_min']:.1f}",
                    "r_asm": f"{g('dense_assembly')['ratio_to_floor_min']:.1f}",
                    "r_med": f"{g('dense_solve')['ratio_to_floor_median']:.1f}",
                    "gf_asm": f"{g('dense_assembly')['gflops_per_s_min']:.2f}",
                    "gf_floor": f"{fl['gflops_per_s_min']:.2f}",
                }
            )
        print("\nFTS dense solve against the floor (Cholesky + 2 triangular solves of the 5N×5N block), min (median):")
        print(
            _timing.format_table(
                rows,
                [
                    ("n", "N"),
                    ("solve", "dense solve"),
                    ("asm", "assembly"),
                    ("chol", "cholesky"),
                    ("floor", "floor"),
                    ("r_solve", "solve/floor"),
                    ("r_asm", "assembly/floor"),
                    ("r_med", "solve/floor (medians)"),
                    ("gf_asm", "assembly GFLOP/s"),
                    ("gf_floor", "floor GFLOP/s"),
                ],
            )
        )
    apply_keys = sorted({(r["level"], r["n_beads"]) for r in records if r["path"] == "apply/matrix_free"})
    if apply_keys:
        rows = []
        for level, n in apply_keys:
            mf = by[("apply/matrix_free", level, n)]
            dm = by.get(("apply/dense_matvec", level, n))
            da = by.get(("apply/dense_assembly_matvec", level, n))
            nr = by.get(("apply/numpy_reference", level, n))
            rows.append(
                {
                    "level": level,
                    "n": n,
                    "mf": f"{fmt(mf['min_s'])} ({fmt(mf['median_s'])})",
                    "gf": f"{mf['gflops_per_s_min']:.2f}",
                    "pk": f"{100 * mf['fraction_of_dgemm_peak']:.1f} %",
                    "dm": "—" if dm is None else fmt(dm["min_s"]),
                    "da": "—" if da is None else f"{fmt(da['min_s'])} ({da['ratio_to_matrix_free_min']:.1f}×)",
                    "nr": "—" if nr is None else f"{fmt(nr['min_s'])} ({nr['ratio_to_matrix_free_min']:.0f}×)",
                }
            )
        print("\nmatrix-free apply, min (median); GFLOP/s from XLA's flops per pair × N²:")
        print(
            _timing.format_table(
                rows,
                [
                    ("level", "level"),
                    ("n", "N"),
                    ("mf", "matrix-free"),
                    ("gf", "GFLOP/s"),
                    ("pk", "of DGEMM"),
                    ("dm", "dense mat-vec"),
                    ("da", "assembly + mat-vec"),
                    ("nr", "NumPy oracle"),
                ],
            )
        )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smallest sizes of every part (< 1 min)")
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    parser.add_argument(
        "--single-thread",
        action="store_true",
        help="XLA_FLAGS single-threaded Eigen / intra-op and OPENBLAS_NUM_THREADS=1 (set before JAX starts)",
    )
    parser.add_argument("--sizes", type=int, nargs="+", help="bead counts (overrides the default sweep)")
    parser.add_argument("--levels", nargs="+", choices=LEVELS, default=list(LEVELS))
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats per case (≥ 5 recommended)")
    parser.add_argument("--output", type=Path, default=RESULTS, help="JSON-lines file to append to")
    parser.add_argument("--no-write", action="store_true", help="print only, write no JSON lines")
    parser.add_argument("--rounds", type=int, default=3, help="products part: A B rounds (each × --repeats)")
    parser.add_argument(
        "--products-here", action="store_true", help="products part in this process only (no subprocesses)"
    )
    args = parser.parse_args(argv)
    sizes = tuple(args.sizes) if args.sizes else (QUICK_SIZES if args.quick else FULL_SIZES)

    env = _timing.environment()
    env["quick"] = bool(args.quick)
    env["jaxfiber_file"] = jf.__file__
    env["openblas_num_threads"] = os.environ.get("OPENBLAS_NUM_THREADS", "")
    print(
        f"bench_mobility: device {env['device_kind']} ({env['platform']}), "
        f"jax {env['jax_version']}, float64, {env['nproc']} CPU(s) {env['cpu_model']}, "
        f"load {env['loadavg_1m_at_start']}, git {env['git_sha'][:10]}"
        f"{' (dirty)' if env['git_dirty'] else ''}, XLA_FLAGS={env['xla_flags']!r}, "
        f"OPENBLAS_NUM_THREADS={env['openblas_num_threads']!r}"
    )
    skipped = []
    for level in args.levels if "solves" in args.parts else ():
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
            f"  {rec['level']:>10}  N={rec['n_beads']:<5} {rec['path']:<27} compile "
            f"{rows[-1]['compile']:>9}  median {rows[-1]['median']:>9}  min {rows[-1]['min']:>9}  "
            f"check {rows[-1]['check']}",
            flush=True,
        )

    t0 = time.perf_counter()
    if "solves" in args.parts:
        for n in sizes:
            for level in args.levels:
                records += run_level(level, n, args.repeats, env, log)
    floor_sizes = tuple(args.sizes) if args.sizes else (FLOOR_QUICK if args.quick else FLOOR_SIZES)
    if "floor" in args.parts:
        for n in floor_sizes:
            records += run_floor(n, args.repeats, env, log)
    apply_sizes = tuple(args.sizes) if args.sizes else (APPLY_QUICK if args.quick else APPLY_SIZES)
    apply_levels = [lv for lv in args.levels if lv != "free_drain"]
    if "apply" in args.parts and apply_levels:
        peak, t_gemm = dgemm_rate(args.repeats, 1024 if args.quick else 2048)
        env["dgemm_gflops_per_s"] = peak / 1e9
        print(f"  DGEMM (jnp.dot, float64): {peak / 1e9:.1f} GFLOP/s (min of {args.repeats}) — the practical peak")
        fpp = {lv: flops_per_pair(lv) for lv in apply_levels}
        for n in apply_sizes:
            for level in apply_levels:
                records += run_apply(level, n, args.repeats, env, log, peak, fpp[level])
    if "products" in args.parts and apply_levels:
        if args.products_here or args.quick:
            peak, t_gemm = dgemm_rate(args.repeats, 1024 if args.quick else 2048)
            env["dgemm_gflops_per_s"] = peak / 1e9
            fpp = {lv: flops_per_pair(lv) for lv in apply_levels}
            sizes_p = PRODUCT_QUICK if args.quick else PRODUCT_SIZES
            for level in apply_levels:
                for n in sizes_p[level]:
                    records += run_products(
                        level, n, 2 if args.quick else args.rounds, args.repeats, env, log, peak, fpp[level]
                    )
        else:
            child = products_in_subprocesses(args)
            records += child
            for rec in child:
                log(rec)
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
    print_summaries(records)
    print_products(records)
    print(f"total wall time {total:.1f} s; 1-min load average at end {os.getloadavg()[0]:.2f}")
    if not args.no_write:
        _timing.append_jsonl(args.output, records)
        print(f"appended {len(records)} records to {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
