"""Benchmark: XLA-native factorisations (jnp/lax loops) against jaxfiber's LAPACK path, per size and batch.

The question it answers (issue 14): below which size would a Cholesky / LU written in XLA ops — which batches
natively under `vmap` and issues no LAPACK call (so no thread pool and no batched-LAPACK deadlock) — beat the
library's LAPACK calls, which under `vmap` on CPU loop over the members (`jaxfiber.hydro._linalg`)? The native
kernels live here, not in the library, because on the measured CPU they never won (benchmarks/README.md,
bench_sweep section). Both variants are right-looking loops (`lax.fori_loop` over columns, a masked rank-1 update
of the whole matrix each step; LU with partial pivoting) checked against the library to 1e-9 before timing.

For each n and batch B ∈ {1, 64}: ``chol`` (factor), ``chol+solve`` (factor and two triangular solves, one
right-hand side), ``lu+solve``; compiled apart, alternating native / LAPACK, minimum and median in µs per call.

Usage::

    python benchmarks/bench_factor.py                 # n = 6 … 200
    python benchmarks/bench_factor.py --quick         # n = 6, 12, 36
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
from jax import lax  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _timing  # noqa: E402

from jaxfiber.hydro import _linalg as la  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "bench_factor.jsonl"


def native_cholesky(a):
    """Lower Cholesky factor, right-looking: column j scaled, then the rank-1 update of the trailing matrix."""
    n = a.shape[-1]
    idx = jnp.arange(n)

    def step(j, m):
        col = lax.dynamic_index_in_dim(m, j, axis=1, keepdims=False)
        d = jnp.sqrt(lax.dynamic_index_in_dim(col, j, keepdims=False))
        below = jnp.where(idx > j, col / d, 0)
        m = m - below[:, None] * below[None, :]
        return lax.dynamic_update_index_in_dim(m, jnp.where(idx == j, d, below), j, axis=1)

    return jnp.tril(lax.fori_loop(0, n, step, a))


def native_triangular_solve(t, b, lower=True, unit=False):
    """`t z = b` (`b` `(n,)`) by column-oriented substitution; `t` lower or upper triangular."""
    n = t.shape[-1]
    idx = jnp.arange(n)

    def step(s, z):
        j = s if lower else n - 1 - s
        col = lax.dynamic_index_in_dim(t, j, axis=1, keepdims=False)
        zj = lax.dynamic_index_in_dim(z, j, keepdims=False)
        if not unit:
            zj = zj / lax.dynamic_index_in_dim(col, j, keepdims=False)
        rest = (idx > j) if lower else (idx < j)
        return lax.dynamic_update_index_in_dim(z - jnp.where(rest, col, 0) * zj, zj, j, axis=0)

    return lax.fori_loop(0, n, step, b)


def native_lu_factor(a):
    """`(lu, pivots)` as `jax.scipy.linalg.lu_factor` gives them: partial pivoting, right-looking."""
    n = a.shape[-1]
    idx = jnp.arange(n)

    def step(j, carry):
        m, piv = carry
        col = lax.dynamic_index_in_dim(m, j, axis=1, keepdims=False)
        p = jnp.argmax(jnp.where(idx >= j, jnp.abs(col), -1)).astype(piv.dtype)
        rj = lax.dynamic_index_in_dim(m, j, axis=0, keepdims=False)
        rp = lax.dynamic_index_in_dim(m, p, axis=0, keepdims=False)
        m = lax.dynamic_update_index_in_dim(lax.dynamic_update_index_in_dim(m, rj, p, axis=0), rp, j, axis=0)
        piv = lax.dynamic_update_index_in_dim(piv, p, j, axis=0)
        col = lax.dynamic_index_in_dim(m, j, axis=1, keepdims=False)
        lower = jnp.where(idx > j, col / lax.dynamic_index_in_dim(rp, j, keepdims=False), 0)
        m = m - lower[:, None] * jnp.where(idx > j, rp, 0)[None, :]
        return lax.dynamic_update_index_in_dim(m, jnp.where(idx > j, lower, col), j, axis=1), piv

    return lax.fori_loop(0, n, step, (a, jnp.zeros(n, jnp.int32)))


def native_lu_solve(lu, piv, b):
    perm = lax.linalg.lu_pivots_to_permutation(piv, lu.shape[0])
    return native_triangular_solve(lu, native_triangular_solve(lu, b[perm], unit=True), lower=False)


def native_spd_solve(a, b):
    lower = native_cholesky(a)
    return native_triangular_solve(lower.T, native_triangular_solve(lower, b), lower=False)


OPS = {
    "chol": (lambda a, b: native_cholesky(a), lambda a, b: la.cholesky(a)),
    "chol+solve": (native_spd_solve, la.spd_solve),
    "lu+solve": (lambda a, b: native_lu_solve(*native_lu_factor(a), b), lambda a, b: la.lu_solve(la.lu_factor(a), b)),
}


def times(fn, args, reps):
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        out.append(time.perf_counter() - t0)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="n = 6, 12, 36")
    p.add_argument("--sizes", type=int, nargs="+", default=[6, 12, 24, 36, 48, 72, 100, 150, 200])
    p.add_argument("--rounds", type=int, default=3, help="alternations native / LAPACK")
    p.add_argument("--output", type=Path, default=RESULTS)
    p.add_argument("--no-write", action="store_true")
    args = p.parse_args(argv)
    sizes = [6, 12, 36] if args.quick else args.sizes
    env = _timing.environment()
    env["openblas_num_threads"] = os.environ.get("OPENBLAS_NUM_THREADS", "")
    print(
        f"bench_factor: load {env['loadavg_1m_at_start']:.2f}, XLA_FLAGS={env['xla_flags']!r}, "
        f"OPENBLAS_NUM_THREADS={env['openblas_num_threads']!r}; µs per call, min (median), native vs LAPACK"
    )
    rng = np.random.default_rng(0)
    records, rows = [], []
    for n in sizes:
        for batch in (1, 64):
            m = rng.normal(size=(batch, n, n))
            a, b = m @ np.swapaxes(m, 1, 2) + n * np.eye(n), rng.normal(size=(batch, n))
            if batch == 1:
                a, b = a[0], b[0]
            row = {"n": n, "batch": batch}
            for name, (native, lapack) in OPS.items():
                wrap = (lambda f: f) if batch == 1 else jax.vmap
                cn = jax.jit(wrap(native)).lower(a, b).compile()
                cl = jax.jit(wrap(lapack)).lower(a, b).compile()
                np.testing.assert_allclose(cn(a, b), cl(a, b), rtol=1e-9, atol=1e-12)  # check before timing
                tn, tl = [], []
                reps = 20 if n * batch < 2000 else 5
                for _ in range(args.rounds):
                    tn += times(cn, (a, b), reps)
                    tl += times(cl, (a, b), reps)
                rec = dict(
                    env,
                    benchmark="bench_factor",
                    op=name,
                    n=n,
                    batch=batch,
                    dtype="float64",
                    native_min_s=min(tn),
                    native_median_s=statistics.median(tn),
                    lapack_min_s=min(tl),
                    lapack_median_s=statistics.median(tl),
                )
                records.append(rec)
                row[name] = " / ".join(f"{min(t) * 1e6:.0f} ({statistics.median(t) * 1e6:.0f})" for t in (tn, tl))
            rows.append(row)
            print(f"  n = {n:4d}, B = {batch:3d}: " + "; ".join(f"{k} {row[k]}" for k in OPS), flush=True)
    print(_timing.format_table(rows, [("n", "n"), ("batch", "B")] + [(k, f"{k} native / LAPACK µs") for k in OPS]))
    print(f"1-min load average at the end {os.getloadavg()[0]:.2f}")
    if not args.no_write:
        _timing.append_jsonl(args.output, records)
        print(f"appended {len(records)} records to {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
