r"""The flexible study: PSM chains in shear over a sweep of $E^* = E/(\eta\dot\gamma)$ across the buckling onset,
at free drain and FTS, for N = 10, 20, 30.

**The grid.** Every $E^*$ sampled at N lies on the lattice `GRID_BASE`·N⁴·`LATTICE_RATIO`^j (j integer; the
lattice is one of fixed $S_{eff} = (\pi/64)E^*/N^4$ for every N). The first round samples every third lattice value,
`COARSE_STEPS` (ratio 1.5³ = 3.4, $S_{eff}$ = 8.6e-4 … 3.3e-2: from S turns to rigid rotation); if the onset
(`jaxfiber.apps.study._onset`: the smallest sampled $E^*$ from which every orbit is rigid, against the largest bent
one below it) is bracketed by a ratio above `ONSET_RATIO`, a second round samples the `REFINE_SIZE` = 2 lattice
values inside the bracket, which leaves a bracket of 1.5. An onset outside the samples is chased by rounds of two
further values at the coarse ratio (at most `MAX_ROUNDS` rounds). So a sweep costs six runs when the first round
brackets its onset.

**The solver.** All members of one (N, level) share one compiled program, so one solver: the one `"auto"` picks
for the stiffest member of the first round (`jaxfiber.integrate.choose_solver`): `"stiff"` for the full study (its
steps per rotation are nearly flat in E*, ~120–400), `"tsit5"` for the quick one (steps ∝ E*, cheap at small E*).

**Batching.** Each round is one batch of problems of one structure run by the batch engine
(`jaxfiber.apps._batch.run_problems`): one member per compiled call (`batched=False`, the full study's default; one
compilation per (N, level) serves every round), or the whole round as one vmapped program (`batched=True`, the quick
study's default; a round of another size compiles again). A batched adaptive loop runs every member for as many
steps as the slowest one; on the stiff path a vmapped round of four N = 10 members took more than 10 minutes against
12–18 s per member one at a time (measured, load 6–12), so the full study loops. Each member has its own status.

Output (written as the study goes): `flexible.csv` (one row per run), `flexible_onset.csv` (the onset bracket per
(N, level)), `flexible_hi.csv` (free drain vs FTS at equal N and E*), `flexible_shapes.npz`, `flexible.png`
(classes, ⟨[η]⟩, ⟨[N1]⟩ against E*, shapes) and `flexible_onset.png` (onset against N with the N⁴ scaling and the
Forgacs–Mason estimate). The Forgacs–Mason classes and their thresholds: docs/physics.md §1.5,
`jaxfiber.analysis.classify_orbit`.
"""

from __future__ import annotations

import math
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from ... import analysis as rh
from ...integrate import IntegratorOptions, Problem, choose_solver
from .._batch import BatchRun, run_problems
from ._chain import flexible_model, perturbed_initial_state
from ._common import (
    SAVES_PER_ROTATION,
    SHEAR_RATE,
    check_x64,
    effective_stiffness,
    forgacs_mason_critical_stiffness,
    read_csv,
    rigid_orbit,
    write_csv,
)
from ._onset import OnsetBracket, find_onset, onset_bracket
from ._plots import plot_flexible, plot_flexible_onset

GRID_BASE = 0.2
"""E*/N⁴ of the lattice's j = 0 value (the onset measured before at N = 10, E* ≈ 2000: S_eff ≈ 1e-2)."""
LATTICE_RATIO = 1.5
"""Ratio between neighbouring lattice values of E*."""
COARSE_STEPS = (-6, -3, 0, 3)
"""Lattice exponents j of the first round: E* = GRID_BASE·N⁴·1.5^j (N = 10: 176, 593, 2000, 6750)."""
ONSET_RATIO = 1.5
"""The bracket ratio E*_hi/E*_lo the full study narrows the onset to."""
REFINE_SIZE = 2
"""E* values per later round: the lattice values inside a coarse bracket (or the next two beyond the samples)."""
MAX_ROUNDS = 5
"""Rounds a sweep may run to bracket its onset."""
FLEXIBLE_N = (10, 20, 30)
"""Chain lengths of the full flexible study."""


def coarse_grid(n_beads):
    """The first round's E* values at N = `n_beads` (`COARSE_STEPS` of the lattice; dimensionless)."""
    return tuple(GRID_BASE * n_beads**4 * LATTICE_RATIO**j for j in COARSE_STEPS)


FLEXIBLE_SWEEP = {n: coarse_grid(n) for n in FLEXIBLE_N}
"""First-round E* values per N of the full flexible study (free drain and FTS); refinement adds the rest."""
FLEXIBLE_SWEEP_QUICK = {5: (30.0, 300.0)}
"""E* values per N of the quick flexible study (one round, no refinement)."""
FLEXIBLE_LEVELS = ("free_drain", "fts")
"""Levels of hydrodynamics of the flexible study."""
MAX_STEPS = 4_000_000
"""Solver steps a flexible run may take (explicit Tsit5 at the default tolerances needs ∝ E*)."""


def _save_times(n, level, rotations):
    rigid = rigid_orbit(n, level)
    t1 = 1.15 * rotations * rigid[0] / SHEAR_RATE
    return rigid, np.asarray(jnp.linspace(0.0, t1, int(SAVES_PER_ROTATION * 1.15 * rotations) + 1))


def sweep_solver(n, level, stiffnesses, *, rotations=1.0):
    """The solver of a sweep at (N = `n`, `level`): `"auto"`'s choice for its stiffest member (one solver per
    compiled sweep; module docstring). Returns `jaxfiber.integrate.SolverChoice`."""
    rest, _ = perturbed_initial_state(n)
    model = flexible_model(rest, level, float(max(stiffnesses)))[0]
    return choose_solver(model, float(_save_times(n, level, rotations)[1][-1]))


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
    # Averages start at the first save after t = 0: the perturbed start is off a stiff fiber's slow manifold and
    # carries an elastic stress ∝ E* at t = 0 that relaxes far inside the first save interval, yet the trapezoid
    # rule would weight it by half an interval (README "Accuracy and cost").
    t0 = float(ts[1]) if last > 2 else float(ts[0])
    r = rh.trajectory_rheology(model, ts[:last], ys, t_start=t0)
    window = "first_revolution"
    if r["n_periods"] < 1:  # no full revolution: average over the whole run instead (flagged)
        window = "whole_run"
        for k in ("intrinsic_viscosity", "n1", "n2"):
            r["mean_" + k] = rh.period_average_from(ts[:last], r[k], t0, ts[last - 1] - t0, 1)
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


def run_flexible_sweep(
    n, level, stiffnesses, *, rotations=1.0, batched=False, solver=None, verbose=True, round_index=0, clock=None
):
    """Rows (and the most bent snapshot of each run) of a stiffness sweep at one (N, level), as one call of the
    batch engine.

    Each run starts from `perturbed_initial_state(n)` and lasts 1.15 × `rotations` rigid periods, saved
    `SAVES_PER_ROTATION` times per period. `batched`: every stiffness in one vmapped program; else one member per
    compiled call (one compilation reused). `solver`: a solver name for every member (default: `sweep_solver`).
    `round_index` goes into the rows' `round` column; `clock` (a `time.time()` value) starts the elapsed time of
    the progress lines. Returns `(rows, snaps)`, one each per stiffness.
    """
    rigid, ts = _save_times(n, level, rotations)
    rest, y0 = perturbed_initial_state(n)
    solver = solver or sweep_solver(n, level, stiffnesses, rotations=rotations).solver
    options = IntegratorOptions(solver=solver, max_steps=MAX_STEPS)
    problems = [Problem(flexible_model(rest, level, float(e))[0], y0, ts, options) for e in stiffnesses]
    run = run_problems(problems, chunk_size=None if batched else 1, devices=1)
    k = run.chunk_size
    secs = [run.chunk_seconds[i // k] / k for i in range(len(problems))]  # a chunk's wall time, shared equally
    total = sum(run.chunk_seconds)
    rows, snaps = [], []
    for i, e in enumerate(stiffnesses):
        row, snap = _flexible_row(n, level, e, problems[i], run, i, secs[i], rigid, batched)
        row.update(solver=solver, round=round_index)
        rows.append(row)
        snaps.append(snap)
    if verbose:
        clock = time.time() - total if clock is None else clock
        for row in rows:
            print(
                f"flexible N={n:2d} {level:10s} E*={row['stiffness']:9.4g} S_eff={row['s_eff']:.3g} "
                f"{row['orbit_class']:16s} γ̇T={row['period_strain']:8.3f} min|R|/L={row['min_end_to_end']:.3f} "
                f"⟨[η]⟩={row['intrinsic_viscosity']:7.4f} ⟨[N1]⟩={row['n1']:+.4f} steps={row['steps']}"
                + ("" if row["status"] == "successful" else f" [{row['status']}]"),
                flush=True,
            )
        print(
            f"  round {round_index} N={n} {level}: {len(rows)} runs ({solver}, "
            f"{'one vmapped program' if batched else 'loop, one compilation'}) {total:.1f} s; "
            f"elapsed {time.time() - clock:.0f} s; load {os.getloadavg()[0]:.1f}",
            flush=True,
        )
    return rows, snaps


def onset_row(n, level, rows, bracket: OnsetBracket, *, rounds, seconds, cpu_seconds=math.nan):
    """One row of the onset table of the sweep (N = `n`, `level`) whose runs are `rows` (module docstring);
    `seconds`, `cpu_seconds`: the sweep's wall and CPU time (s, compilation included)."""
    own = [r for r in rows if (r["n_beads"], r["hydrodynamics"]) == (n, level)]
    fm = float(forgacs_mason_critical_stiffness(n))
    est = bracket.estimate
    return {
        "n_beads": n,
        "hydrodynamics": level,
        "onset_status": bracket.status,
        "onset_low": bracket.low if bracket.low is not None else math.nan,
        "class_low": bracket.low_class,
        "onset_high": bracket.high if bracket.high is not None else math.nan,
        "bracket_ratio": bracket.ratio,
        "onset": est,
        "s_eff_onset": float(effective_stiffness(est, n)),
        "onset_over_n4": est / n**4,
        "forgacs_mason": fm,
        "forgacs_mason_over_onset": fm / est,
        "solver": own[0]["solver"] if own else "",
        "n_runs": len(own),
        "rounds": rounds,
        "seconds": seconds,
        "cpu_seconds": cpu_seconds,
    }


def onset_hi_shift(onsets):
    """Per N with both levels bracketed: onset FTS / free drain, its estimate (ratio of the quoted onsets) and the
    range the brackets allow (lowest FTS / highest free drain … highest FTS / lowest free drain)."""
    by = {(o["n_beads"], o["hydrodynamics"]): o for o in onsets}
    out = []
    for n in sorted({o["n_beads"] for o in onsets}):
        fd, fts = by.get((n, "free_drain")), by.get((n, "fts"))
        if fd is None or fts is None:
            continue
        out.append(
            {
                "n_beads": n,
                "onset_free_drain": fd["onset"],
                "onset_fts": fts["onset"],
                "shift_fts_over_free_drain": fts["onset"] / fd["onset"],
                "shift_min": fts["onset_low"] / fd["onset_high"],
                "shift_max": fts["onset_high"] / fd["onset_low"],
            }
        )
    return out


def flexible_sweep_onset(
    n, level, first, *, rotations=1.0, batched=False, onset_ratio=ONSET_RATIO, verbose=True, clock=None, partial=None
):
    """One (N = `n`, `level`) sweep of the study: rounds from the E* values `first` until the onset is bracketed
    within `onset_ratio` (None: the first round only; module docstring).

    `partial`: a CSV path rewritten with the sweep's rows after every round. `clock`: a `time.time()` value the
    progress lines count from. Returns `(rows, snaps, onset)`: the runs' rows, their most bent shapes by
    (N, level, E*), and the `onset_row`."""
    t_sweep, cpu = time.time(), time.process_time()
    clock = t_sweep if clock is None else clock
    solver = sweep_solver(n, level, first, rotations=rotations)
    if verbose:
        print(f"flexible N={n} {level}: {solver.reason}", flush=True)
    rows, snaps, rounds = [], {}, []

    def run_round(es):
        r, s = run_flexible_sweep(
            n,
            level,
            es,
            rotations=rotations,
            batched=batched,
            solver=solver.solver,
            verbose=verbose,
            round_index=len(rounds),
            clock=clock,
        )
        rounds.append(r)
        rows.extend(r)
        for row, snap in zip(r, s, strict=True):
            snaps[(n, level, row["stiffness"])] = snap
        if partial is not None:
            write_csv(partial, rows)  # partial results survive an interruption
        return [row["orbit_class"] for row in r]

    bracket, n_rounds = find_onset(
        run_round,
        first,
        target=onset_ratio,
        round_size=REFINE_SIZE,
        extend=LATTICE_RATIO ** (REFINE_SIZE + 1),
        max_rounds=MAX_ROUNDS,
    )
    onset = onset_row(
        n, level, rows, bracket, rounds=n_rounds, seconds=time.time() - t_sweep, cpu_seconds=time.process_time() - cpu
    )
    if verbose:
        o = onset
        print(
            f"onset N={n} {level}: {o['onset_status']} ({o['onset_low']:.4g}, {o['onset_high']:.4g}] "
            f"ratio {o['bracket_ratio']:.3g}, E*_c ≈ {o['onset']:.4g} (S_eff {o['s_eff_onset']:.3g}; "
            f"Forgacs–Mason / onset = {o['forgacs_mason_over_onset']:.3g}); {o['seconds']:.0f} s "
            f"({o['cpu_seconds']:.0f} s CPU); "
            f"elapsed {time.time() - clock:.0f} s",
            flush=True,
        )
    return rows, snaps, onset


def _init_worker(x64):
    """A study worker process: the parent's float precision (the studies check for float64)."""
    jax.config.update("jax_enable_x64", x64)


def study_flexible(
    out_dir,
    quick: bool = False,
    *,
    sweep=None,
    levels=FLEXIBLE_LEVELS,
    rotations=1.0,
    batched=None,
    onset_ratio=None,
    workers=None,
    verbose=True,
):
    r"""Flexible chains in shear across the buckling onset at free drain and FTS ($E^*$: `jaxfiber.apps.study._chain`).

    Each run starts at φ0 = `INITIAL_ANGLE` in the shear plane with the small in-plane shape perturbation
    `PERTURBATION` and lasts 1.15 × `rotations` rigid periods. `sweep` (N → first-round E* values; default
    `FLEXIBLE_SWEEP`, or `FLEXIBLE_SWEEP_QUICK` when `quick`) gives each (N, level) its first round; further rounds
    bracket the onset within `onset_ratio` (default `ONSET_RATIO`, none in quick mode; `flexible_sweep_onset`).
    `batched`: each round one vmapped program, else one member per compiled call (default: batched in quick
    mode only; module docstring). `workers`: the (N, level) sweeps run in this many worker processes at once
    (default: the CPU count, at most 2, for the full default study; else 1, in this process). One XLA CPU
    process keeps about one core busy on these small problems, so two workers halve the full study's time on
    two cores.

    Writes as it goes: `flexible_partial_N{n}_{level}.csv` (a sweep's rows after each round, removed once the
    sweep is merged), `flexible.csv` (one row per (N, level, E*): orbit class, period γ̇T of the first revolution,
    minimum end-to-end distance / contour length, ⟨[η]⟩, ⟨[N1]⟩, ⟨[N2]⟩ over that revolution, shape measures,
    solver, round, cost) and `flexible_onset.csv` (bracket per (N, level), `onset_row`) after each sweep; at the
    end `flexible_hi.csv` (free drain vs FTS at equal N and E*), `flexible_onset_hi.csv` (`onset_hi_shift`),
    `flexible_shapes.npz`, `flexible.png` and `flexible_onset.png`. Returns `(rows, hi_rows)` (the onset rows:
    `onset_table(rows)` or `flexible_onset.csv`).
    """
    check_x64()
    os.makedirs(out_dir, exist_ok=True)
    default_study = sweep is None and not quick
    sweep = sweep or (FLEXIBLE_SWEEP_QUICK if quick else FLEXIBLE_SWEEP)
    onset_ratio = (None if quick else ONSET_RATIO) if onset_ratio is None else onset_ratio
    batched = quick if batched is None else batched
    tasks = [(n, level, tuple(first)) for n, first in sweep.items() for level in levels]
    workers = (min(2, os.cpu_count() or 1) if default_study else 1) if workers is None else int(workers)
    workers = max(1, min(workers, len(tasks)))
    clock = time.time()
    kwargs = dict(rotations=rotations, batched=batched, onset_ratio=onset_ratio, verbose=verbose, clock=clock)
    rows, snaps, onsets = [], {}, []

    def merge(task, result):
        r, s, o = result
        rows.extend(r)
        snaps.update(s)
        onsets.append(o)
        order = {t[:2]: i for i, t in enumerate(tasks)}
        rows.sort(key=lambda x: (order[(x["n_beads"], x["hydrodynamics"])], x["stiffness"]))
        onsets.sort(key=lambda x: order[(x["n_beads"], x["hydrodynamics"])])
        write_csv(os.path.join(out_dir, "flexible.csv"), rows)
        write_csv(os.path.join(out_dir, "flexible_onset.csv"), onsets)
        part = _partial_path(out_dir, *task[:2])
        if os.path.exists(part):
            os.remove(part)

    if workers == 1:
        for t in tasks:
            merge(t, flexible_sweep_onset(*t, partial=_partial_path(out_dir, *t[:2]), **kwargs))
    else:
        import concurrent.futures as cf
        import multiprocessing as mp

        ctx = mp.get_context("spawn")  # a forked JAX process can deadlock
        with cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(True,)) as pool:
            # Longest first (N descending, FTS before free drain): the last sweep handed out is then a short one,
            # which balances the two workers (N = 10 first left one worker idle for 8 of 23 minutes).
            longest_first = sorted(tasks, key=lambda t: (-t[0], t[1] != "fts"))
            futures = {
                pool.submit(flexible_sweep_onset, *t, partial=_partial_path(out_dir, *t[:2]), **kwargs): t
                for t in longest_first
            }
            for f in cf.as_completed(futures):
                merge(futures[f], f.result())
    _write_all(out_dir, rows, snaps, onsets)
    return rows, hi_table(rows)


def _partial_path(out_dir, n, level):
    return os.path.join(out_dir, f"flexible_partial_N{n}_{level}.csv")


def _write_all(out_dir, rows, snaps, onsets):
    """The tables, the shapes and the figures of a finished (or re-read) study."""
    hi = hi_table(rows)
    write_csv(os.path.join(out_dir, "flexible.csv"), rows)
    if hi:
        write_csv(os.path.join(out_dir, "flexible_hi.csv"), hi)
    if onsets:
        write_csv(os.path.join(out_dir, "flexible_onset.csv"), onsets)
        shift = onset_hi_shift(onsets)
        if shift:
            write_csv(os.path.join(out_dir, "flexible_onset_hi.csv"), shift)
        plot_flexible_onset(onsets, os.path.join(out_dir, "flexible_onset.png"))
    np.savez(
        os.path.join(out_dir, "flexible_shapes.npz"),
        **{f"N{n}_{lvl}_E{e:g}": x for (n, lvl, e), x in snaps.items() if x is not None},
    )
    plot_flexible(rows, snaps, os.path.join(out_dir, "flexible.png"), onsets=onsets)


def replot_flexible(out_dir):
    """Re-classify `flexible.csv` with the current rules, re-derive the onset brackets from its rows, and rewrite
    the tables and figures (shapes from `flexible_shapes.npz`, if present) without re-running the simulations.
    Returns `(rows, hi_rows)` like `study_flexible`."""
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
    old = os.path.join(out_dir, "flexible_onset.csv")
    onsets = onset_table(rows, previous=read_csv(old) if os.path.exists(old) else ())
    _write_all(out_dir, rows, snaps, onsets)
    return rows, hi_table(rows)


def onset_table(rows, *, previous=()):
    """Onset rows (`onset_row`) re-derived from the runs `rows`, one per (N, level) in order of appearance;
    `rounds` and `seconds` come from `previous` onset rows where they have the same (N, level)."""
    was = {(o["n_beads"], o["hydrodynamics"]): o for o in previous}
    out = []
    for n, level in dict.fromkeys((r["n_beads"], r["hydrodynamics"]) for r in rows):
        own = [r for r in rows if (r["n_beads"], r["hydrodynamics"]) == (n, level)]
        bracket = onset_bracket([r["stiffness"] for r in own], [r["orbit_class"] for r in own])
        w = was.get((n, level), {})
        rounds = w.get("rounds", 1 + max(int(r.get("round", 0) or 0) for r in own))
        seconds = {k: w.get(k, math.nan) for k in ("seconds", "cpu_seconds")}
        out.append(onset_row(n, level, rows, bracket, rounds=rounds, **seconds))
    return out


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
