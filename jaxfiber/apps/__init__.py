"""Applications on the library and the scene layer: run a scene, fit stiffnesses, sweep, the seed study, plots."""

from . import study as study
from ._batch import ProblemBatch as ProblemBatch, solve_batch as solve_batch
from ._fit import FitResult as FitResult, fit as fit, trajectory_loss as trajectory_loss
from ._fit_objective import FitObjective as FitObjective
from ._fit_targets import load_target as load_target
from ._plot import plot_output as plot_output
from ._run import RunResult as RunResult, run_scene as run_scene
from ._sweep import SweepResult as SweepResult, sweep as sweep, sweep_dask as sweep_dask
from .study import study_flexible as study_flexible, study_rigid as study_rigid, study_stiff_limit as study_stiff_limit
