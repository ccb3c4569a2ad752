"""jaxfiber: flexible and rigid bead-chain fibers in Stokes flow, on JAX.

The library never changes JAX's global configuration; enable float64 yourself with
`jax.config.update("jax_enable_x64", True)` (recommended for simulation).
"""

import importlib.metadata

from ._build import (
    flexible_fiber as flexible_fiber,
    psm_stiffness as psm_stiffness,
    rigid_fiber as rigid_fiber,
)
from ._energy import (
    AbstractEnergy as AbstractEnergy,
    Bending as Bending,
    BodyForce as BodyForce,
    ExcludedVolume as ExcludedVolume,
    Stretching as Stretching,
    Torsion as Torsion,
)
from ._fiber import (
    FiberState as FiberState,
    FlexibleFiber as FlexibleFiber,
    NonSlip as NonSlip,
    RigidFiber as RigidFiber,
    RigidState as RigidState,
    frames_along_bonds as frames_along_bonds,
    helix_positions as helix_positions,
    straight_positions as straight_positions,
)
from ._fit import (
    FitResult as FitResult,
    end_to_end_distance as end_to_end_distance,
    fit as fit,
    load_target as load_target,
    mean_curvature as mean_curvature,
    trajectory_loss as trajectory_loss,
)
from ._flow import (
    LinearFlow as LinearFlow,
    planar_extension as planar_extension,
    quiescent as quiescent,
    simple_shear as simple_shear,
    uniaxial_extension as uniaxial_extension,
)
from ._hydro import (
    AbstractHydrodynamics as AbstractHydrodynamics,
    BodyFrameResponse as BodyFrameResponse,
    ForceTorque as ForceTorque,
    ForceTorqueStresslet as ForceTorqueStresslet,
    FreeDrain as FreeDrain,
    MobilityResult as MobilityResult,
    RigidBodyResult as RigidBodyResult,
    body_frame_response as body_frame_response,
    ft_matrix as ft_matrix,
    fts_matrix as fts_matrix,
    rigid_body_response as rigid_body_response,
    solve_mobility as solve_mobility,
)
from ._integrate import ADJOINTS as ADJOINTS, SOLVERS as SOLVERS, Solution as Solution, simulate as simulate
from ._io import read_fit as read_fit, read_output as read_output, read_sweep as read_sweep
from ._plot import plot_output as plot_output
from ._rheology import (
    classify_orbit as classify_orbit,
    cox_aspect_ratio as cox_aspect_ratio,
    crossing_times as crossing_times,
    intrinsic_quantities as intrinsic_quantities,
    jeffery_period as jeffery_period,
    orbit_constant as orbit_constant,
    particle_stresslet as particle_stresslet,
    period_average as period_average,
    rotation_angle as rotation_angle,
    rotation_period as rotation_period,
    shape_measures as shape_measures,
    trajectory_rheology as trajectory_rheology,
)
from ._run import RunResult as RunResult, run_scene as run_scene
from ._scene import (
    Scene as Scene,
    build as build,
    default_scene as default_scene,
    load_scene as load_scene,
    scene_from_dict as scene_from_dict,
)
from ._scene_keys import SCENE_KEYS as SCENE_KEYS
from ._study import (
    study_flexible as study_flexible,
    study_rigid as study_rigid,
    study_stiff_limit as study_stiff_limit,
)
from ._sweep import SweepResult as SweepResult, sweep as sweep, sweep_dask as sweep_dask

try:
    __version__ = importlib.metadata.version("jaxfiber")
except importlib.metadata.PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"
