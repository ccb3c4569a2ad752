r"""Rheology studies of single fibers in simple shear: rigid chains, flexible chains, and the stiff limit.

Each study writes CSV tables and PNG figures into an output folder and returns its rows:

* `study_rigid`: straight rigid chains of N touching beads tumbling in the shear plane, at the three levels of
  hydrodynamics, by the exact quadrature over the orientation angle (`jaxfiber.analysis.rigid_in_plane_orbit`):
  period, effective aspect ratio, orbit-averaged $[\eta]$, $[N_1]$, $[N_2]$ → `rigid.csv`, `rigid.png`.
* `study_flexible`: flexible PSM chains of N = 10, 20, 30 over the dimensionless stiffness
  $E^* = E/(\eta\dot\gamma)$ across the buckling onset at free drain and FTS, each round of a sweep one batch of the
  sweep engine (`run_flexible_sweep`), rounds narrowing the onset bracket to a factor 1.5 (`onset_bracket`,
  `find_onset`): Forgacs–Mason orbit class, period, minimum end-to-end distance, $\langle[\eta]\rangle$,
  $\langle[N_1]\rangle$ → `flexible.csv`, `flexible_onset.csv`, `flexible_hi.csv` (free drain vs FTS),
  `flexible.png`, `flexible_onset.png`; `replot_flexible` redraws them from the files.
* `study_stiff_limit`: the flexible model with growing $E^*$ against the rigid model at each level →
  `stiff_limit.csv`, `stiff_limit.png`; `replot_stiff_limit` redraws the figure.

**Units and stiffness.** Bead radius, viscosity and shear rate are 1 ($a = \eta = \dot\gamma = 1$), so lengths are
in bead radii, times in $1/\dot\gamma$ (periods as strains $\dot\gamma T$) and stresses in $\eta\dot\gamma$. The
chain (`flexible_model`) takes its spring constants from the PSM relations of `jaxfiber.dynamics` at
$E = E^*\eta\dot\gamma$ (docs/physics.md §1.2); `effective_stiffness` is Switzer & Klingenberg's
$S_{eff} = (\pi/64)E^*/N^4$ and `forgacs_mason_critical_stiffness` the buckling estimate (docs/physics.md §1.4).
Flexible runs start at `INITIAL_ANGLE` with the in-plane perturbation `PERTURBATION` (`perturbed_initial_state`).

Run from Python (`study_rigid(out_dir, quick=True)`) or as `jaxfiber study rigid --out DIR --quick`
(the command line enables float64). All three need float64 (`jax.config.update("jax_enable_x64", True)`).
"""

from ._chain import flexible_model as flexible_model, perturbed_initial_state as perturbed_initial_state
from ._common import (
    INITIAL_ANGLE as INITIAL_ANGLE,
    PERTURBATION as PERTURBATION,
    effective_stiffness as effective_stiffness,
    forgacs_mason_critical_stiffness as forgacs_mason_critical_stiffness,
)
from ._flexible import (
    FLEXIBLE_SWEEP as FLEXIBLE_SWEEP,
    ONSET_RATIO as ONSET_RATIO,
    coarse_grid as coarse_grid,
    onset_table as onset_table,
    replot_flexible as replot_flexible,
    run_flexible_sweep as run_flexible_sweep,
    study_flexible as study_flexible,
    sweep_solver as sweep_solver,
)
from ._onset import OnsetBracket as OnsetBracket, find_onset as find_onset, onset_bracket as onset_bracket
from ._rigid import RIGID_N_QUICK as RIGID_N_QUICK, study_rigid as study_rigid
from ._stiff_limit import replot_stiff_limit as replot_stiff_limit, study_stiff_limit as study_stiff_limit

STUDIES = {"rigid": study_rigid, "flexible": study_flexible, "stiff-limit": study_stiff_limit}
"""Each study by its command-line name (`jaxfiber study NAME`)."""
