"""From energies to generalized forces (bead forces and torques by `jax.grad`), the exact non-slip constraint and
held ends."""

from ._ends import (
    HOLDS as HOLDS,
    EndConstraints as EndConstraints,
    HeldEnd as HeldEnd,
    RigidTether as RigidTether,
)
from ._generalized import generalized_forces as generalized_forces, rotated as rotated
from ._non_slip import NonSlip as NonSlip, mid_frames as mid_frames, non_slip_tangents as non_slip_tangents
from ._rows import BeadRows as BeadRows, stack_apply as stack_apply, stack_transpose_apply as stack_transpose_apply
