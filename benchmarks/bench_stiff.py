"""Benchmark: what a rotation of a stiff fiber costs, explicit (tsit5) against the stiff path (`solver="stiff"`).

The flexible study's chain (touching beads of radius a = 1, η = 1, simple shear γ̇ = 1, ν = 0.3, the perturbed
start of `jaxfiber.apps.study`), integrated over one rotation period of the rigid chain (γ̇T from `rigid_orbit`,
time units 1/γ̇; the runs last 1.3 periods so that a rotation is measured) with `--saves` saved states (default
260, 200 per period, so that the period average of the peaked stress is not limited by its sampling: N = 6, free
drain, E* = 1e7 is 1.4e-4 from the rigid limit with 52 saves, 1.1e-5 with 260; longer chains flip in a smaller
part of the period, and there 200 per period are too few for the rigid-limit comparison: the rigid chain's own
[η] sampled so errs by up to 1.3e-3 at N = 30 and 25 % at N = 100, benchmarks/README.md), at
E* = E/(ηγ̇) by decades. For each (N, level, E*, solver): steps,
rejected steps, wall time of the run (compile apart: before a program's first run, a zero-duration probe of
the same shapes is run twice, the compile time the difference; every run is made once), the largest saved bond
strain (t > 0), the errors of the rotation period and of ⟨[η]⟩ (`jaxfiber.analysis.trajectory_rheology`)
against a tight run of the same path (rtol 1e-9, `--reference-rtol`), and their differences from the rigid-body
limit (the straight chain's orbit, `rigid_orbit`; they fall as 1/E*). An explicit run is skipped where its
estimated step count (3.3/λ_max per step, `integrate._auto`) exceeds `--explicit-budget` steps.

Usage::

    python benchmarks/bench_stiff.py                 # N = 10, 20, 30 at free drain, FT, FTS; E* = 1e3 … 1e7 (hours)
    python benchmarks/bench_stiff.py --n 100 --levels ft --no-reference   # 14–29 min per E* ≥ 1e4 on one core
    python benchmarks/bench_stiff.py --n 100 --levels ft --stiffness 1e7 --reference-only --reference-rtol 1e-8
                                                     # 24–52 min per E* ≥ 1e5, ~2 h at 1e4, on one core; --errors joins
    python benchmarks/bench_stiff.py --n 100 --levels ft --stiffness 1e3 --reference-only --reference-rtol 1e-8 \
        --reference-solver tsit5                     # E* = 1e3: an explicit reference (37,502 steps, 19 min)
    python benchmarks/bench_stiff.py --plot-only      # the PNG from all recorded runs (several processes' records)
    python benchmarks/bench_stiff.py --quick         # N = 6, free drain, E* = 1e3, 1e5, 1e7, no tight reference
    python benchmarks/bench_stiff.py --n 10 --levels free_drain --stiffness 1e3 1e4 1e5 1e6 1e7

Results are printed and appended as JSON lines to ``benchmarks/results/bench_stiff.jsonl``, each as soon as it is
measured (an interrupted run keeps its finished records); the PNG is redrawn at the end from every record in it.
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


def _run(model, y0, ts, solver, rtol, atol, compiled: set | None = None):
    """One solve: `(solution, wall s, compile s, process CPU s)`. The first solve of a program (`compiled` lacks
    its key: the level, N, solver and tolerances, since models of one structure share one program) is preceded by
    a probe of zero duration (every save time at 0: the same shapes, so the same program) run twice; the compile
    time is the difference of the two probes, and the run itself is made once (an N = 100 rotation takes most of
    an hour, and running it twice to time the compile doubled that). Later runs of the same program: compile
    time 0. `compiled=None`: run once, untimed apart (a reference: compile included)."""
    key = (model.hydrodynamics.name, y0.positions.shape[0], solver, rtol, atol)

    def solve(times):
        t0, c0 = time.perf_counter(), time.process_time()
        sol = simulate(model, y0, times, solver=solver, rtol=rtol, atol=atol, max_steps=2_000_000)
        jax.block_until_ready(sol.ys)
        return sol, time.perf_counter() - t0, time.process_time() - c0

    compile_s = 0.0
    if compiled is not None and key not in compiled:
        compiled.add(key)
        probe = np.zeros_like(ts)
        first = solve(probe)[1]
        compile_s = max(first - solve(probe)[1], 0.0)
    sol, wall, cpu = solve(ts)
    return sol, wall, compile_s, cpu


def _observables(model, ts, sol):
    """Period, ⟨[η]⟩, the largest saved bond strain and the largest angle change between saves (rad; above 0.5
    the flip is coarsely sampled, `analysis._kinematics.COARSE_ANGLE_STEP`) of a run. The average starts at the
    first save after t = 0: the perturbed start is not on the slow manifold (its bends relax in 8πηa³/k_b ≪ a save
    interval), and its elastic stress, ∝ E*, would add 1/(2 × saves per period) of it to the average (+31 % at
    N = 6, E* = 1e7)."""
    r = analysis.trajectory_rheology(model, np.asarray(ts), sol.ys, t_start=float(ts[1]))
    x = np.asarray(sol.ys.positions)
    strain = np.abs(np.linalg.norm(np.diff(x[1:], axis=-2), axis=-1) / 2 - 1).max()
    return float(r["period"]), float(r["mean_intrinsic_viscosity"]), float(strain), float(r["max_angle_step"])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="N = 6, free drain, E* = 1e3, 1e5, 1e7, no tight reference")
    p.add_argument("--n", type=int, nargs="+", default=[10, 20, 30])
    p.add_argument("--levels", nargs="+", default=["free_drain", "ft", "fts"])
    p.add_argument("--stiffness", type=float, nargs="+", default=[1e3, 1e4, 1e5, 1e6, 1e7])
    p.add_argument("--saves", type=int, default=260, help="saved states over the 1.3 periods (after t = 0)")
    p.add_argument(
        "--solvers", nargs="+", choices=("tsit5", "stiff"), default=["tsit5", "stiff"], help="solvers to time"
    )
    p.add_argument("--explicit-budget", type=float, default=3e4, help="most estimated tsit5 steps to attempt")
    p.add_argument(
        "--reference-rtol", type=float, default=1e-9, help="rtol of the tight reference (its atol is rtol/100)"
    )
    p.add_argument(
        "--reference-solver",
        choices=("stiff", "tsit5"),
        default="stiff",
        help="solver of the tight reference (tsit5: an independent method, cheaper where E* is low, ~10³)",
    )
    p.add_argument(
        "--no-reference",
        action="store_true",
        help="skip the tight reference (then only the rigid-body limit is compared; N = 100 needs this on 2 cores)",
    )
    p.add_argument(
        "--reference-only",
        action="store_true",
        help="run only the tight references and record them (kind 'reference'), for --errors to join later",
    )
    p.add_argument(
        "--errors",
        action="store_true",
        help="print the errors of recorded runs against recorded references of the same N, level, E* and saves",
    )
    p.add_argument("--no-write", action="store_true", help="print only")
    p.add_argument("--gradient", action="store_true", help="also time a reverse-mode gradient through the stiff path")
    p.add_argument("--plot-only", action="store_true", help="redraw the PNG from every record in the JSONL file")
    a = p.parse_args(argv)
    if a.plot_only:
        _plot(_read_records(), RESULTS.with_suffix(".png"))
        return 0
    if a.errors:
        _joined_errors(_read_records())
        return 0
    if a.quick:
        a.n, a.levels, a.stiffness = [6], ["free_drain"], [1e3, 1e5, 1e7]
    records, compiled = [], set()
    # the commit and machine as the run starts; each record is appended as soon as it is measured, so that an
    # interrupted run (the N = 100 row takes hours) keeps what it has
    env = None if a.no_write else environment()
    for n in a.n:
        for level in a.levels:
            period, rigid_viscosity = rigid_orbit(n, level)[:2]
            ts = np.linspace(0.0, 1.3 * period, a.saves + 1)
            rest, y0 = perturbed_initial_state(n)
            for e in a.stiffness:
                model, _ = flexible_model(rest, level, e)
                explicit_steps = relaxation_rate(model) * period / 3.3
                ref = None
                if not (a.quick or a.no_reference):
                    ref_sol, ref_wall, _, _ = _run(
                        model, y0, ts, a.reference_solver, a.reference_rtol, a.reference_rtol / 100
                    )
                    ref = _observables(model, ts, ref_sol)
                    if a.reference_only:
                        rec = dict(
                            kind="reference",
                            n_beads=n,
                            level=level,
                            stiffness=e,
                            saves=a.saves,
                            reference_rtol=a.reference_rtol,
                            reference_solver=a.reference_solver,
                            ok=bool(ref_sol.result == dfx.RESULTS.successful),
                            steps=int(ref_sol.num_steps),
                            rejected=int(ref_sol.num_rejected_steps),
                            wall_s=ref_wall,  # one untimed-apart run: compile included
                            period=ref[0],
                            intrinsic_viscosity=ref[1],
                            max_bond_strain=ref[2],
                            max_angle_step=ref[3],
                        )
                        print(f"N={n:3d} {level:10s} E*={e:.0e} reference {rec}", flush=True)
                        if env is not None:
                            append_jsonl(RESULTS, [{**rec, **env}])
                        continue
                for solver in a.solvers:
                    if solver == "tsit5" and explicit_steps > a.explicit_budget:
                        print(f"N={n:3d} {level:10s} E*={e:.0e} tsit5 skipped (~{explicit_steps:.0f} steps)")
                        continue
                    sol, wall, compile_s, cpu = _run(model, y0, ts, solver, 1e-6, 1e-8, compiled)
                    ok = bool(sol.result == dfx.RESULTS.successful)
                    obs = _observables(model, ts, sol) if ok else (np.nan,) * 4
                    rec = dict(
                        n_beads=n,
                        level=level,
                        stiffness=e,
                        solver=solver,
                        ok=ok,
                        saves=a.saves,
                        steps=int(sol.num_steps),
                        rejected=int(sol.num_rejected_steps),
                        wall_s=wall,
                        # process CPU time of the run: single-threaded, what the wall time would be on a core to
                        # itself (a loaded core inflates the wall time, not this)
                        cpu_s=cpu,
                        compile_s=compile_s,
                        period=obs[0],
                        intrinsic_viscosity=obs[1],
                        max_bond_strain=obs[2],
                        max_angle_step=obs[3],
                    )
                    if ref is not None:
                        rec["reference_rtol"] = a.reference_rtol
                        rec["reference_solver"] = a.reference_solver
                        rec["period_error"] = abs(obs[0] - ref[0]) / abs(ref[0])
                        rec["viscosity_error"] = abs(obs[1] - ref[1]) / abs(ref[1])
                    # the rigid-body limit (quadrature over the orbit of the straight chain, `rigid_orbit`): the
                    # flexible chain's period and ⟨[η]⟩ approach it as 1/E* (README, "Stiff limit")
                    rec["rigid_period_difference"] = (obs[0] - period) / period
                    rec["rigid_viscosity_difference"] = (obs[1] - rigid_viscosity) / rigid_viscosity
                    records.append(rec)
                    if env is not None:
                        append_jsonl(RESULTS, [{**rec, **env}])
                    errs = (
                        f" period err {rec['period_error']:.1e} [η] err {rec['viscosity_error']:.1e}"
                        if ref is not None
                        else ""
                    )
                    errs += (
                        f" vs rigid: period {rec['rigid_period_difference']:+.1e} "
                        f"[η] {rec['rigid_viscosity_difference']:+.1e}"
                    )
                    print(
                        f"N={n:3d} {level:10s} E*={e:.0e} {solver:5s} ok={ok} steps {rec['steps']:6d} "
                        f"({rec['rejected']} rejected) run {wall:7.2f} s compile {compile_s:5.1f} s "
                        f"strain {obs[2]:.2e}{errs}",
                        flush=True,
                    )
                    if not ok:
                        raise SystemExit(f"{solver} failed at N={n} {level} E*={e:g}")
    _summary(records, a.n, a.levels)
    if a.gradient:
        records.append(_gradient_cost())
        if env is not None:
            append_jsonl(RESULTS, [{**records[-1], **env}])
    if env is not None:
        _plot(_read_records(), RESULTS.with_suffix(".png"))  # every session's records, the newest per point
    return 0


def _scatter_floors():
    """`{(N, level, E*, saves): (largest recorded relative ⟨[η]⟩ spread, its ε)}` from `sensitivity.py`'s records:
    how far an ε (length a) change of the start moves ⟨[η]⟩, below which an error against a reference means
    nothing."""
    import json

    path = RESULTS.with_name("sensitivity.jsonl")
    floors = {}
    for line in path.read_text().splitlines() if path.exists() else []:
        r = json.loads(line)
        key = (r["n_beads"], r["level"], r["stiffness"], r["saves"])
        floors[key] = max(floors.get(key, (0.0, 0.0)), (r["spread_intrinsic_viscosity"], r["eps"]))
    return floors


def _joined_errors(records):
    """Errors of every recorded run that has none (`--no-reference`) against the newest recorded reference of the
    same N, level, E* and saves (`--reference-only`; the same code is assumed: compare the records' `git_sha`),
    with the reproducibility floor of ⟨[η]⟩ where `sensitivity.py` measured one for the case."""
    floors = _scatter_floors()
    refs = {}
    for r in records:
        if r.get("kind") == "reference" and r.get("ok"):
            refs[(r["n_beads"], r["level"], r["stiffness"], r["saves"])] = r
    for r in records:
        key = (r["n_beads"], r["level"], r["stiffness"], r.get("saves"))
        ref = refs.get(key)
        if r.get("kind") is None and r.get("ok") and ref is not None:
            pe = abs(r["period"] - ref["period"]) / abs(ref["period"])
            ve = abs(r["intrinsic_viscosity"] - ref["intrinsic_viscosity"]) / abs(ref["intrinsic_viscosity"])
            print(
                f"N={r['n_beads']:3d} {r['level']:10s} E*={r['stiffness']:.0e} {r['solver']:5s} "
                f"({r.get('git_sha', '?')[:7]} vs {ref.get('reference_solver', 'stiff')} reference rtol "
                f"{ref['reference_rtol']:g} "
                f"{ref.get('git_sha', '?')[:7]}):"
                f" period err {pe:.1e} [η] err {ve:.1e}"
                + (f" (moving the start by {f[1]:g} a moves [η] by {f[0]:.1e})" if (f := floors.get(key)) else "")
            )


def _read_records():
    import json

    with open(RESULTS) as fh:
        return [json.loads(line) for line in fh if line.strip()]


def _summary(records, ns, levels):
    """The issue's ratios: steps and wall time of the stiff path from the softest to the stiffest E*, and from
    E* = 1e4 to 1e7; the stiff path at E* = 1e6 against tsit5 at E* = 1e3 (same N and level)."""
    by = {(r["n_beads"], r["level"], r["stiffness"], r["solver"]): r for r in records}
    for n in ns:
        for level in levels:
            s = {e: r for (n_, lv, e, sv), r in by.items() if (n_, lv, sv) == (n, level, "stiff")}
            if len(s) > 1:
                lo, hi = min(s), max(s)
                print(
                    f"N={n} {level}: stiff E*={hi:.0e} / E*={lo:.0e}: steps {s[hi]['steps'] / s[lo]['steps']:.2f}×, "
                    f"wall {s[hi]['wall_s'] / s[lo]['wall_s']:.2f}×"
                )
            if 1e4 in s and 1e7 in s:
                ratio = s[1e7]["wall_s"] / s[1e4]["wall_s"]
                print(f"N={n} {level}: stiff wall E*=1e7 / E*=1e4 = {ratio:.2f} (target ≤ 2)")
            ref = by.get((n, level, 1e3, "tsit5"))
            if ref is not None and 1e6 in s:
                print(
                    f"N={n} {level}: stiff at E*=1e6 / tsit5 at E*=1e3 = {s[1e6]['wall_s'] / ref['wall_s']:.2f} "
                    f"({s[1e6]['wall_s']:.1f} s / {ref['wall_s']:.1f} s; target ≤ 3 at N = 20 FTS)"
                )


def _gradient_cost(n=6, e=1e5):
    """Reverse-mode gradient (default checkpointed adjoint) of a trajectory loss through the stiff path against its
    forward solve: median of 3 after compilation, compile apart. Loss: the squared bead distances from the centre
    at 6 saves over 2 time units of the perturbed start (E* = `e`, free drain)."""
    import equinox as eqx
    import jax.numpy as jnp

    rest, y0 = perturbed_initial_state(n)
    model, _ = flexible_model(rest, "free_drain", e)
    ts = jnp.linspace(0.0, 2.0, 6)

    def loss(log_kb):
        m = eqx.tree_at(lambda m: m.energies[1].stiffness, model, jnp.exp(log_kb))
        p = simulate(m, y0, ts, solver="stiff", rtol=1e-8, atol=1e-10).ys.positions
        return jnp.sum((p - p.mean(axis=1, keepdims=True)) ** 2)

    x0 = jnp.log(model.energies[1].stiffness)
    out = {}
    for name, fn in (("forward", jax.jit(loss)), ("gradient", jax.jit(jax.grad(loss)))):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(x0))
        first = time.perf_counter() - t0
        walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(x0))
            walls.append(time.perf_counter() - t0)
        out[name] = (float(np.median(walls)), max(first - float(np.median(walls)), 0.0))
    ratio = out["gradient"][0] / out["forward"][0]
    print(
        f"gradient through stiff (N={n}, free drain, E*={e:.0e}, reverse mode): forward {out['forward'][0]:.2f} s, "
        f"gradient {out['gradient'][0]:.2f} s = {ratio:.2f}× (target ≤ 5); compile {out['forward'][1]:.0f} s / "
        f"{out['gradient'][1]:.0f} s"
    )
    return dict(
        kind="gradient",
        n_beads=n,
        level="free_drain",
        stiffness=e,
        solver="stiff",
        forward_s=out["forward"][0],
        gradient_s=out["gradient"][0],
        ratio=ratio,
        compile_forward_s=out["forward"][1],
        compile_gradient_s=out["gradient"][1],
    )


def _key(r):
    return r["n_beads"], r["level"], r["solver"]


def _plot(records, path):
    """Wall time per rotation against E*, one panel per level (each with its legend), a line per (N, solver). Where
    several records share a point (N, level, solver, E*: runs of several sessions), the newest is drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    newest = {}
    for r in records:  # appended in time order: a later record of the same point replaces an earlier one
        if r.get("kind") is None and r.get("ok"):  # neither a gradient nor a reference record
            newest[(*_key(r), r["stiffness"])] = r
    runs = list(newest.values())
    levels = sorted({r["level"] for r in runs}, key=["free_drain", "ft", "fts"].index)
    if not levels:
        return
    fig, axes = plt.subplots(1, len(levels), figsize=(4.2 * len(levels), 3.6), squeeze=False, sharey=True)
    for ax, level in zip(axes[0], levels, strict=True):
        for color, n in enumerate(sorted({r["n_beads"] for r in runs})):  # one colour per N in every panel
            for solver, style in (("stiff", "o-"), ("tsit5", "s--")):
                key = (n, level, solver)
                pts = sorted((r["stiffness"], r["wall_s"]) for r in runs if _key(r) == key)
                if pts:
                    ax.loglog(*zip(*pts, strict=True), style, color=f"C{color}", label=f"N={n} {solver}")
        ax.set_title(level)
        ax.set_xlabel("E* = E/(ηγ̇)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="best", framealpha=0.6)
    axes[0][0].set_ylabel("wall time per run (s, compile apart)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"wrote {path}")


if __name__ == "__main__":
    raise SystemExit(main())
