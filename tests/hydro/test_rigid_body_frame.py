"""Rigid fibers in their body frame: the precomputed response equals the direct mobility solve.

`RigidFiber.response` (body-frame path: one solve for 11 unit inputs at build time, turned with the body at each
state) against `RigidFiber.direct_response` (`hydrodynamics.rigid_body` at the lab positions) at random
orientations and centres, every level, simple shear and a general traceless velocity gradient, with and without
a body force; viscosity scaling, gradients, compilation and dtype.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.dynamics._build import rigid_fiber
from jaxfiber.geometry._quaternion import from_rotation_vector
from jaxfiber.geometry._shapes import helix_positions
from jaxfiber.geometry._states import RigidState

A = 0.8
ETA = 1.7
LEVELS = ("free_drain", "ft", "fts")
FIELDS = ("velocity", "angular_velocity", "stresslet", "bead_forces", "bead_torques", "bead_stresslets")
RTOL = 1e-12  # float64, relative to the largest entry of each field


def _general_gradient():
    """A traceless velocity gradient with every component non-zero (strain and rotation along no axis)."""
    g = np.random.default_rng(7).normal(size=(3, 3))
    return g - np.trace(g) / 3 * np.eye(3)


FLOWS = {"simple_shear": lambda: jf.simple_shear(1.3), "general": lambda: jf.LinearFlow(_general_gradient())}


def _body():
    """An irregular rigid body (a helix with jittered beads, 7 beads): no symmetry hides a wrong rotation."""
    x = helix_positions(7, 2 * A, 1.5 * A, 6 * A)
    return x + np.random.default_rng(1).normal(size=x.shape) * 0.1 * A


def _random_states(count, seed=0):
    rng = np.random.default_rng(seed)
    return RigidState(
        jnp.asarray(rng.normal(size=(count, 3)) * 10 * A),
        from_rotation_vector(jnp.asarray(rng.normal(size=(count, 3)) * 2.0)),
    )


@eqx.filter_jit
def _both(model, states):
    """(body-frame, direct) results mapped over states."""
    return jax.vmap(model.response)(states), jax.vmap(model.direct_response)(states)


def _assert_same(fast, direct, rtol=RTOL):
    for name in FIELDS:
        f, d = np.asarray(getattr(fast, name)), np.asarray(getattr(direct, name))
        assert f.shape == d.shape and f.dtype == d.dtype, name
        scale = np.abs(d).max()
        np.testing.assert_allclose(f, d, rtol=0, atol=rtol * scale + 1e-300, err_msg=name)


@pytest.mark.parametrize("body_force", [None, (0.3, -1.0, 0.2)], ids=["no_body_force", "body_force"])
@pytest.mark.parametrize("flow", list(FLOWS))
@pytest.mark.parametrize("level", LEVELS)
def test_body_frame_response_equals_direct_solve(level, flow, body_force):
    """Bead velocities (rigid motion), forces, torques, stresslets and the particle stresslet: 1e-12 relative at
    six random orientations and centres (measured ≤ 3e-15)."""
    model, _ = rigid_fiber(
        _body(), bead_radius=A, viscosity=ETA, flow=FLOWS[flow](), hydrodynamics=level, body_force=body_force
    )
    assert model.body_response is not None
    fast, direct = _both(model, _random_states(6))
    _assert_same(fast, direct)
    if level == "ft":
        assert not np.any(np.asarray(fast.bead_stresslets))
    else:
        assert np.abs(np.asarray(fast.stresslet)).max() > 0


def test_quiescent_body_force_only_and_vector_field():
    """No flow, body force only (sedimentation): same motion; the vector fields agree too."""
    model, _ = rigid_fiber(_body(), bead_radius=A, viscosity=ETA, hydrodynamics="fts", body_force=(0.0, -2.0, 0.5))
    states = _random_states(4, seed=3)
    fast, direct = _both(model, states)
    _assert_same(fast, direct)
    direct_model = eqx.tree_at(lambda m: m.body_response, model, None)
    vf = eqx.filter_jit(jax.vmap(lambda m, s: m.vector_field(0.0, s), in_axes=(None, 0)))
    a, b = vf(model, states), vf(direct_model, states)
    np.testing.assert_allclose(a.center, b.center, rtol=0, atol=RTOL * np.abs(b.center).max())
    np.testing.assert_allclose(a.orientation, b.orientation, rtol=0, atol=RTOL * np.abs(b.orientation).max())


def test_direct_path_flag_and_scene_default():
    """`body_frame=False` builds the direct model; `rigid_fiber` and rigid scenes precompute by default."""
    direct, _ = rigid_fiber(_body(), bead_radius=A, viscosity=ETA, body_frame=False)
    assert direct.body_response is None
    model = direct.with_body_response()
    assert model.body_response.bead_forces.shape == (11, 7, 3)
    scene_model = jf.scene.build(
        jf.scene.scene_from_dict(
            {"fiber": {"model": "rigid", "n_beads": 4}, "time": {"duration": 1.0, "save_interval": 0.5}}
        )
    ).model
    assert isinstance(scene_model, jf.RigidFiber) and scene_model.body_response is not None


def test_viscosity_is_applied_at_run_time_and_radius_needs_a_recompute():
    """The stored response is per unit viscosity: a new viscosity (`eqx.tree_at`) stays exact without
    recomputing. A new bead radius changes the body's hydrodynamics: `with_body_response` recomputes it."""
    model, _ = rigid_fiber(
        _body(), bead_radius=A, viscosity=ETA, flow=FLOWS["general"](), hydrodynamics="fts", body_force=(0.1, 0.2, -0.3)
    )
    states = _random_states(3, seed=5)
    thicker = eqx.tree_at(lambda m: m.viscosity, model, jnp.asarray(4.2))
    _assert_same(*_both(thicker, states))
    bigger = eqx.tree_at(lambda m: m.bead_radius, model, jnp.asarray(1.1 * A))
    stale, direct = _both(bigger, states)
    assert np.abs(np.asarray(stale.stresslet - direct.stresslet)).max() > 1e-6 * np.abs(direct.stresslet).max()
    _assert_same(*_both(bigger.with_body_response(), states))


@pytest.mark.parametrize("level", ["free_drain", "fts"])
def test_gradients_through_a_traced_build_match_the_direct_path(level):
    """Building inside `jax.grad` (traced bead radius and viscosity): derivatives of the velocity, angular
    velocity and particle stresslet equal those of the direct path (1e-9 relative)."""
    state = jax.tree.map(lambda v: v[0], _random_states(1, seed=9))

    def outputs(params, body_frame):
        a, eta = params
        model, _ = rigid_fiber(
            _body(),
            bead_radius=a,
            viscosity=eta,
            flow=FLOWS["general"](),
            hydrodynamics=level,
            body_force=(0.3, -1.0, 0.2),
            body_frame=body_frame,
        )
        r = model.response(state)
        return jnp.concatenate([r.velocity, r.angular_velocity, r.stresslet.reshape(-1)])

    params = (jnp.asarray(A), jnp.asarray(ETA))
    fast = jax.jit(jax.jacfwd(lambda p: outputs(p, True)))(params)
    direct = jax.jit(jax.jacfwd(lambda p: outputs(p, False)))(params)
    for f, d in zip(fast, direct, strict=True):
        assert np.abs(np.asarray(d)).max() > 0
        np.testing.assert_allclose(f, d, rtol=0, atol=1e-9 * np.abs(np.asarray(d)).max())


def test_new_values_do_not_retrace():
    """One compiled right-hand side serves every bead radius, viscosity and shear rate (values only)."""

    @eqx.filter_jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def step(model, state):
        return model.vector_field(0.0, state)

    for a, eta, rate in [(A, ETA, 1.0), (1.1 * A, 0.4, 2.0), (0.9 * A, 3.0, 0.5)]:
        model, state = rigid_fiber(
            _body(), bead_radius=a, viscosity=eta, flow=jf.simple_shear(rate), hydrodynamics="ft"
        )
        step(model, state)


def test_float32_model_runs_in_float32():
    """float32 in → float32 out (stored response, result, vector field, a short simulation), close to float64."""

    def build(dtype):
        return rigid_fiber(
            _body(),
            bead_radius=A,
            viscosity=ETA,
            flow=jf.simple_shear(1.0, dtype=dtype),
            hydrodynamics="fts",
            body_force=(0.0, -1.0, 0.0),
            dtype=dtype,
        )

    model, state = build(jnp.float32)
    assert all(leaf.dtype == jnp.float32 for leaf in jax.tree.leaves(model.body_response))
    states = jax.tree.map(lambda v: v.astype(jnp.float32), _random_states(2, seed=4))
    fast = _both(model, states)[0]
    assert all(getattr(fast, name).dtype == jnp.float32 for name in FIELDS)
    d = eqx.filter_jit(lambda m, s: m.vector_field(0.0, s))(model, state)
    assert d.center.dtype == jnp.float32 and d.orientation.dtype == jnp.float32
    model64, _ = build(jnp.float64)
    ref = _both(model64, _random_states(2, seed=4))[0]
    for name in ("velocity", "angular_velocity", "stresslet"):
        r = np.asarray(getattr(ref, name))
        np.testing.assert_allclose(getattr(fast, name), r, rtol=0, atol=1e-4 * np.abs(r).max(), err_msg=name)
    sol = jf.simulate(model, state, jnp.linspace(0, 1.0, 3, dtype=jnp.float32), rtol=1e-5, atol=1e-6)
    assert sol.ys.center.dtype == jnp.float32 and np.all(np.isfinite(np.asarray(sol.ys.orientation)))
