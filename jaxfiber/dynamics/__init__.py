"""Fiber dynamics: the flexible PSM bead chain and the rigid fiber as vector fields, and their builders."""

from ._build import flexible_fiber as flexible_fiber, psm_stiffness as psm_stiffness, rigid_fiber as rigid_fiber
from ._flexible import BeadDynamics as BeadDynamics, FlexibleFiber as FlexibleFiber
from ._rigid import RigidFiber as RigidFiber
