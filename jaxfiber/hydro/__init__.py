"""Hydrodynamics: free drain, FT (6N) and FTS (11N) bead mobilities, rigid bodies."""

from ._api import (
    as_hydrodynamics as as_hydrodynamics,
    rigid_body_response as rigid_body_response,
    solve_mobility as solve_mobility,
)
from ._assembly import ft_matrix as ft_matrix, fts_matrix as fts_matrix
from ._basis import from_five as from_five, to_five as to_five
from ._body_frame import BodyFrameResponse as BodyFrameResponse, body_frame_response as body_frame_response
from ._levels import (
    AbstractHydrodynamics as AbstractHydrodynamics,
    ForceTorque as ForceTorque,
    ForceTorqueStresslet as ForceTorqueStresslet,
    FreeDrain as FreeDrain,
    MobilityResult as MobilityResult,
    RigidBodyResult as RigidBodyResult,
    spd_solve as spd_solve,
    sym0 as sym0,
)
from ._linalg import LoopBatchedLU as LoopBatchedLU, cho_solve as cho_solve, cholesky as cholesky
from ._pair import (  # the pair blocks the assembly and the matrix-free products are made of (benchmarks use them)
    ft_apply as ft_apply,
    ft_block as ft_block,
    fts_apply as fts_apply,
    fts_block as fts_block,
)
