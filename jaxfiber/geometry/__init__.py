"""Geometry: unit quaternions (JAX, with a NumPy twin `host_*`/`from_matrix` for host-side set-up), chain shapes and
bead frames, states."""

from ._quaternion import (
    conjugate as conjugate,
    from_matrix as from_matrix,
    from_rotation_vector as from_rotation_vector,
    host_conjugate as host_conjugate,
    host_from_axis_angle as host_from_axis_angle,
    host_multiply as host_multiply,
    host_to_matrix as host_to_matrix,
    multiply as multiply,
    normalize as normalize,
    rotate as rotate,
    to_matrix as to_matrix,
    to_rotation_vector as to_rotation_vector,
)
from ._shapes import (
    frame_along as frame_along,
    frames_along_bonds as frames_along_bonds,
    helix_positions as helix_positions,
    rest_rotations as rest_rotations,
    straight_positions as straight_positions,
)
from ._states import FiberState as FiberState, RigidState as RigidState
