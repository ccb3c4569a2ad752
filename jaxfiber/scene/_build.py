"""From a validated scene to a model, its initial state and save times (host side, NumPy).

Body frame of a fiber: its axis is e_x and the bead mean is at the origin. The initial placement
rotates the body frame (positions and bead frames together, q ← q_place ⊗ q) and translates it to
`fiber.initial.center`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ..geometry._quaternion import host_from_axis_angle, host_multiply, host_to_matrix
from ..integrate import IntegratorOptions, Problem, choose_solver
from ._keys import ELASTIC_KEYS

# Quaternions here use the host-side NumPy twin of geometry._quaternion (no eager jax.numpy op during set-up).


def rest_body_positions(values: Mapping) -> np.ndarray:
    """Rest shape `(N, 3)` in the body frame: along e_x (helix: axis e_x), centred on its mean."""
    from ..geometry._shapes import helix_positions, straight_positions

    n = values["fiber.n_beads"]
    bond = 2 * values["fiber.bead_radius"] + values["fiber.gap"]
    if values["fiber.rest_shape"] == "helix" and n > 1:
        x = helix_positions(n, bond, values["fiber.helix_radius"], values["fiber.helix_pitch"])
        x = x[:, [2, 0, 1]]  # helix axis z → x (a cyclic permutation: a proper rotation)
    else:
        x = straight_positions(n, bond)
    return x - x.mean(axis=0)


def placement_quaternion(values: Mapping) -> np.ndarray:
    """Rotation (body → lab): e_x onto `direction` (shortest way), then `rotation_angle` about."""
    d = np.asarray(values["fiber.initial.direction"], float)
    ex = np.array([1.0, 0, 0])
    axis = np.cross(ex, d)
    if np.linalg.norm(axis) < 1e-12:
        align = np.array([1.0, 0, 0, 0]) if d[0] > 0 else np.array([0.0, 0, 0, 1])  # π about e_z
    else:
        align = host_from_axis_angle(axis, math.atan2(np.linalg.norm(axis), d @ ex))
    spin = host_from_axis_angle(d, values["fiber.initial.rotation_angle"])
    return host_multiply(spin, align)


def arc_body_state(values: Mapping, frame) -> tuple[np.ndarray, np.ndarray]:
    r"""Planar arc of curvature $\kappa$ in the body x–y plane: positions `(N, 3)` and orientations
    `(N, 4)`.

    Bead $i$ sits at angle $\varphi_i = (i - (N-1)/2)\theta$, $\theta = 2\arcsin(\kappa b/2)$, with
    frame $R_z(\varphi_i)$ · `frame` (the straight rest frame), so each bond's mid-frame points
    along the bond: the non-slip constraint holds exactly and the bends are pure (no twist).
    """
    n = values["fiber.n_beads"]
    bond = 2 * values["fiber.bead_radius"] + values["fiber.gap"]
    kappa = values["fiber.initial.bend_curvature"]
    theta = 2 * math.asin(kappa * bond / 2)
    phi = theta * (np.arange(n) - (n - 1) / 2)
    x = np.stack([np.sin(phi) / kappa, (1 - np.cos(phi)) / kappa, np.zeros(n)], axis=1)
    qz = host_from_axis_angle(np.array([0.0, 0.0, 1.0]), phi)  # R_z(φ_i), (N, 4)
    q = host_multiply(qz, np.broadcast_to(frame, (n, 4)))
    return x - x.mean(axis=0), q


def make_flow(values: Mapping, dtype):
    """The imposed `LinearFlow`, or `None` for a quiescent fluid (absent from the program)."""
    from ..flow import LinearFlow, planar_extension, simple_shear, uniaxial_extension

    kind = values["flow.type"]
    factories = {
        "simple_shear": simple_shear,
        "planar_extension": planar_extension,
        "uniaxial_extension": uniaxial_extension,
    }
    if kind in factories:
        return factories[kind](values["flow.rate"], dtype=dtype)
    if kind == "velocity_gradient":
        return LinearFlow(np.asarray(values["flow.velocity_gradient"]), dtype=dtype)
    return None


def stiffnesses(values: Mapping) -> tuple:
    """$(k_s, k_b, k_t)$ of a flexible scene, `None` for each effect that is off."""
    from ..dynamics import psm_stiffness

    if values["fiber.youngs_modulus"] is not None:
        k = psm_stiffness(
            values["fiber.youngs_modulus"],
            values["fiber.shear_modulus"],
            values["fiber.bead_radius"],
        )
    else:
        k = tuple(values[key] for _, key in ELASTIC_KEYS)
    return tuple(
        float(ki) if values[effect] and ki is not None else None
        for (effect, _), ki in zip(ELASTIC_KEYS, k, strict=True)
    )


def make_loads(values: Mapping, dtype):
    """The `BeadLoads` of the `loads` keys with their time profile, or `None` without loads (absent from the
    program)."""
    from ..energy import SineProfile, StepProfile, bead_loads

    if values["loads.beads"] is None:
        return None
    profile = None
    if values["loads.profile"] == "steps":
        profile = StepProfile(
            np.asarray(values["loads.step_times"], float), np.asarray(values["loads.step_factors"], float)
        )
    elif values["loads.profile"] == "sine":
        profile = SineProfile(values["loads.frequency"], values["loads.phase"])

    def vectors(key):  # one vector (1, 3) for every loaded bead, or one per bead (K, 3)
        return None if values[key] is None else np.asarray(values[key], float)

    return bead_loads(
        list(values["loads.beads"]),
        values["fiber.n_beads"],
        force=vectors("loads.force"),
        torque=vectors("loads.torque"),
        profile=profile,
        dtype=dtype,
    )


def build(scene) -> Problem:
    """The `Problem` of a scene: model, initial state, save times and integrator options.

    The model is a `FlexibleFiber` with a `FiberState`, or a `RigidFiber` with a `RigidState`; effects that are off
    are absent from it; held ends are held where the initial state puts them. `save_times` `(n_save,)` are NumPy
    float64 from 0 to `time.duration`.
    """
    import jax.numpy as jnp

    from ..dynamics._build import flexible_fiber, hold_ends, rigid_fiber
    from ..geometry._states import FiberState, RigidState

    v = scene.values
    dtype = jnp.result_type(float)
    common = dict(
        bead_radius=v["fiber.bead_radius"],
        viscosity=v["fluid.viscosity"],
        flow=make_flow(v, dtype),
        hydrodynamics=v["hydrodynamics.level"],
        body_force=None if v["effects.body_force"] is None else np.asarray(v["effects.body_force"]),
        loads=make_loads(v, dtype),
        dtype=dtype,
    )
    body = rest_body_positions(v)
    q_place = placement_quaternion(v)
    center = np.asarray(v["fiber.initial.center"])
    if v["fiber.model"] == "rigid":
        model, _ = rigid_fiber(body, **common)
        y0 = RigidState(jnp.asarray(center, dtype), jnp.asarray(q_place, dtype))
    else:
        ks, kb, kt = stiffnesses(v)
        model, rest = flexible_fiber(
            body,
            stretch_stiffness=ks,
            bend_stiffness=kb,
            twist_stiffness=kt,
            non_slip=v["effects.non_slip"],
            non_slip_relaxation_rate=v["effects.non_slip_relaxation_rate"],
            excluded_volume_stiffness=v["effects.excluded_volume_stiffness"] if v["effects.excluded_volume"] else None,
            **common,
        )
        x, q = np.asarray(rest.positions, float), np.asarray(rest.orientations, float)
        if v["fiber.initial.bend_curvature"] and v["fiber.n_beads"] > 1:
            x, q = arc_body_state(v, q[0])
        x = x @ host_to_matrix(q_place).T + center
        q = host_multiply(np.broadcast_to(q_place, q.shape), q)
        y0 = FiberState(jnp.asarray(x, dtype), jnp.asarray(q, dtype))
    model = hold_ends(
        model,
        y0,
        first=v["ends.first"],
        last=v["ends.last"],
        first_axis=v["ends.first_axis"],
        last_axis=v["ends.last_axis"],
        relaxation_rate=v["ends.relaxation_rate"],
    )
    n_save = round(v["time.duration"] / v["time.save_interval"]) + 1
    save_times = v["time.save_interval"] * np.arange(n_save, dtype=np.float64)
    solver, choice = v["integrator.solver"], ""
    if solver == "auto":
        picked = choose_solver(model, float(save_times[-1] - save_times[0]))
        solver, choice = picked.solver, picked.reason
    options = IntegratorOptions(
        solver=solver,
        choice=choice,
        rtol=v["integrator.rtol"],
        atol=v["integrator.atol"],
        dt0=v["integrator.dt0"],
        max_steps=v["integrator.max_steps"],
    )
    return Problem(model, y0, save_times, options)
