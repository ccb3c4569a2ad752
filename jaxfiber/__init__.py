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
from ._flow import (
    LinearFlow as LinearFlow,
    planar_extension as planar_extension,
    quiescent as quiescent,
    simple_shear as simple_shear,
    uniaxial_extension as uniaxial_extension,
)
from ._hydro import (
    AbstractHydrodynamics as AbstractHydrodynamics,
    ForceTorque as ForceTorque,
    ForceTorqueStresslet as ForceTorqueStresslet,
    FreeDrain as FreeDrain,
    MobilityResult as MobilityResult,
    RigidBodyResult as RigidBodyResult,
    ft_matrix as ft_matrix,
    fts_matrix as fts_matrix,
    rigid_body_response as rigid_body_response,
    solve_mobility as solve_mobility,
)
from ._integrate import SOLVERS as SOLVERS, Solution as Solution, simulate as simulate
from ._io import read_output as read_output
from ._plot import plot_output as plot_output
from ._run import RunResult as RunResult, run_scene as run_scene
from ._scene import (
    Scene as Scene,
    build as build,
    default_scene as default_scene,
    load_scene as load_scene,
    scene_from_dict as scene_from_dict,
)
from ._scene_keys import SCENE_KEYS as SCENE_KEYS

try:
    __version__ = importlib.metadata.version("jaxfiber")
except importlib.metadata.PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"
