"""Benchmark: what a rotation of a stiff fiber costs, explicit (tsit5) against the stiff path (`solver="stiff"`).

The flexible study's chain (touching beads of radius a = 1, η = 1, simple shear γ̇ = 1, ν = 0.3, the perturbed
start of `jaxfiber.apps.study`), integrated over one rotation period of the rigid chain (γ̇T from `rigid_orbit`,
time units 1/γ̇; the runs last 1.3 periods so that a rotation is measured) with 52 saved states, at
E* = E/(ηγ̇) by decades. For each (N, level, E*, solver): steps,
rejected steps, wall time of the run (compile apart: the first call compiles and runs, the second is timed; the
compile time is the difference), the largest saved bond strain (t > 0), and the errors of the rotation period
and of ⟨[η]⟩ (`jaxfiber.analysis.trajectory_rheology`) against a tight run of the same path (rtol 1e-9). An
explicit run is skipped where its estimated step count (3.3/λ_max per step, `integrate._auto`) exceeds
`--explicit-budget` steps.

Usage::

    python benchmarks/bench_stiff.py                 # N = 10, 20 at free drain, FT, FTS; E* = 1e3 … 1e7 (hours)
    python benchmarks/bench_stiff.py --quick         # N = 6, free drain, E* = 1e3, 1e5, 1e7, no tight reference
    python benchmarks/bench_stiff.py --n 10 --levels free_drain --stiffness 1e3 1e4 1e5 1e6 1e7

Results are printed and appended as JSON lines to ``benchmarks/results/bench_stiff.jsonl``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import diffrax as dfx
import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import REPO_ROOT, append_jsonl, environment  # noqa: E402

from jaxfiber import analysis  # noqa: E402
from jaxfiber.apps.study._chain import flexible_model, perturbed_initial_state  # noqa: E402
from jaxfiber.apps.study._common import rigid_orbit  # noqa: E402
from jaxfiber.integrate import simulate  # noqa: E402
from jaxfiber.integrate._auto import relaxation_rate  # noqa: E402

RESULTS = REPO_ROOT / "benchmarks" / "results" / "bench_stiff.jsonl"


def _run(model, y0, ts, solver, rtol, atol):
    t0 = time.perf_counter()
    sol = simulate(model, y0, ts, solver=solver, rtol=rtol, atol=atol, max_steps=2_000_000)
    jax.block_until_ready(sol.ys)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = simulate(model, y0, ts, solver=solver, rtol=rtol, atol=atol, max_steps=2_000_000)
    jax.block_until_ready(sol.ys)
    wall = time.perf_counter() - t0
    return sol, wall, max(first - wall, 0.0)


def _observables(model, ts, sol):
    r = analysis.trajectory_rheology(model, np.asarray(ts), sol.ys)
    x = np.asarray(sol.ys.positions)
    strain = np.abs(np.linalg.norm(np.diff(x[1:], axis=-2), axis=-1) / 2 - 1).max()
    return float(r["period"]), float(r["mean_intrinsic_viscosity"]), float(strain)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="N = 6, free drain, E* = 1e3, 1e5, 1e7, no tight reference")
    p.add_argument("--n", type=int, nargs="+", default=[10, 20])
    p.add_argument("--levels", nargs="+", default=["free_drain", "ft", "fts"])
    p.add_argument("--stiffness", type=float, nargs="+", default=[1e3, 1e4, 1e5, 1e6, 1e7])
    p.add_argument("--explicit-budget", type=float, default=3e4, help="most estimated tsit5 steps to attempt")
    p.add_argument("--no-write", action="store_true", help="print only")
    a = p.parse_args(argv)
    if a.quick:
        a.n, a.levels, a.stiffness = [6], ["free_drain"], [1e3, 1e5, 1e7]
    records = []
    for n in a.n:
        for level in a.levels:
            period = rigid_orbit(n, level, n_angles=32)[0]
            ts = np.linspace(0.0, 1.3 * period, 53)
            rest, y0 = perturbed_initial_state(n)
            for e in a.stiffness:
                model, _ = flexible_model(rest, level, e)
                explicit_steps = relaxation_rate(model) * period / 3.3
                ref = None
                if not a.quick:
                    ref_sol, _, _ = _run(model, y0, ts, "stiff", 1e-9, 1e-11)
                    ref = _observables(model, ts, ref_sol)
                for solver in ("tsit5", "stiff"):
                    if solver == "tsit5" and explicit_steps > a.explicit_budget:
                        print(f"N={n:3d} {level:10s} E*={e:.0e} tsit5 skipped (~{explicit_steps:.0f} steps)")
                        continue
                    sol, wall, compile_s = _run(model, y0, ts, solver, 1e-6, 1e-8)
                    ok = bool(sol.result == dfx.RESULTS.successful)
                    obs = _observables(model, ts, sol) if ok else (np.nan,) * 3
                    rec = dict(
                        n_beads=n,
                        level=level,
                        stiffness=e,
                        solver=solver,
                        ok=ok,
                        steps=int(sol.num_steps),
                        rejected=int(sol.num_rejected_steps),
                        wall_s=wall,
                        compile_s=compile_s,
                        period=obs[0],
                        intrinsic_viscosity=obs[1],
                        max_bond_strain=obs[2],
                    )
                    if ref is not None:
                        rec["period_error"] = abs(obs[0] - ref[0]) / abs(ref[0])
                        rec["viscosity_error"] = abs(obs[1] - ref[1]) / abs(ref[1])
                    records.append(rec)
                    errs = (
                        f" period err {rec['period_error']:.1e} [η] err {rec['viscosity_error']:.1e}"
                        if ref is not None
                        else ""
                    )
                    print(
                        f"N={n:3d} {level:10s} E*={e:.0e} {solver:5s} ok={ok} steps {rec['steps']:6d} "
                        f"({rec['rejected']} rejected) run {wall:7.2f} s compile {compile_s:5.1f} s "
                        f"strain {obs[2]:.2e}{errs}",
                        flush=True,
                    )
                    if not ok:
                        raise SystemExit(f"{solver} failed at N={n} {level} E*={e:g}")
    stiff = [r for r in records if r["solver"] == "stiff"]
    for n in a.n:
        for level in a.levels:
            s = {r["stiffness"]: r["steps"] for r in stiff if r["n_beads"] == n and r["level"] == level}
            if len(s) > 1:
                lo, hi = min(s), max(s)
                print(f"N={n} {level}: stiff steps at E*={hi:.0e} / E*={lo:.0e} = {s[hi] / s[lo]:.2f}")
    if not a.no_write:
        env = environment()
        append_jsonl(RESULTS, [{**r, **env} for r in records])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
