r"""The rigid study: straight rigid chains of touching beads tumbling in the shear plane, by exact quadrature.

Sizes, levels and units: `RIGID_N` (`RIGID_N_QUICK` with `quick=True`) beads, the three levels of hydrodynamics,
$a = \eta = \dot\gamma = 1$ (`jaxfiber.apps.study._common`). Output: `rigid.csv` and `rigid.png`.
"""

from __future__ import annotations

import os
import time

import jax
import numpy as np

from ... import analysis as rh
from ._common import LEVELS, check_x64, rigid_angles, rigid_orbit, write_csv
from ._plots import plot_rigid

RIGID_N = (2, 3, 5, 8, 10, 15, 20, 30)
"""Numbers of beads (= aspect ratio r_p) of the full rigid study."""
RIGID_N_QUICK = (2, 5)
"""Numbers of beads of the quick rigid study."""


def study_rigid(out_dir, quick: bool = False, *, n_beads=None, levels=LEVELS, n_angles=None, verbose=True):
    r"""Rigid straight chains of touching beads tumbling in the shear plane at each level (exact quadrature).

    For each (N, level) one compiled program evaluates the rigid-body response at `n_angles` orientations
    (vmapped) and integrates over the orbit (`jaxfiber.analysis.rigid_in_plane_orbit`; docs/physics.md §3.3).
    Writes `out_dir/rigid.csv` (one row per (N, level): `n_beads, hydrodynamics, period_strain` (γ̇T, full
    revolution), `intrinsic_viscosity` (⟨[η]⟩ per bead volume, dimensionless), `effective_aspect_ratio` ($r_e$
    from γ̇T = 2π(r_e + 1/r_e)), `n1`, `n2` (⟨[N1]⟩, ⟨[N2]⟩, dimensionless), `jeffery_b`, reference columns,
    `seconds`) and `out_dir/rigid.png`. Returns the rows.
    """
    check_x64()
    os.makedirs(out_dir, exist_ok=True)
    ns = n_beads or (RIGID_N_QUICK if quick else RIGID_N)
    rows = []
    for level in levels:
        for n in ns:
            m = rigid_angles(n) if n_angles is None else n_angles
            t = time.perf_counter()
            o = jax.tree.map(np.asarray, rigid_orbit(n, level, n_angles=m)[2])
            re_fd = float(rh.free_drain_aspect_ratio(n))
            re_cox = float(rh.cox_aspect_ratio(n))
            row = {
                "n_beads": n,
                "hydrodynamics": level,
                "period_strain": float(o["period_strain"]),
                "intrinsic_viscosity": float(o["mean_intrinsic_viscosity"]),
                "effective_aspect_ratio": float(o["effective_aspect_ratio"]),
                "n1": float(o["mean_n1"]),
                "n2": float(o["mean_n2"]),
                "jeffery_b": float(o["jeffery_b"]),
                "re_free_drain_formula": re_fd,
                "re_cox": re_cox,
                "period_strain_jeffery_free_drain": float(rh.jeffery_period(re_fd)),
                "period_strain_jeffery_cox": float(rh.jeffery_period(re_cox)),
                "intrinsic_viscosity_free_drain_closed_form": float(rh.free_drain_tumbling_viscosity(n, einstein=True)),
                "n_angles": m,
                "seconds": time.perf_counter() - t,
            }
            rows.append(row)
            if verbose:
                print(
                    f"rigid N={n:2d} {level:10s} γ̇T={row['period_strain']:9.4f} "
                    f"r_e={row['effective_aspect_ratio']:7.4f} ⟨[η]⟩={row['intrinsic_viscosity']:8.4f} "
                    f"⟨[N1]⟩={row['n1']:+.1e} ({row['seconds']:.1f} s)",
                    flush=True,
                )
    write_csv(os.path.join(out_dir, "rigid.csv"), rows)
    plot_rigid(rows, os.path.join(out_dir, "rigid.png"))
    return rows
