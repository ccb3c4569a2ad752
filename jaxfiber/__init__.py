"""jaxfiber: flexible and rigid bead-chain fibers in Stokes flow, on JAX.

The library's essentials are here; the rest of the library lives in its subpackages (`jaxfiber.geometry`,
`jaxfiber.energy`, `jaxfiber.forces`, `jaxfiber.hydro`, `jaxfiber.dynamics`, `jaxfiber.integrate`,
`jaxfiber.analysis`), the scene layer in `jaxfiber.scene`, files in `jaxfiber.io` and the applications (run, fit,
sweep, study, plot) in `jaxfiber.apps`. The library never changes JAX's global configuration; enable float64
yourself with `jax.config.update("jax_enable_x64", True)` (recommended for simulation).
"""

import importlib.metadata

from . import analysis as analysis, apps as apps, hydro as hydro, io as io, scene as scene
from ._cpu import configure_cpu as configure_cpu
from .dynamics import (
    FlexibleFiber as FlexibleFiber,
    RigidFiber as RigidFiber,
    flexible_fiber as flexible_fiber,
    psm_stiffness as psm_stiffness,
    rigid_fiber as rigid_fiber,
)
from .energy import (
    AbstractEnergy as AbstractEnergy,
    Bend as Bend,
    BodyForce as BodyForce,
    ExcludedVolume as ExcludedVolume,
    Stretch as Stretch,
    Twist as Twist,
)
from .flow import (
    LinearFlow as LinearFlow,
    planar_extension as planar_extension,
    quiescent as quiescent,
    simple_shear as simple_shear,
    uniaxial_extension as uniaxial_extension,
)
from .forces import NonSlip as NonSlip
from .geometry import (
    FiberState as FiberState,
    RigidState as RigidState,
    helix_positions as helix_positions,
    straight_positions as straight_positions,
)
from .hydro import (
    ForceTorque as ForceTorque,
    ForceTorqueStresslet as ForceTorqueStresslet,
    FreeDrain as FreeDrain,
    rigid_body_response as rigid_body_response,
    solve_mobility as solve_mobility,
)
from .integrate import Solution as Solution, simulate as simulate

try:
    __version__ = importlib.metadata.version("jaxfiber")
except importlib.metadata.PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"
