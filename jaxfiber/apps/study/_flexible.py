r"""The flexible study: PSM chains in shear over a sweep of $E^* = E/(\eta\dot\gamma)$, at free drain and FTS.

Each (N, level) sweep is one batch of problems of one structure (the models differ only in their spring
constants), run by the batch engine (`jaxfiber.apps._batch.run_problems`): all stiffnesses as one vmapped program
(`batched=True`), or in chunks of one member reusing one compilation (`batched=False`). Explicit steps scale as
$1/E^*$ and a batched adaptive loop runs every member for as many steps as the stiffest one, so for a log-spaced
sweep the chunks of one cost about the sum, the single batch about `len(stiffnesses)` × the maximum; batching pays
off for members of similar stiffness (or on an accelerator). Each member has its own status.

Output: `flexible.csv`, `flexible_hi.csv` (free drain vs FTS), `flexible_shapes.npz`, `flexible.png`. The
Forgacs–Mason classes and their thresholds: docs/physics.md §1.5, `jaxfiber.analysis.classify_orbit`.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

from ... import analysis as rh
from ...integrate import IntegratorOptions, Problem
from .._batch import BatchRun, run_problems
from ._chain import flexible_model, perturbed_initial_state
from ._common import SAVES_PER_ROTATION, SHEAR_RATE, check_x64, effective_stiffness, read_csv, rigid_orbit, write_csv
from ._plots import plot_flexible

FLEXIBLE_SWEEP = {
    10: (100.0, 300.0, 1000.0, 3000.0),
    20: (300.0, 1000.0, 3000.0),
}
"""E* values per N of the full flexible study (free drain and FTS). Explicit time steps scale as 1/E*, so the
stiff end is what costs; rigid rotation is already reached at E* = 3000 for N = 10."""
FLEXIBLE_SWEEP_QUICK = {5: (30.0, 300.0)}
"""E* values per N of the quick flexible study."""
FLEXIBLE_LEVELS = ("free_drain", "fts")
"""Levels of hydrodynamics of the flexible study."""
MAX_STEPS = 4_000_000
"""Solver steps a flexible run may take (explicit Tsit5 at the default tolerances)."""


def _flexible_row(n, level, e, problem: Problem, run: BatchRun, i: int, seconds, rigid, batched):
    """One table row (and the most bent snapshot) of member `i` of a stiffness sweep."""
    model = problem.model
    ok = bool(run.ok[i])
    msg = run.status[i].removeprefix("failed: ")  # the solver's (or the non-finite state's) message
    ts = np.asarray(problem.save_times)
    pos = run.states["positions"][i]
    finite = np.all(np.isfinite(pos.reshape(len(ts), -1)), axis=1)
    last = int(np.nonzero(finite)[0][-1]) + 1 if finite.any() else 0
    ys = jax.tree.map(lambda a: a[:last], run.member_states(i, problem.y0))
    cls, meas = rh.classify_orbit(pos[:last], ok=ok)
    r = rh.trajectory_rheology(model, ts[:last], ys)
    window = "first_revolution"
    if r["n_periods"] < 1:  # no full revolution: average over the whole run instead (flagged)
        window = "whole_run"
        for k in ("intrinsic_viscosity", "n1", "n2"):
            r["mean_" + k] = float(rh.period_average(ts[:last], r[k], ts[0], ts[last - 1] - ts[0], 1))
    row = {
        "n_beads": n,
        "hydrodynamics": level,
        "stiffness": float(e),
        "s_eff": float(effective_stiffness(e, n)),
        "orbit_class": cls,
        "period_strain": r["period"] * SHEAR_RATE,
        "min_end_to_end": meas.get("min_straightness", np.nan),
        "intrinsic_viscosity": r["mean_intrinsic_viscosity"],
        "n1": r["mean_n1"],
        "n2": r["mean_n2"],
        "average_window": window,
        "max_bond_angle": meas.get("max_bond_angle", np.nan),
        "max_abs_turning": meas.get("max_abs_turning", np.nan),
        "max_counter_bend": meas.get("max_counter_bend", np.nan),
        "max_total_turning": meas.get("max_total_turning", np.nan),
        "u_fold": meas.get("u_fold", False),
        "rigid_period_strain": rigid[0],
        "rigid_intrinsic_viscosity": rigid[1],
        "steps": int(run.num_steps[i]),
        "status": msg,
        "batched": batched,
        "seconds": seconds,
    }
    snap = pos[int(np.argmin(rh.shape_measures(pos[:last])["straightness"]))] if last else None
    return row, snap


def run_flexible_sweep(n, level, stiffnesses, *, rotations=1.0, batched=False, verbose=True):
    """Rows (and the most bent snapshot of each run) of a stiffness sweep at one (N, level).

    Each run starts from `perturbed_initial_state(n)` and lasts 1.15 × `rotations` rigid periods, saved
    `SAVES_PER_ROTATION` times per period. `batched`: every stiffness in one vmapped program; else one member per
    compiled call (one compilation reused). Returns `(rows, snaps)`, one each per stiffness.
    """
    rigid = rigid_orbit(n, level)
    rest, y0 = perturbed_initial_state(n)
    t1 = 1.15 * rotations * rigid[0] / SHEAR_RATE
    ts = np.asarray(jnp.linspace(0.0, t1, int(SAVES_PER_ROTATION * 1.15 * rotations) + 1))
    options = IntegratorOptions(max_steps=MAX_STEPS)
    problems = [Problem(flexible_model(rest, level, float(e))[0], y0, ts, options) for e in stiffnesses]
    run = run_problems(problems, chunk_size=None if batched else 1, devices=1)
    k = run.chunk_size
    secs = [run.chunk_seconds[i // k] / k for i in range(len(problems))]  # a chunk's wall time, shared equally
    total = sum(run.chunk_seconds)
    rows, snaps = [], []
    for i, e in enumerate(stiffnesses):
        row, snap = _flexible_row(n, level, e, problems[i], run, i, secs[i], rigid, batched)
        rows.append(row)
        snaps.append(snap)
    if verbose:
        for row in rows:
            print(
                f"flexible N={n:2d} {level:10s} E*={row['stiffness']:8.1f} S_eff={row['s_eff']:.3g} "
                f"{row['orbit_class']:16s} γ̇T={row['period_strain']:8.3f} min|R|/L={row['min_end_to_end']:.3f} "
                f"⟨[η]⟩={row['intrinsic_viscosity']:7.4f} ⟨[N1]⟩={row['n1']:+.4f} steps={row['steps']}",
                flush=True,
            )
        print(
            f"  sweep N={n} {level}: {total:.1f} s ({'one vmapped program' if batched else 'loop, one compilation'})",
            flush=True,
        )
    return rows, snaps


def study_flexible(
    out_dir,
    quick: bool = False,
    *,
    sweep=None,
    levels=FLEXIBLE_LEVELS,
    rotations=1.0,
    batched=None,
    verbose=True,
):
    r"""Flexible chains in shear over a stiffness sweep at free drain and FTS ($E^*$: `jaxfiber.apps.study._chain`).

    Each run starts at φ0 = `INITIAL_ANGLE` in the shear plane with the small in-plane shape perturbation
    `PERTURBATION` and lasts 1.15 × `rotations` rigid periods (explicit Tsit5). Writes `flexible.csv` (one row
    per (N, level, E*): orbit class, period γ̇T of the first revolution, minimum end-to-end distance / contour
    length, ⟨[η]⟩, ⟨[N1]⟩, ⟨[N2]⟩ over that revolution, shape measures, cost), `flexible_hi.csv` (free drain vs
    FTS at equal N and E*) and `flexible.png`. `batched` (default: on in quick mode) runs each sweep as one
    vmapped program. Returns `(rows, hi_rows)`.
    """
    check_x64()
    os.makedirs(out_dir, exist_ok=True)
    sweep = sweep or (FLEXIBLE_SWEEP_QUICK if quick else FLEXIBLE_SWEEP)
    batched = quick if batched is None else batched
    rows, snaps = [], {}
    for n, es in sweep.items():
        for level in levels:
            r, s = run_flexible_sweep(n, level, es, rotations=rotations, batched=batched, verbose=verbose)
            rows += r
            for row, snap in zip(r, s, strict=True):
                snaps[(n, level, row["stiffness"])] = snap
            write_csv(os.path.join(out_dir, "flexible.csv"), rows)  # partial results survive an interruption
    hi = hi_table(rows)
    write_csv(os.path.join(out_dir, "flexible.csv"), rows)
    if hi:
        write_csv(os.path.join(out_dir, "flexible_hi.csv"), hi)
    np.savez(
        os.path.join(out_dir, "flexible_shapes.npz"),
        **{f"N{n}_{lvl}_E{e:g}": x for (n, lvl, e), x in snaps.items() if x is not None},
    )
    plot_flexible(rows, snaps, os.path.join(out_dir, "flexible.png"))
    return rows, hi


def replot_flexible(out_dir):
    """Re-classify `flexible.csv` with the current rules, rewrite it, `flexible_hi.csv` and `flexible.png`
    (shapes from `flexible_shapes.npz`, if present) without re-running the simulations."""
    rows = read_csv(os.path.join(out_dir, "flexible.csv"))
    for r in rows:
        meas = {
            "min_straightness": r["min_end_to_end"],
            "max_abs_turning": r["max_abs_turning"],
            "max_counter_bend": r["max_counter_bend"],
            "max_total_turning": r.get("max_total_turning", 0.0),
        }
        r["orbit_class"] = rh.classify_measures(meas, ok=r["status"] == "successful")
    snaps = {}
    path = os.path.join(out_dir, "flexible_shapes.npz")
    if os.path.exists(path):
        with np.load(path) as z:
            shapes = dict(z)
        for r in rows:
            key = f"N{r['n_beads']}_{r['hydrodynamics']}_E{r['stiffness']:g}"
            snaps[(r["n_beads"], r["hydrodynamics"], r["stiffness"])] = shapes.get(key)
    hi = hi_table(rows)
    write_csv(os.path.join(out_dir, "flexible.csv"), rows)
    if hi:
        write_csv(os.path.join(out_dir, "flexible_hi.csv"), hi)
    plot_flexible(rows, snaps, os.path.join(out_dir, "flexible.png"))
    return rows, hi


def hi_table(rows):
    """Free drain vs FTS at equal (N, E*): class change and ratios of period, ⟨[η]⟩, differences of ⟨[N1]⟩."""
    by = {(r["n_beads"], r["stiffness"], r["hydrodynamics"]): r for r in rows}
    out = []
    for (n, e, level), fd in sorted(by.items()):
        if level != "free_drain" or (n, e, "fts") not in by:
            continue
        fts = by[(n, e, "fts")]
        out.append(
            {
                "n_beads": n,
                "stiffness": e,
                "s_eff": fd["s_eff"],
                "class_free_drain": fd["orbit_class"],
                "class_fts": fts["orbit_class"],
                "class_changed": fd["orbit_class"] != fts["orbit_class"],
                "period_strain_free_drain": fd["period_strain"],
                "period_strain_fts": fts["period_strain"],
                "period_ratio_fts_over_fd": fts["period_strain"] / fd["period_strain"],
                "intrinsic_viscosity_free_drain": fd["intrinsic_viscosity"],
                "intrinsic_viscosity_fts": fts["intrinsic_viscosity"],
                "viscosity_ratio_fts_over_fd": fts["intrinsic_viscosity"] / fd["intrinsic_viscosity"],
                "n1_free_drain": fd["n1"],
                "n1_fts": fts["n1"],
                "min_end_to_end_free_drain": fd["min_end_to_end"],
                "min_end_to_end_fts": fts["min_end_to_end"],
            }
        )
    return out
