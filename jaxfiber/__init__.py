"""jaxfiber: flexible and rigid bead-chain fibers in Stokes flow, on JAX.

The library never changes JAX's global configuration; enable float64 yourself with
`jax.config.update("jax_enable_x64", True)` (recommended for simulation).
"""

import importlib.metadata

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
    fts_matrix as fts_matrix,
    ft_matrix as ft_matrix,
    rigid_body_response as rigid_body_response,
    solve_mobility as solve_mobility,
)

try:
    __version__ = importlib.metadata.version("jaxfiber")
except importlib.metadata.PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"
