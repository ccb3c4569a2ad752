"""Fiber dynamics: energies, internal forces, relaxation, rigid rotation, stiff limit, compile structure."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.dynamics._build import flexible_fiber, rigid_fiber
from jaxfiber.forces._generalized import generalized_forces
from jaxfiber.geometry._quaternion import from_rotation_vector, multiply, rotate
from jaxfiber.geometry._shapes import frames_along_bonds, helix_positions, straight_positions
from jaxfiber.geometry._states import FiberState
from jaxfiber.integrate import result_message, simulate

A = 1.0
ETA = 1.0


def _rotation_matrix(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _arc(n, bond, curvature):
    """Planar arc in the x–y plane with chord spacing `bond` and curvature `curvature`."""
    radius = 1 / curvature
    dth = 2 * np.arcsin(bond / (2 * radius))
    th = dth * (np.arange(n) - (n - 1) / 2)
    return np.stack([radius * np.sin(th), radius * (1 - np.cos(th)), np.zeros(n)], axis=1)


def _bent_state(n, curvature):
    x = _arc(n, 2 * A, curvature)
    return FiberState(jnp.asarray(x), jnp.asarray(frames_along_bonds(x)))


def _model(n=6, level="free_drain", k=50.0, flow=None, rest=None, **kw):
    rest = straight_positions(n, 2 * A) if rest is None else rest
    return flexible_fiber(
        rest,
        bead_radius=A,
        viscosity=ETA,
        stretch_stiffness=4 * k,
        bend_stiffness=k,
        twist_stiffness=k / 1.3,
        flow=flow,
        hydrodynamics=level,
        **kw,
    )


def test_energies_invariant_under_rigid_motion():
    """Total elastic energy of a bent, twisted state is unchanged by a rigid rotation + translation (1e-12)."""
    model, _ = _model(n=7, excluded_volume_stiffness=10.0)
    state = _bent_state(7, 0.3)
    twist = from_rotation_vector(jnp.asarray(np.random.default_rng(0).normal(size=(7, 3)) * 0.1))
    state = FiberState(state.positions, multiply(state.orientations, twist))
    e0 = model.energy(state)
    assert e0 > 1.0
    rot = _rotation_matrix([1, 2, 3], 0.7)
    q_rot = from_rotation_vector(jnp.asarray(np.array([1, 2, 3]) / np.sqrt(14) * 0.7))
    moved = FiberState(
        state.positions @ jnp.asarray(rot).T + jnp.asarray([3.0, -1.0, 2.0]),
        multiply(jnp.broadcast_to(q_rot, (7, 4)), state.orientations),
    )
    np.testing.assert_allclose(model.energy(moved), e0, rtol=1e-12)


@pytest.mark.parametrize("level", ["free_drain", "fts"])
def test_internal_forces_and_torques_sum_to_zero(level):
    """Elastic + non-slip forces: zero net force and zero net torque about the origin (1e-10 relative)."""
    model, _ = _model(n=6, level=level, flow=jf.simple_shear(1.0))
    state = _bent_state(6, 0.4)
    state = FiberState(
        state.positions,
        multiply(
            state.orientations, from_rotation_vector(jnp.asarray(np.random.default_rng(1).normal(size=(6, 3)) * 0.05))
        ),
    )
    d = model.dynamics(state)
    x = state.positions
    scale = max(float(jnp.abs(f).max()) for f in d.forces.values())
    assert scale > 1.0
    for name in d.forces:
        f, t = d.forces[name], d.torques[name]
        np.testing.assert_allclose(jnp.sum(f, 0), 0, atol=1e-10 * scale, err_msg=name)
        net_torque = jnp.sum(jnp.cross(x, f) + t, 0)
        np.testing.assert_allclose(net_torque, 0, atol=1e-10 * scale * 10, err_msg=name)


def test_torque_is_derivative_along_rotation():
    """A bead torque equals the finite-difference energy change under a small rotation (1e-6 relative)."""
    model, _ = _model(n=5)
    state = _bent_state(5, 0.5)
    twist = from_rotation_vector(jnp.asarray(np.random.default_rng(3).normal(size=(5, 3)) * 0.2))
    state = FiberState(state.positions, multiply(state.orientations, twist))
    _, torques = generalized_forces(lambda x, q: model.energy(FiberState(x, q)), state.positions, state.orientations)
    h = 1e-6
    for bead, axis in [(1, 0), (2, 2), (4, 1)]:
        phi = np.zeros((5, 3))
        phi[bead, axis] = h

        def e(sign, phi=phi):
            q = multiply(from_rotation_vector(jnp.asarray(sign * phi)), state.orientations)
            return model.energy(FiberState(state.positions, q))

        fd = -(e(1) - e(-1)) / (2 * h)
        np.testing.assert_allclose(torques[bead, axis], fd, rtol=1e-6, atol=1e-7 * float(jnp.abs(torques).max()))


def test_straight_fiber_in_quiescent_fluid_stays_put():
    """No flow, rest shape: velocities vanish and a short run leaves the state unchanged (1e-12)."""
    model, rest = _model(n=6, level="fts")
    d = model.dynamics(rest)
    assert float(jnp.abs(d.velocities).max()) < 1e-12
    assert float(jnp.abs(d.angular_velocities).max()) < 1e-12
    sol = simulate(model, rest, jnp.linspace(0, 5.0, 3))
    assert result_message(sol)[0]
    np.testing.assert_allclose(sol.ys.positions[-1], rest.positions, atol=1e-12)


@pytest.mark.parametrize("level", ["free_drain", "fts"])
def test_bent_fiber_relaxes_straight_with_decreasing_energy(level):
    """From an arc, the elastic energy decays monotonically to ~0 and the end-to-end distance to (N-1)·2a."""
    n = 6
    model, _ = _model(n=n, level=level, k=60.0)
    state = _bent_state(n, 0.25)
    ts = jnp.linspace(0, 60.0, 31)
    sol = simulate(model, state, ts, rtol=1e-8, atol=1e-10)
    assert result_message(sol)[0], result_message(sol)
    energies = jax.vmap(lambda x, q: model.energy(FiberState(x, q)))(sol.ys.positions, sol.ys.orientations)
    energies = np.asarray(energies)
    assert energies[0] > 1.0
    assert np.all(np.diff(energies) <= 1e-12 * energies[0]), energies
    assert energies[-1] < 1e-6 * energies[0]
    ee = np.linalg.norm(np.asarray(sol.ys.positions[-1, -1] - sol.ys.positions[-1, 0]))
    np.testing.assert_allclose(ee, (n - 1) * 2 * A, rtol=1e-5)


def test_helical_rest_shape_is_kept_in_quiescent_fluid():
    """A helix built as its own rest shape has zero energy and forces, and stays a helix (1e-10)."""
    x = helix_positions(10, 2 * A, radius=3.0, pitch=12.0)
    model, rest = _model(n=10, level="ft", rest=x)
    assert float(model.energy(rest)) < 1e-20
    d = model.dynamics(rest)
    assert float(jnp.abs(d.velocities).max()) < 1e-12
    # perturb the helix a little: it returns to the helical shape
    noise = np.random.default_rng(2).normal(size=x.shape) * 0.02
    xp = x + noise
    start = FiberState(jnp.asarray(xp), jnp.asarray(frames_along_bonds(xp)))
    sol = simulate(model, start, jnp.linspace(0, 200.0, 3), rtol=1e-8, atol=1e-10)
    assert result_message(sol)[0]
    final = sol.ys.positions[-1]
    dist = lambda p: np.linalg.norm(np.asarray(p)[:, None] - np.asarray(p)[None], axis=-1)
    np.testing.assert_allclose(dist(final), dist(x), atol=5e-4)


def test_rigid_fiber_free_drain_jeffery_period():
    """Rigid chain of touching beads, free drain, simple shear: γ̇T = 2π(r_e + 1/r_e), r_e = √((N²+1)/2), 1e-4."""
    n = 10
    model, state = rigid_fiber(
        straight_positions(n, 2 * A),
        bead_radius=A,
        viscosity=ETA,
        flow=jf.simple_shear(1.0),
        hydrodynamics="free_drain",
    )
    r_e = np.sqrt((n**2 + 1) / 2)
    period = 2 * np.pi * (r_e + 1 / r_e)
    ts = jnp.linspace(0, period, 41)
    sol = simulate(model, state, ts, rtol=1e-10, atol=1e-12)
    assert result_message(sol)[0]
    p = np.asarray(rotate(sol.ys.orientation, jnp.asarray([1.0, 0, 0])))
    phi = np.arctan2(p[:, 1], p[:, 0])
    # Jeffery: tan(2πt/T) = −r_e tan φ  ⇒ phase ψ = unwrap(atan2(−r_e sin φ, cos φ)) = 2πt/T
    psi = np.unwrap(np.arctan2(-r_e * np.sin(phi), np.cos(phi)))
    measured = 2 * np.pi * np.asarray(ts[1:]) / psi[1:]
    np.testing.assert_allclose(measured, period, rtol=1e-4)
    np.testing.assert_allclose(psi[-1], 2 * np.pi, rtol=1e-4)


def _stiff_rate_errors(level, k, n=6):
    """(max over beads of |ω_z − ω_rigid|, |end-to-end rotation rate − ω_rigid|) / |ω_rigid| after relaxing."""
    rot = _rotation_matrix([0, 0, 1], 0.4)
    x = straight_positions(n, 2 * A) @ rot.T
    model, state = _model(n=n, level=level, k=k, flow=jf.simple_shear(1.0), rest=x)
    t_relax = 40 * 8 * np.pi * A**3 * ETA / k + 0.5  # ≫ the elastic relaxation time 8πηa³/k
    sol = simulate(model, state, jnp.asarray([0.0, t_relax]), rtol=1e-9, atol=1e-11, max_steps=200_000)
    assert result_message(sol)[0], result_message(sol)
    last = jax.tree.map(lambda a: a[-1], sol.ys)
    d = model.dynamics(last)
    rigid = jf.rigid_body_response(
        last.positions, bead_radius=A, viscosity=ETA, velocity_gradient=jf.simple_shear(1.0), hydrodynamics=level
    )
    w_rigid = abs(float(rigid.angular_velocity[2]))
    p = last.positions[-1] - last.positions[0]
    p_dot = d.velocities[-1] - d.velocities[0]
    fiber_rate = float(jnp.cross(p, p_dot)[2] / jnp.dot(p, p))
    bead_err = float(jnp.max(jnp.abs(d.angular_velocities[:, 2] - rigid.angular_velocity[2]))) / w_rigid
    return bead_err, abs(fiber_rate - float(rigid.angular_velocity[2])) / w_rigid


@pytest.mark.parametrize("level", ["free_drain", "ft", "fts"])
def test_stiff_flexible_fiber_converges_to_rigid_body(level):
    """Growing k_s, k_b, k_t (×10 each): rotation rates → the rigid-body rate, roughly ∝ 1/k.

    At the stiffest setting (k_b = 3·10⁴ ηγ̇a³) every bead's angular velocity and the fiber's (end-to-end)
    rotation rate are within 1e-3 relative of the rigid-body response of the hydrodynamics core.
    """
    errors = [_stiff_rate_errors(level, k) for k in (300.0, 3000.0, 30000.0)]
    bead, fiber = zip(*errors, strict=True)
    assert bead[0] > bead[1] > bead[2] and fiber[0] > fiber[1] > fiber[2], errors
    assert bead[0] / bead[2] > 20 and fiber[0] / fiber[2] > 20, errors
    assert bead[2] < 1e-3 and fiber[2] < 1e-3, errors


def _n_eqns(model, state):
    return len(jax.make_jaxpr(lambda m, s: m.vector_field(0.0, s))(model, state).eqns)


def test_absent_effects_shrink_the_program():
    """Each effect switched off removes operations from the traced program (not a multiplication by zero)."""
    full, s = _model(
        n=5, level="ft", excluded_volume_stiffness=5.0, body_force=[0.0, -1.0, 0.0], flow=jf.simple_shear(1.0)
    )
    n_full = _n_eqns(full, s)
    variants = {
        "stretch": dict(stretch_stiffness=None),
        "bending": dict(bend_stiffness=None),
        "torsion": dict(twist_stiffness=None),
        "excluded_volume": dict(excluded_volume_stiffness=None),
        "body_force": dict(body_force=None),
        "non_slip": dict(non_slip=False),
    }
    base = dict(
        bead_radius=A,
        viscosity=ETA,
        stretch_stiffness=200.0,
        bend_stiffness=50.0,
        twist_stiffness=40.0,
        flow=jf.simple_shear(1.0),
        hydrodynamics="ft",
        excluded_volume_stiffness=5.0,
        body_force=[0.0, -1.0, 0.0],
    )
    for name, change in variants.items():
        model, st = flexible_fiber(straight_positions(5, 2 * A), **{**base, **change})
        assert _n_eqns(model, st) < n_full, name
    fd, st = flexible_fiber(straight_positions(5, 2 * A), **{**base, "hydrodynamics": "free_drain"})
    fts, st = flexible_fiber(straight_positions(5, 2 * A), **{**base, "hydrodynamics": "fts"})
    assert _n_eqns(fd, st) < n_full < _n_eqns(fts, st)


def test_changing_parameter_values_does_not_retrace():
    """One compilation serves every stiffness, viscosity and shear rate (same structure)."""

    @eqx.filter_jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def step(model, state):
        return model.vector_field(0.0, state)

    for k, eta, rate in [(10.0, 1.0, 1.0), (20.0, 2.0, 0.5), (5.0, 0.3, 3.0)]:
        model, st = flexible_fiber(
            straight_positions(5, 2 * A),
            bead_radius=A,
            viscosity=eta,
            stretch_stiffness=4 * k,
            bend_stiffness=k,
            twist_stiffness=k,
            flow=jf.simple_shear(rate),
            hydrodynamics="ft",
        )
        step(model, st)


def test_failure_is_reported_and_partial_trajectory_kept():
    """max_steps too small: result says why, saves before the failure are finite and kept."""
    model, _ = _model(n=5, level="free_drain", k=20.0)
    state = _bent_state(5, 0.3)
    sol = simulate(model, state, jnp.linspace(0, 50.0, 11), max_steps=40)
    ok, msg = result_message(sol)
    assert not ok and "max_steps" in msg
    from jaxfiber.integrate import last_finite_index

    k = last_finite_index(sol)
    assert 0 <= k < 10
    assert np.all(np.isfinite(np.asarray(sol.ys.positions[: k + 1])))


def test_trajectory_gradient_matches_finite_differences():
    """d(loss)/d(k_b) through the whole diffrax solve vs central differences (float64, 1e-5 relative)."""
    state = _bent_state(5, 0.3)
    ts = jnp.linspace(0, 5.0, 6)

    def loss(kb):
        model, _ = flexible_fiber(
            straight_positions(5, 2 * A),
            bead_radius=A,
            viscosity=ETA,
            stretch_stiffness=80.0,
            bend_stiffness=kb,
            twist_stiffness=10.0,
            hydrodynamics="free_drain",
        )
        sol = simulate(model, state, ts, rtol=1e-10, atol=1e-12)
        ee = sol.ys.positions[:, -1] - sol.ys.positions[:, 0]
        return jnp.sum(jnp.sum(ee * ee, axis=-1))

    kb = jnp.asarray(3.0)
    g = jax.grad(loss)(kb)
    h = 1e-4
    fd = (loss(kb + h) - loss(kb - h)) / (2 * h)
    assert abs(float(g)) > 1e-3
    np.testing.assert_allclose(g, fd, rtol=1e-5)
