"""Fiber dynamics: the flexible PSM bead chain and the rigid fiber as vector fields, and their builders."""

from ._build import flexible_fiber as flexible_fiber, hold_ends as hold_ends, rigid_fiber as rigid_fiber
from ._flexible import BeadDynamics as BeadDynamics, FlexibleFiber as FlexibleFiber
from ._psm import (
    POISSON_RATIO as POISSON_RATIO,
    PSM_FACTORS as PSM_FACTORS,
    psm_stiffness as psm_stiffness,
    shear_modulus as shear_modulus,
)
from ._rigid import RigidFiber as RigidFiber
