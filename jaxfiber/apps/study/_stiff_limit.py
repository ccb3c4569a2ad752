r"""The stiff-limit study: the flexible chain with growing $E^*$ against the rigid chain, at each level.

Output: `stiff_limit.csv`, `stiff_limit.png`. Units: $a = \eta = \dot\gamma = 1$ (`jaxfiber.apps.study._common`).
"""

from __future__ import annotations

import os
import time

import jax.numpy as jnp
import numpy as np

from ... import analysis as rh
from ...integrate import result_message, simulate
from ._chain import bending_relaxation_time, flexible_model, perturbed_initial_state
from ._common import (
    LEVELS,
    SAVES_PER_ROTATION,
    SHEAR_RATE,
    check_x64,
    effective_stiffness,
    read_csv,
    rigid_orbit,
    write_csv,
)
from ._plots import plot_stiff

RELAXATION_TIMES = 10.0
"""The averages start after this many bending relaxation times 8πηa³/k_b (`bending_relaxation_time`, time units)."""
STIFF_N = 5
"""Beads of the full stiff-limit study."""
STIFF_RTOL = 1e-9
"""Relative tolerance of the stiff-limit runs (atol = rtol·1e-2, length)."""
STIFF_SWEEP = (1000.0, 3000.0, 10000.0, 30000.0)
"""E* values of the full stiff-limit study."""
STIFF_N_QUICK = 4
"""Beads of the quick stiff-limit study."""
STIFF_SWEEP_QUICK = (300.0, 3000.0)
"""E* values of the quick stiff-limit study."""


def study_stiff_limit(out_dir, quick: bool = False, *, n_beads=None, stiffnesses=None, levels=LEVELS, verbose=True):
    r"""Flexible chain with growing $E^*$ against the rigid chain, at each level: period and ⟨[η]⟩ converge.

    The flexible chain starts straight (no perturbation: a straight chain stays straight by symmetry) at
    φ0 = `INITIAL_ANGLE`; after `RELAXATION_TIMES` bending times (the springs load), its next full revolution
    gives γ̇T (strain) and ⟨[η]⟩, ⟨[N1]⟩ (dimensionless), compared with the exact rigid values
    (`jaxfiber.analysis.rigid_in_plane_orbit`; docs/physics.md §3.3). Writes `stiff_limit.csv` (with the relative
    differences and the cost: `steps`, `seconds`) and `stiff_limit.png`; returns the rows.
    """
    check_x64()
    os.makedirs(out_dir, exist_ok=True)
    n = n_beads or (STIFF_N_QUICK if quick else STIFF_N)
    es = stiffnesses or (STIFF_SWEEP_QUICK if quick else STIFF_SWEEP)
    rows = []
    for level in levels:
        rigid_t, rigid_eta, o = rigid_orbit(n, level, n_angles=256)
        rest, y0 = perturbed_initial_state(n, amplitude=0.0)
        period = rigid_t / SHEAR_RATE
        dt = period / SAVES_PER_ROTATION
        for e in es:
            t = time.perf_counter()
            # skip the start-up transient (the springs load within a few bending times 8πηa³/k_b)
            t_start = dt * np.ceil(RELAXATION_TIMES * bending_relaxation_time(e) / dt)
            ts = jnp.arange(int(round(t_start / dt)) + int(SAVES_PER_ROTATION * 1.05) + 1) * dt
            model, _ = flexible_model(rest, level, float(e))
            # tight tolerances: the explicit step is stability-limited (∝ 1/E*) anyway, and the stress carries
            # k·(position error), an error floor ∝ E*·rtol
            sol = simulate(model, y0, ts, rtol=STIFF_RTOL, atol=STIFF_RTOL * 1e-2, max_steps=4_000_000)
            ok, msg = result_message(sol)
            r = rh.trajectory_rheology(model, sol.ts, sol.ys, t_start=t_start)
            row = {
                "n_beads": n,
                "hydrodynamics": level,
                "stiffness": float(e),
                "s_eff": float(effective_stiffness(e, n)),
                "period_strain": r["period"] * SHEAR_RATE,
                "intrinsic_viscosity": r["mean_intrinsic_viscosity"],
                "n1": r["mean_n1"],
                "n2": r["mean_n2"],
                "rigid_period_strain": rigid_t,
                "rigid_intrinsic_viscosity": rigid_eta,
                "rigid_n1": float(o["mean_n1"]),
                "rel_diff_period": r["period"] * SHEAR_RATE / rigid_t - 1,
                "rel_diff_viscosity": r["mean_intrinsic_viscosity"] / rigid_eta - 1,
                "steps": int(sol.num_steps),
                "status": msg,
                "seconds": time.perf_counter() - t,
            }
            rows.append(row)
            if verbose:
                print(
                    f"stiff N={n} {level:10s} E*={e:8.0f} γ̇T={row['period_strain']:.6f} (rigid {rigid_t:.6f}, "
                    f"{row['rel_diff_period']:+.2e}) ⟨[η]⟩={row['intrinsic_viscosity']:.6f} (rigid {rigid_eta:.6f}, "
                    f"{row['rel_diff_viscosity']:+.2e}) ⟨[N1]⟩={row['n1']:+.2e} steps={row['steps']} "
                    f"({row['seconds']:.1f} s)",
                    flush=True,
                )
    write_csv(os.path.join(out_dir, "stiff_limit.csv"), rows)
    plot_stiff(rows, os.path.join(out_dir, "stiff_limit.png"))
    return rows


def replot_stiff_limit(out_dir):
    """Redraw `stiff_limit.png` from `stiff_limit.csv`; returns the rows."""
    rows = read_csv(os.path.join(out_dir, "stiff_limit.csv"))
    plot_stiff(rows, os.path.join(out_dir, "stiff_limit.png"))
    return rows
