"""Held ends and loads on chosen beads: the cantilever against Euler–Bernoulli, force–extension and release, constraint
drift, reactions.

Statics are solved directly (no time stepping): the equilibrium of a model is where its vector field vanishes,
$f^{el} + f^{load} + J^T\\lambda = 0$ with $g = 0$, which does not depend on the hydrodynamics. `static_state`
solves this by the KKT system of the elastic stiffness (`jax.jacfwd` of `elastic_forces`) and the constraint
Jacobian at the start, then chord iterations on the full residual; the model's own `dynamics` at the answer must be
at rest (checked), so the test exercises the multiplier solve of the dynamics too.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxfiber as jf
from jaxfiber.dynamics import flexible_fiber, hold_ends
from jaxfiber.energy import StepProfile, bead_loads
from jaxfiber.geometry import FiberState, conjugate, from_rotation_vector, multiply, rotate, to_rotation_vector
from jaxfiber.geometry._shapes import straight_positions
from jaxfiber.integrate import result_message

A, ETA, BOND = 1.0, 1.0, 2.0


def _displaced(state, z):
    n = state.positions.shape[0]
    turn = from_rotation_vector(z[3 * n :].reshape(n, 3))
    return FiberState(state.positions + z[: 3 * n].reshape(n, 3), multiply(turn, state.orientations))


@eqx.filter_jit
def static_state(model, state, t=0.0, iterations=6, free=False):
    """The constrained static equilibrium near `state` at time `t` (KKT at `state`, then chord iterations), and the
    model's `dynamics` there. `free`: the chain is not held (least squares over its free rigid motions)."""
    n = state.positions.shape[0]
    z0 = jnp.zeros(6 * n, state.positions.dtype)
    stiffness = jax.jacfwd(lambda z: model.elastic_forces(_displaced(state, z)))(z0)  # -K (6N, 6N)
    _, jac0 = _rows(model, state)
    m = jac0.shape[0]
    kkt = jnp.block([[stiffness, jac0.T], [jac0, jnp.zeros((m, m), jac0.dtype)]])

    def residual(z, lam):
        s = _displaced(state, z)
        g, jac = _rows(model, s)
        x = s.positions
        load = jnp.concatenate([-jax.grad(model.loads.energy)(x, t), model.loads.bead_torques(x, t)], axis=None)
        return jnp.concatenate([model.elastic_forces(s) + load.reshape(-1) + jac.T @ lam, g])

    def chord(_, zl):
        r = -residual(zl[: 6 * n], zl[6 * n :])
        return zl + (jnp.linalg.lstsq(kkt, r)[0] if free else jnp.linalg.solve(kkt, r))

    zl = jax.lax.fori_loop(0, iterations, chord, jnp.zeros(6 * n + m, state.positions.dtype))
    final = _displaced(state, zl[: 6 * n])
    return final, model.dynamics(final, t)


def _rows(model, state):
    rows = model._constraint_rows(state.positions, state.orientations)
    return jnp.concatenate([r[1] for r in rows]), jnp.concatenate([r[2] for r in rows])


def _chain(n, *, ks=40.0, kb=10.0, kt=10.0, loads=None, level="free_drain", flow=None):
    return flexible_fiber(
        straight_positions(n, BOND),
        bead_radius=A,
        viscosity=ETA,
        stretch_stiffness=ks,
        bend_stiffness=kb,
        twist_stiffness=kt,
        hydrodynamics=level,
        flow=flow,
        loads=loads,
    )


def test_cantilever_converges_to_euler_bernoulli_at_second_order():
    """Clamped at bead 0, transverse force F at bead N-1 (δ/L = 1e-4): the end deflection is the discrete beam's
    F b² (M³/3 - M/12)/k_b (M = N - 1 bonds, bend springs at the bond midpoints), i.e. δ_EB (1 - 1/(4M²)) with
    δ_EB = F L³/(3B), L = (N-1) b (clamped centre to loaded centre), B = k_b b: second-order convergence (measured
    errors -3.1e-3, -6.9e-4, -1.6e-4, -4.0e-5 at N = 10, 20, 40, 80). The clamp's reaction balances the load."""
    kb = 10.0
    errors = []
    for n in (10, 20, 40, 80):
        length, stiffness = (n - 1) * BOND, kb * BOND
        force = 3 * stiffness * 1e-4 / length**2
        model, rest = _chain(n, kb=kb, loads=bead_loads([-1], n, force=[0.0, force, 0.0]))
        model = hold_ends(model, rest, first="clamped")
        state, d = static_state(model, rest)
        scale = force / (6 * np.pi * ETA * A)  # velocity of a bead pulled by F alone
        assert float(jnp.max(jnp.abs(d.velocities))) < 1e-5 * scale  # the dynamics is at rest there
        delta = float(state.positions[-1, 1] - rest.positions[-1, 1])
        theory = force * length**3 / (3 * stiffness)
        errors.append(delta / theory - 1)
        np.testing.assert_allclose(delta / theory - 1, -1 / (4 * (n - 1) ** 2), atol=5e-8)
        reaction, moment = d.forces["ends"][0], d.torques["ends"][0]
        np.testing.assert_allclose(reaction, [0.0, -force, 0.0], atol=1e-5 * force)
        arm = state.positions[-1] - state.positions[0]
        np.testing.assert_allclose(
            moment + jnp.cross(arm, jnp.asarray([0.0, force, 0.0])), 0.0, atol=1e-5 * force * length
        )
        assert float(jnp.max(jnp.abs(d.forces["ends"][1:]))) == 0.0  # the reaction acts on the clamped bead only
    rates = np.log2(np.asarray(errors[:-1]) / np.asarray(errors[1:]))
    assert np.all((rates > 1.9) & (rates < 2.2)), rates


def test_end_forces_stretch_every_bond_by_force_over_ks():
    """Forces ±F along the axis on the end beads of a free chain: every bond is F/k_s longer (1e-12 of F/k_s)."""
    n, ks, force = 8, 50.0, 0.3
    loads = bead_loads([0, -1], n, force=[[-force, 0, 0], [force, 0, 0]])
    model, rest = _chain(n, ks=ks, loads=loads)
    state, d = static_state(model, rest, free=True)
    bonds = np.linalg.norm(np.diff(np.asarray(state.positions), axis=0), axis=1)
    np.testing.assert_allclose(bonds - BOND, force / ks, rtol=1e-10)
    np.testing.assert_allclose(d.forces["stretch"][0], [force, 0, 0], rtol=1e-10, atol=1e-12)  # the bond pulls back


def test_release_relaxes_at_the_discrete_chain_rate():
    """Held stretched by ±F until t = 0.5 (a step profile), then released (free drain): the extension follows the
    exact linear chain, ẇ = -(k_s/6πηa) Λ w (Λ the path Laplacian), and decays late at its slowest rate
    λ_1 = (k_s/6πηa)·4 sin²(π/2N)."""
    n, ks, force = 6, 20.0, 0.2
    profile = StepProfile(jnp.asarray([0.5]), jnp.asarray([1.0, 0.0]))
    loads = bead_loads([0, -1], n, force=[[-force, 0, 0], [force, 0, 0]], profile=profile)
    model, rest = _chain(n, ks=ks, loads=loads)
    start, _ = static_state(model, rest, free=True)  # the loaded equilibrium (t < 0.5)
    ts = np.concatenate([[0.0, 0.5], 0.5 + np.linspace(1.0, 10.0, 10)])
    # one run up to the switch and one after it (as many saves: one compile), so that no step straddles the
    # discontinuity (across it the adaptive step leaves ~2e-5 relative error; diffrax would need `jump_ts`)
    loaded = jf.simulate(model, start, np.linspace(0.0, 0.5, 11), rtol=1e-9, atol=1e-11)
    held = jax.tree.map(lambda a: a[-1], loaded.ys)
    released = jf.simulate(model, held, ts[1:], rtol=1e-9, atol=1e-11)
    x = np.concatenate([np.asarray(loaded.ys.positions)[[0, -1]], np.asarray(released.ys.positions[1:])])
    np.testing.assert_allclose(x[1], x[0], atol=1e-9)  # at rest while loaded
    zeta = 6 * np.pi * ETA * A
    lap = np.diag(np.r_[1.0, 2 * np.ones(n - 2), 1.0]) - np.eye(n, k=1) - np.eye(n, k=-1)
    w0 = x[1, :, 0] - np.asarray(rest.positions)[:, 0]
    extension = x[:, -1, 0] - x[:, 0, 0] - (n - 1) * BOND
    exact = [(scipy.linalg.expm(-(ks / zeta) * lap * (t - 0.5)) @ w0) for t in ts[2:]]
    exact = np.asarray([w[-1] - w[0] for w in exact])
    np.testing.assert_allclose(extension[2:], exact, atol=1e-7 * extension[1])
    slowest = ks / zeta * 4 * np.sin(np.pi / (2 * n)) ** 2
    measured = np.log(extension[-3] / extension[-1]) / (ts[-1] - ts[-3])
    np.testing.assert_allclose(measured, slowest, rtol=1e-3)


@pytest.mark.parametrize("level", ["free_drain", "ft", "fts"])
def test_clamp_holds_position_and_orientation_in_shear(level):
    """A clamped end in simple shear (N = 5): its centre and frame stay put to 1e-10 over 20 time units while the
    fiber bends; the reaction is reported on the clamped bead."""
    model, rest = _chain(5, ks=200.0, kb=20.0, kt=20.0, level=level, flow=jf.simple_shear(1.0))
    turn = from_rotation_vector(jnp.asarray([0.0, 0.0, 0.4]))
    state = FiberState(rotate(turn, rest.positions), multiply(jnp.broadcast_to(turn, (5, 4)), rest.orientations))
    model = hold_ends(model, state, first="clamped")
    sol = jf.simulate(model, state, np.linspace(0.0, 20.0, 5))
    assert result_message(sol)[0]
    x0, q0 = np.asarray(sol.ys.positions[:, 0]), sol.ys.orientations[:, 0]
    np.testing.assert_allclose(x0, np.broadcast_to(state.positions[0], x0.shape), atol=1e-10)
    drift = to_rotation_vector(multiply(q0, conjugate(jnp.broadcast_to(state.orientations[0], q0.shape))))
    assert float(jnp.max(jnp.abs(drift))) < 1e-10
    tip = np.asarray(sol.ys.positions[:, -1])
    assert np.linalg.norm(tip[-1] - tip[0]) > 1e-3  # the shear bends it: the test is not vacuous
    d = model.diagnostics(jax.tree.map(lambda a: a[-1], sol.ys))
    assert float(jnp.linalg.norm(d["forces/ends"][0])) > 0 and float(jnp.max(jnp.abs(d["forces/ends"][1:]))) == 0


def test_pinned_end_turns_about_its_hinge_only():
    """A pinned first end (hinge e_z) under a tip force with components in and out of the plane: the end bead's
    centre stays put, its hinge axis stays along e_z, the fiber swings in the x–y plane about the pin."""
    n = 4
    loads = bead_loads([-1], n, force=[0.0, 2.0, 0.2])
    model, rest = _chain(n, ks=200.0, kb=20.0, kt=20.0, loads=loads)
    model = hold_ends(model, rest, first="pinned", first_axis=[0.0, 0.0, 1.0])
    sol = jf.simulate(model, rest, np.linspace(0.0, 20.0, 3))
    q0 = sol.ys.orientations[-1, 0]
    axis_body = model.ends.ends[0].axis_body
    np.testing.assert_allclose(rotate(q0, axis_body), [0.0, 0.0, 1.0], atol=1e-10)
    np.testing.assert_allclose(sol.ys.positions[:, 0], np.broadcast_to(rest.positions[0], (3, 3)), atol=1e-10)
    tip = np.asarray(sol.ys.positions[-1, -1])
    assert tip[1] > 1.0 and abs(tip[2]) < 0.5 * tip[1]  # swung towards +y, out of plane only by bending


def _uses_time(model, state):
    """Whether the compiled vector field reads its time argument."""
    jaxpr = jax.make_jaxpr(model.vector_field)(0.0, state).jaxpr
    t = jaxpr.invars[0]
    return any(v is t for eqn in jaxpr.eqns for v in eqn.invars)


def test_loads_and_ends_are_absent_from_the_program_unless_asked_for():
    """No loads, no held ends: the tree has neither and `hold_ends` with free ends changes nothing; a constant load
    leaves the time out of the program, a time profile brings it in."""
    model, rest = _chain(4)
    assert model.loads is None and model.ends is None
    assert hold_ends(model, rest) is model
    assert not _uses_time(model, rest)
    constant, _ = _chain(4, loads=bead_loads([-1], 4, force=[0.0, 1.0, 0.0]))
    assert not _uses_time(constant, rest)
    profile = StepProfile(jnp.asarray([1.0]), jnp.asarray([1.0, 0.0]))
    stepped, _ = _chain(4, loads=bead_loads([-1], 4, force=[0.0, 1.0, 0.0], profile=profile))
    assert _uses_time(stepped, rest)
    with pytest.raises(ValueError, match="needs the time"):
        stepped.dynamics(rest)


def test_held_end_needs_allowed_hold_and_beads():
    model, rest = _chain(2)
    with pytest.raises(ValueError, match="needs more than 2"):
        hold_ends(model, rest, first="clamped", last="tethered")
    with pytest.raises(ValueError, match="`first` must be"):
        hold_ends(model, rest, first="glued")
