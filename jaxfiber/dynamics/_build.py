"""Factories that assemble fiber models from physical parameters (what scenes and users call)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..energy import Bend, BodyForce, ExcludedVolume, Stretch, Twist
from ..forces import NonSlip, non_slip_tangents
from ..geometry import FiberState, RigidState, frames_along_bonds, rest_rotations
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
    dtype=None,
):
    """A `FlexibleFiber` whose rest shape is `rest_positions` `(N, 3)` (length), with frames along the bonds.

    Each stiffness that is `None` leaves its term out (absent from the compiled program): `stretch_stiffness`
    $k_s$ (force/length), `bend_stiffness` $k_b$ and `twist_stiffness` $k_t$ (force·length). `non_slip` adds the
    exact non-slip constraint; `excluded_volume_stiffness` (force/length) a soft repulsion between
    non-neighbours closer than $2a$; `body_force` (3,) a constant force per bead (force).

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
    body_frame=True,
    dtype=None,
):
    """A `RigidFiber` of beads at `body_positions` `(N, 3)` (length; centred on their mean).

    `bead_radius` $a$ (length), `viscosity` $\\eta$ (force·time/length²), `flow` a `LinearFlow` or `None`,
    `body_force` (3,) a constant force per bead (force). `body_frame=True` (default) precomputes the body-frame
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
    )
    if body_frame:
        model = model.with_body_response()
    return model, RigidState(arr(center), arr([1.0, 0, 0, 0]))
