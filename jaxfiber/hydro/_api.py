"""Public entry points of the hydrodynamics layer, with input validation at the boundary."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .._misc import check_positive_scalar, check_value, float_dtype, nearest
from ..flow import LinearFlow, as_flow
from ._levels import LEVELS, AbstractHydrodynamics, MobilityResult, RigidBodyResult


def as_hydrodynamics(hydrodynamics) -> AbstractHydrodynamics:
    """`"free_drain"`, `"ft"`, `"fts"` or an `AbstractHydrodynamics` instance → instance."""
    if isinstance(hydrodynamics, AbstractHydrodynamics):
        return hydrodynamics
    if isinstance(hydrodynamics, str) and hydrodynamics in LEVELS:
        return LEVELS[hydrodynamics]()
    hint = nearest(hydrodynamics, LEVELS) if isinstance(hydrodynamics, str) else ""
    raise ValueError(
        f"`hydrodynamics` must be one of {sorted(LEVELS)} or an AbstractHydrodynamics instance, "
        f"got {hydrodynamics!r}.{hint}"
    )


def check_positions(positions, name: str = "positions"):
    """`(N, 3)` finite float array, N ≥ 1; raise naming the problem otherwise."""
    dtype = float_dtype(positions)
    x = jnp.asarray(positions, dtype=dtype)
    if x.ndim != 2 or x.shape[-1] != 3:
        raise ValueError(f"`{name}` must have shape (n_beads, 3) (units of length), got {x.shape}.")
    if x.shape[0] == 0:
        raise ValueError(f"`{name}` holds no beads (shape {x.shape}); give at least one bead.")
    bad = lambda v: ~jnp.isfinite(v)
    try:
        return check_value(x, bad, f"`{name}` must be finite; non-finite entries found.")
    except ValueError:
        rows = np.argwhere(~np.isfinite(np.asarray(x))).tolist()
        raise ValueError(
            f"`{name}` must be finite; non-finite entries at (bead, component) {rows[:5]}"
            f"{' ...' if len(rows) > 5 else ''}."
        ) from None


def _check_vectors(values, name, n, dtype, unit):
    if values is None:
        return jnp.zeros((n, 3), dtype)
    v = jnp.asarray(values, dtype=dtype)
    if v.shape != (n, 3):
        raise ValueError(f"`{name}` must have shape ({n}, 3) to match `positions` ({unit}), got {v.shape}.")
    return check_value(v, lambda a: ~jnp.isfinite(a), f"`{name}` must be finite ({unit}).")


def _canonical(positions, bead_radius, viscosity, velocity_gradient, hydrodynamics):
    x = check_positions(positions)
    dtype = x.dtype
    a = check_positive_scalar(bead_radius, "bead_radius", "length", dtype)
    eta = check_positive_scalar(viscosity, "viscosity", "force·time/length²", dtype)
    flow = as_flow(velocity_gradient, dtype)
    level = as_hydrodynamics(hydrodynamics)
    return x, a, eta, flow, level


def solve_mobility(
    positions: Float[ArrayLike, "n 3"],
    forces: Float[ArrayLike, "n 3"] | None = None,
    torques: Float[ArrayLike, "n 3"] | None = None,
    *,
    bead_radius: float | ArrayLike,
    viscosity: float | ArrayLike,
    velocity_gradient: Float[ArrayLike, "3 3"] | LinearFlow | None = None,
    hydrodynamics: str | AbstractHydrodynamics = "fts",
) -> MobilityResult:
    r"""Bead velocities, angular velocities and stresslets for prescribed bead forces and torques.

    Args:
        positions: bead centres, `(N, 3)`, length.
        forces: non-hydrodynamic force on each bead (what it exerts on the fluid), `(N, 3)`, force; `None` = 0.
        torques: non-hydrodynamic torque on each bead, `(N, 3)`, force·length; `None` = 0.
        bead_radius: $a$, length.
        viscosity: $\eta$, force·time/length².
        velocity_gradient: $L_{ij} = \partial u^\infty_i/\partial x_j$, `(3, 3)`, 1/time, traceless; or a
            `LinearFlow`; `None` for a quiescent fluid.
        hydrodynamics: `"free_drain"`, `"ft"`, `"fts"`, or a `FreeDrain` / `ForceTorque` /
            `ForceTorqueStresslet` instance (e.g. `ForceTorqueStresslet(matrix_free=True)`).

    Returns:
        `MobilityResult` with `.velocities` `(N, 3)` and `.angular_velocities` `(N, 3)` (absolute: they include
        $u^\infty(x_i)$ and $\Omega^\infty$) and `.stresslets` `(N, 3, 3)` (hydrodynamic, force·length; one sphere in
        pure strain carries $+(20/3)\pi\eta a^3 E$; zero at the FT level). Dtype follows `positions`.

    Works under `jit`, `vmap` and `grad` (with respect to positions and parameters). Bad values raise a
    `ValueError` when concrete and, when traced, a run-time error (`eqx.error_if`) with the same meaning: a
    velocity gradient with a trace under `jax.jit` is refused, not solved.
    """
    x, a, eta, flow, level = _canonical(positions, bead_radius, viscosity, velocity_gradient, hydrodynamics)
    n = x.shape[0]
    f = _check_vectors(forces, "forces", n, x.dtype, "force")
    t = _check_vectors(torques, "torques", n, x.dtype, "force·length")
    return level.solve(x, f, t, flow, a, eta)


def rigid_body_response(
    positions: Float[ArrayLike, "n 3"],
    *,
    bead_radius: float | ArrayLike,
    viscosity: float | ArrayLike,
    velocity_gradient: Float[ArrayLike, "3 3"] | LinearFlow | None = None,
    hydrodynamics: str | AbstractHydrodynamics = "fts",
    force: Float[ArrayLike, " 3"] | None = None,
    torque: Float[ArrayLike, " 3"] | None = None,
) -> RigidBodyResult:
    r"""Motion and particle stresslet of a rigid assembly of beads in a linear flow.

    The body is force- and torque-free unless `force` (force) and `torque` (force·length, about the centre
    $x_c$ = mean bead position) give the total external load. Every bead moves as
    $U_i = V + \omega\times(x_i - x_c)$, $\Omega_i = \omega$, with zero strain rate at the FTS level.

    Returns:
        `RigidBodyResult`: `.velocity` `(3,)` of $x_c$ and `.angular_velocity` `(3,)` (absolute), `.stresslet`
        `(3, 3)` = $\sum_i [S^H_i + \mathrm{sym}_0((x_i - x_c)F^H_i)]$ (force·length), plus per-bead hydrodynamic
        forces, torques and stresslets.
    """
    x, a, eta, flow, level = _canonical(positions, bead_radius, viscosity, velocity_gradient, hydrodynamics)
    load = []
    for value, name, unit in ((force, "force", "force"), (torque, "torque", "force·length")):
        if value is None:
            load.append(jnp.zeros(3, x.dtype))
            continue
        v = jnp.asarray(value, dtype=x.dtype)
        if v.shape != (3,):
            raise ValueError(f"`{name}` must have shape (3,) ({unit}), got {v.shape}.")
        load.append(check_value(v, lambda q: ~jnp.isfinite(q), f"`{name}` must be finite ({unit})."))
    return level.rigid_body(x, flow, a, eta, load[0], load[1])
