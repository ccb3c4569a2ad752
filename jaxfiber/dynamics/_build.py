"""Factories that assemble fiber models from physical parameters (what scenes and users call)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..energy import BeadLoads, Bend, BodyForce, ExcludedVolume, Stretch, Twist
from ..forces import HOLDS, EndConstraints, HeldEnd, NonSlip, RigidTether, non_slip_tangents
from ..geometry import FiberState, RigidState, frame_along, frames_along_bonds, host_to_matrix, rest_rotations
from ..hydro import as_hydrodynamics
from ._flexible import FlexibleFiber
from ._rigid import RigidFiber


def flexible_fiber(
    rest_positions,
    *,
    bead_radius,
    viscosity,
    stretch_stiffness=None,
    bend_stiffness=None,
    twist_stiffness=None,
    flow=None,
    hydrodynamics="fts",
    non_slip=True,
    non_slip_relaxation_rate=1.0,
    excluded_volume_stiffness=None,
    body_force=None,
    loads: BeadLoads | None = None,
    dtype=None,
):
    """A `FlexibleFiber` whose rest shape is `rest_positions` `(N, 3)` (length), with frames along the bonds.

    Each stiffness that is `None` leaves its term out (absent from the compiled program): `stretch_stiffness`
    $k_s$ (force/length), `bend_stiffness` $k_b$ and `twist_stiffness` $k_t$ (force·length). `non_slip` adds the
    exact non-slip constraint; `excluded_volume_stiffness` (force/length) a soft repulsion between
    non-neighbours closer than $2a$; `body_force` (3,) a constant force per bead (force); `loads` a `BeadLoads`
    (`jaxfiber.energy.bead_loads`) on chosen beads. Held ends: `hold_ends`.

    Returns:
        `(model, rest_state)`; the rest state is a `FiberState` of the rest shape.
    """
    dtype = dtype or jnp.result_type(float)
    x = np.asarray(rest_positions, float)
    n = x.shape[0]
    q = frames_along_bonds(x)
    bond = np.linalg.norm(x[1:] - x[:-1], axis=1) if n > 1 else np.zeros(0)
    q0 = rest_rotations(q) if n > 1 else np.zeros((0, 4))
    arr = lambda v: jnp.asarray(v, dtype=dtype)
    terms = []
    if stretch_stiffness is not None:
        terms.append(Stretch(arr(stretch_stiffness), arr(bond)))
    if bend_stiffness is not None:
        terms.append(Bend(arr(bend_stiffness), arr(q0)))
    if twist_stiffness is not None:
        terms.append(Twist(arr(twist_stiffness), arr(q0)))
    if excluded_volume_stiffness is not None:
        terms.append(ExcludedVolume(arr(excluded_volume_stiffness), arr(2 * bead_radius), n_beads=n))
    if body_force is not None:
        terms.append(BodyForce(arr(body_force)))
    ns = None
    if non_slip and n > 1:
        ns = NonSlip(arr(non_slip_tangents(x, q)), arr(non_slip_relaxation_rate))
    model = FlexibleFiber(
        energies=tuple(terms),
        hydrodynamics=as_hydrodynamics(hydrodynamics),
        bead_radius=arr(bead_radius),
        viscosity=arr(viscosity),
        flow=flow,
        non_slip=ns,
        loads=loads,
    )
    return model, FiberState(arr(x), arr(q))


def rigid_fiber(
    body_positions,
    *,
    bead_radius,
    viscosity,
    flow=None,
    hydrodynamics="fts",
    body_force=None,
    loads: BeadLoads | None = None,
    body_frame=True,
    dtype=None,
):
    """A `RigidFiber` of beads at `body_positions` `(N, 3)` (length; centred on their mean).

    `bead_radius` $a$ (length), `viscosity` $\\eta$ (force·time/length²), `flow` a `LinearFlow` or `None`,
    `body_force` (3,) a constant force per bead (force), `loads` a `BeadLoads` on chosen beads (a tether:
    `hold_ends`). `body_frame=True` (default) precomputes the body-frame
    response once (`RigidFiber.body_response`: one mobility solve for 11 right-hand sides, here), so that every
    later right-hand side costs O(N); `False` keeps the direct path (a mobility assembly and solve at every
    state). Works with traced `bead_radius`/`viscosity` (a build inside `jit`/`grad`/`vmap`).

    Returns:
        `(model, state)` with the state at the body's own frame (centre at the mean, identity orientation).
    """
    dtype = dtype or jnp.result_type(float)
    x = np.asarray(body_positions, float)
    center = x.mean(axis=0)
    arr = lambda v: jnp.asarray(v, dtype=dtype)
    model = RigidFiber(
        body_positions=arr(x - center),
        hydrodynamics=as_hydrodynamics(hydrodynamics),
        bead_radius=arr(bead_radius),
        viscosity=arr(viscosity),
        flow=flow,
        body_force=None if body_force is None else arr(body_force),
        loads=loads,
    )
    if body_frame:
        model = model.with_body_response()
    return model, RigidState(arr(center), arr([1.0, 0, 0, 0]))


def hold_ends(model, state, *, first="free", last="free", first_axis=None, last_axis=None, relaxation_rate=1.0):
    """`model` with its end beads held where they are in `state` (exact constraints, `jaxfiber.forces._ends`).

    `first`, `last`: `"free"`, `"tethered"` (centre held), `"pinned"` (centre held, rotation about the lab axis
    `first_axis`/`last_axis` only, default e_z) or `"clamped"` (centre and orientation held) for a `FlexibleFiber`;
    a `RigidFiber` takes `"tethered"` on one end (its pivot). `relaxation_rate` $\\kappa$ (1/time) corrects drift.
    Host-side set-up: raises `ValueError` for a hold that is not allowed.
    """
    x = np.asarray(state.positions if isinstance(model, FlexibleFiber) else model.bead_positions(state), float)
    n = x.shape[0]
    holds = [(0, first, first_axis), (n - 1, last, last_axis)]
    for which, hold in (("first", first), ("last", last)):
        if hold != "free" and hold not in HOLDS:
            raise ValueError(f"`{which}` must be 'free' or one of {', '.join(HOLDS)}, got {hold!r}.")
    held = [(bead, hold, axis) for bead, hold, axis in holds if hold != "free"]
    if not held:
        return model
    dtype = (state.positions if isinstance(model, FlexibleFiber) else state.center).dtype
    arr = lambda v: jnp.asarray(v, dtype=dtype)
    if isinstance(model, RigidFiber):
        if len(held) > 1 or held[0][1] != "tethered":
            raise ValueError(f"A rigid fiber takes one tethered end (its pivot), not {first!r} and {last!r}.")
        bead = held[0][0]
        tether = RigidTether(bead, arr(x[bead]), arr(relaxation_rate))
        return eqx.tree_at(lambda m: m.tether, model, tether, is_leaf=lambda v: v is None)
    if n < 2 or (len(held) == 2 and n < 3):
        raise ValueError(f"Holding {'both ends' if len(held) == 2 else 'an end'} needs more than {n} bead(s).")
    q = np.asarray(state.orientations, float)
    ends = []
    for bead, hold, axis in held:
        axis = np.array([0.0, 0.0, 1.0]) if axis is None else np.asarray(axis, float)
        frame = frame_along(axis)  # columns: two normals, then the unit axis
        axis_body = host_to_matrix(q[bead]).T @ frame[:, 2]
        ends.append(HeldEnd(bead, hold, arr(x[bead]), arr(q[bead]), arr(axis_body), arr(frame[:, :2].T)))
    constraints = EndConstraints(tuple(ends), arr(relaxation_rate))
    return eqx.tree_at(lambda m: m.ends, model, constraints, is_leaf=lambda v: v is None)
