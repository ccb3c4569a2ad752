"""How far a tiny change of the start moves a flexible chain's saved stress: the reproducibility floor of ⟨[η]⟩.

`bench_stiff.py` measures ⟨[η]⟩ against a tight reference. That comparison means something only if the reference
is itself reproducible. A strongly buckling chain may not be: shear compresses it twice a turn, the compression
amplifies bending perturbations, and two runs that start 1e-10 a apart can end with saved stresses that differ
by O(1). Then ⟨[η]⟩ over the run is fixed only to within the spread that round-off-level perturbations give it,
and no tolerance brings a run closer to its reference than that.

This script takes `bench_stiff.py`'s chain and window (the study's perturbed start, touching beads of radius
a = 1, η = 1, simple shear γ̇ = 1, ν = 0.3, 1.3 rigid periods, `--saves` saved states, the average from the
first save on). For each (N, level, E*) it integrates the start as it is and, `--members` − 1 times, with every
bead moved by at most `--eps` (a fixed pattern per member, length a), with the same solver and tolerance, and
reports:

* ⟨[η]⟩ and the period of every member; the relative sample standard deviation of ⟨[η]⟩ over the members (the
  scatter) and the largest relative difference of ⟨[η]⟩ and of the period from the unmoved run (the spread);
* the separation of the first two runs per save: the RMS distance between their bead positions (a) and the relative
  difference of the saved [η];
* its growth rate σ (γ̇ units): a least-squares fit of log(separation) over the saves where it lies between
  1e3 ε and 1e-2 a (the exponential stage), with the number of saves the fit used. σ > 0 with a spread ≫ 1e-4
  says that the ⟨[η]⟩ target of `bench_stiff.py` cannot be met or missed there.

Usage::

    python benchmarks/sensitivity.py --n 30 50 --levels ft --stiffness 1e3     # ~8 min on one core
    python benchmarks/sensitivity.py --n 100 --levels ft --stiffness 1e3 --rtol 1e-6   # ~15 min on one core
    python benchmarks/sensitivity.py --quick                                   # N = 10, free drain (CI)

Results are printed and appended as JSON lines to ``benchmarks/results/sensitivity.jsonl`` (one per case, as soon
as it is measured); with `--plot` (this run's cases) or `--plot-only` (every recorded case), the separations
against time go to ``benchmarks/results/sensitivity.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import REPO_ROOT, append_jsonl, environment  # noqa: E402

from jaxfiber import analysis  # noqa: E402
from jaxfiber.apps.study._chain import flexible_model, perturbed_initial_state  # noqa: E402
from jaxfiber.apps.study._common import rigid_orbit  # noqa: E402
from jaxfiber.integrate import simulate  # noqa: E402

RESULTS = REPO_ROOT / "benchmarks" / "results" / "sensitivity.jsonl"


def moved(y0, eps, member=1):
    """`y0` with bead positions moved by `eps` × a fixed pattern of entries in [−1, 1] (length a), one pattern per
    `member` ≥ 1; orientations unchanged. `member` 0: `y0` itself."""
    if member == 0:
        return y0
    k = jnp.arange(y0.positions.size, dtype=y0.positions.dtype)
    pattern = jnp.sin(1.7 * k + 0.9 * (member - 1)).reshape(y0.positions.shape)
    return type(y0)(positions=y0.positions + eps * pattern, orientations=y0.orientations)


def _solve(model, y0, ts, solver, rtol):
    """`(solution, wall s)`."""
    t0 = time.perf_counter()
    sol = simulate(model, y0, ts, solver=solver, rtol=rtol, atol=rtol / 100, max_steps=5_000_000)
    jax.block_until_ready(sol.ys)
    return sol, time.perf_counter() - t0


def growth_rate(ts, separation, eps, ceiling=1e-2):
    """`(σ, saves used)`: the slope of log(separation) against t over the saves where it lies in (1e3 ε, ceiling),
    or `(nan, k)` where the separation never reaches `ceiling` (no exponential stage to fit) or fewer than 3 saves
    lie in the band."""
    sel = (separation > 1e3 * eps) & (separation < ceiling)
    if separation.max() < ceiling or sel.sum() < 3:
        return float("nan"), int(sel.sum())
    return float(np.polyfit(ts[sel], np.log(separation[sel]), 1)[0]), int(sel.sum())


def case(n, level, stiffness, *, eps, rtol, saves, solver, members=3):
    """One (N, level, E*): `members` runs (the start as it is, then moved by ε, each its own pattern) and what they
    say (a record). The separation and the growth rate compare member 1 with member 0."""
    period = rigid_orbit(n, level)[0]
    ts = np.linspace(0.0, 1.3 * period, saves + 1)
    rest, y0 = perturbed_initial_state(n)
    model, _ = flexible_model(rest, level, stiffness)
    runs = []
    for member in range(members):
        sol, wall = _solve(model, moved(y0, eps, member), ts, solver, rtol)
        if not bool(np.all(np.isfinite(np.asarray(sol.ys.positions)))):
            raise RuntimeError(f"N={n} {level} E*={stiffness:g}: run {member} did not finish ({sol.result})")
        r = analysis.trajectory_rheology(model, ts, sol.ys, t_start=float(ts[1]))
        runs.append(
            dict(
                x=np.asarray(sol.ys.positions),
                eta=np.asarray(r["intrinsic_viscosity"]),
                mean=float(r["mean_intrinsic_viscosity"]),
                period=float(r["period"]),
                steps=int(sol.num_steps),
                wall=wall,
            )
        )
    b, m = runs[0], runs[1]
    separation = np.sqrt(np.mean(np.sum((b["x"] - m["x"]) ** 2, axis=-1), axis=-1))
    eta_diff = np.abs(b["eta"] - m["eta"]) / np.mean(np.abs(b["eta"][1:]))
    sigma, used = growth_rate(ts, separation, eps)
    means, periods = np.array([r["mean"] for r in runs]), np.array([r["period"] for r in runs])
    return dict(
        kind="sensitivity",
        n_beads=n,
        level=level,
        stiffness=stiffness,
        eps=eps,
        rtol=rtol,
        solver=solver,
        saves=saves,
        members=members,
        mean_intrinsic_viscosity=means.tolist(),
        period=periods.tolist(),
        # the relative sample standard deviation over the members, and the largest difference from member 0
        scatter_intrinsic_viscosity=float(np.std(means, ddof=1) / abs(means.mean())),
        spread_intrinsic_viscosity=float(np.abs(means - means[0]).max() / abs(means[0])),
        spread_period=float(np.abs(periods - periods[0]).max() / abs(periods[0])),
        growth_rate=sigma,
        growth_saves=used,
        final_separation=float(separation[-1]),
        largest_eta_difference=float(eta_diff.max()),
        steps=[r["steps"] for r in runs],
        wall_s=[r["wall"] for r in runs],
        ts=ts.tolist(),
        separation=separation.tolist(),
        eta_difference=eta_diff.tolist(),
    )


def _plot(records, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for r in records:
        label = f"N={r['n_beads']} {r['level']} E*={r['stiffness']:g} (rtol {r['rtol']:g})"
        ax.semilogy(r["ts"][1:], np.maximum(r["separation"][1:], 1e-18), label=label)
    ax.axhline(1e-2, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("time γ̇t")
    ax.set_ylabel("RMS bead separation of the two runs (a)")
    ax.set_title(f"start moved by ε = {records[0]['eps']:g} a")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="N = 10, free drain, E* = 1e3, rtol 1e-6 (CI)")
    p.add_argument("--n", type=int, nargs="+", default=[30, 50])
    p.add_argument("--levels", nargs="+", default=["ft"], choices=["free_drain", "ft", "fts"])
    p.add_argument("--stiffness", type=float, nargs="+", default=[1e3], help="E* = E/(ηγ̇)")
    p.add_argument("--eps", type=float, default=1e-10, help="largest move of a bead coordinate at the start (a)")
    p.add_argument("--rtol", type=float, default=1e-9, help="rtol of both runs (atol rtol/100)")
    p.add_argument("--members", type=int, default=3, help="runs per case: the start, then moved starts (≥ 2)")
    p.add_argument("--saves", type=int, default=260, help="saved states over the 1.3 periods (after t = 0)")
    p.add_argument("--solver", default="auto", help="a registered solver name (default: auto)")
    p.add_argument("--no-write", action="store_true", help="print only")
    p.add_argument("--plot", action="store_true", help="draw the separations of this run's cases")
    p.add_argument("--plot-only", action="store_true", help="draw the separations of every recorded case")
    a = p.parse_args(argv)
    if a.plot_only:
        lines = RESULTS.read_text().splitlines() if RESULTS.exists() else []
        records = [r for r in map(json.loads, lines) if r.get("kind") == "sensitivity"]
        if not records:
            p.error(f"no records in {RESULTS}: run a case first")
        _plot(records, RESULTS.with_suffix(".png"))
        return 0
    if a.quick:
        a.n, a.levels, a.stiffness, a.rtol = [10], ["free_drain"], [1e3], 1e-6
    if not a.eps > 0:
        p.error(f"--eps must be > 0 (a), got {a.eps}")
    if a.members < 2:
        p.error(f"--members must be at least 2 (the start and one moved start), got {a.members}")
    env = environment()
    records = []
    for level in a.levels:
        for n in a.n:
            for e in a.stiffness:
                kw = dict(eps=a.eps, rtol=a.rtol, saves=a.saves, solver=a.solver, members=a.members)
                r = case(n, level, e, **kw)
                records.append(r)
                print(
                    f"N={n:3d} {level:10s} E*={e:.0e} rtol {a.rtol:g} ε {a.eps:g}:"
                    f" ⟨[η]⟩ {', '.join(f'{v:.8g}' for v in r['mean_intrinsic_viscosity'])}"
                    f" (scatter {r['scatter_intrinsic_viscosity']:.1e}, spread {r['spread_intrinsic_viscosity']:.1e}),"
                    f" period spread {r['spread_period']:.1e}; growth σ {r['growth_rate']:.3f} γ̇ over"
                    f" {r['growth_saves']} saves, final separation {r['final_separation']:.1e} a, largest"
                    f" Δ[η] {r['largest_eta_difference']:.1e}; steps {r['steps'][0]}, {sum(r['wall_s']):.0f} s",
                    flush=True,
                )
                if not a.no_write:
                    append_jsonl(RESULTS, [{**env, **r}])
    if a.plot and records:
        _plot(records, RESULTS.with_suffix(".png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
