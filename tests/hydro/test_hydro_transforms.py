"""JAX transformations of the hydrodynamics: jit, vmap, grad (vs central finite differences) and
dtype preservation."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf

RTOL_TRANSFORM = 1e-12  # jit / vmap vs plain calls: same arithmetic up to XLA fusion (float64)
# Central differences with h = 1e-5: truncation ~h^2 f''' ~ 1e-10, round-off ~eps/h ~ 1e-11.
FD_RTOL = 1e-6
# float32 results vs float64 (Cholesky of a modestly conditioned 11N matrix in float32).
F32_RTOL = 1e-4
LEVELS = ("free_drain", "ft", "fts")
A, ETA = 1.0, 0.8
# Diagonal entries exactly representable in float32, so the gradient stays traceless after a
# cast to float32 (see test_float32_general_traceless_velocity_gradient_is_accepted).
GRAD_U = np.array([[0.125, 0.9, 0.0], [0.3, -0.375, 0.2], [0.0, -0.5, 0.25]])


def _batch(n=6, batch=3, seed=0):
    """`batch` random configurations of `n` beads, each with an overlapping pair; forces and
    torques."""
    rng = np.random.default_rng(seed)
    xs = rng.uniform(-2.5, 2.5, (batch, n, 3))
    xs[:, 1] = xs[:, 0] + np.array([1.1, -0.6, 0.2])  # overlap (r ≈ 1.27 < 2a)
    return xs, rng.normal(size=(n, 3)), rng.normal(size=(n, 3))


XS, F, T = _batch()


def _solve(x, level):
    return jf.solve_mobility(x, F, T, bead_radius=A, viscosity=ETA, velocity_gradient=GRAD_U, hydrodynamics=level)


def _rigid(x, level):
    return jf.rigid_body_response(
        x,
        bead_radius=A,
        viscosity=ETA,
        velocity_gradient=GRAD_U,
        hydrodynamics=level,
        force=np.array([0.2, -0.5, 0.1]),
        torque=np.array([0.0, 0.3, -0.2]),
    )


def _assert_trees_close(a, b, rtol):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        y = np.asarray(y)
        np.testing.assert_allclose(np.asarray(x), y, rtol=0, atol=rtol * max(np.abs(y).max(), 1e-300))


_JITTED = {}


def _jitted(fn, level):
    """One compiled single-configuration callable per (function, level), shared by the tests of
    this module."""
    key = (fn.__name__, level)
    if key not in _JITTED:
        _JITTED[key] = jax.jit(lambda x: fn(x, level))
    return _JITTED[key]


@pytest.mark.parametrize("fn", (_solve, _rigid), ids=("solve_mobility", "rigid_body_response"))
@pytest.mark.parametrize("level", LEVELS)
def test_jit_of_vmap_over_configurations_equals_single_calls(fn, level):
    """jit(vmap(f))(batch) equals [jit(f)(x) for x in batch], leaf by leaf to 1e-12 relative to
    each leaf's largest entry (the batch holds 3 different configurations, so a broadcasting
    mistake would show)."""
    batched = jax.jit(jax.vmap(lambda x: fn(x, level)))(jnp.asarray(XS))
    singles = [_jitted(fn, level)(XS[i]) for i in range(XS.shape[0])]
    stacked = jax.tree.map(lambda *leaves: jnp.stack(leaves), *singles)
    _assert_trees_close(batched, stacked, RTOL_TRANSFORM)
    spread = np.abs(np.asarray(jax.tree.leaves(batched)[0])[1:] - np.asarray(jax.tree.leaves(batched)[0])[:1])
    assert spread.max() > 1e-3  # the configurations really differ


@pytest.mark.parametrize("fn", (_solve, _rigid), ids=("solve_mobility", "rigid_body_response"))
def test_jit_equals_plain_call(fn):
    """A plain (eager) call, which validates inputs in Python, equals the jitted call (validation
    by eqx.error_if), to 1e-12 relative (free-drain level: the validation layer is the same for
    every level, and eager FT/FTS calls cost seconds of per-primitive compilation)."""
    _assert_trees_close(fn(XS[0], "free_drain"), _jitted(fn, "free_drain")(XS[0]), RTOL_TRANSFORM)


def _loss(fn, level):
    """A scalar of the whole solution: Σ|U|² + Σ|Ω|² + Σ|S|² (solve) or |V|² + |ω|² + |S_p|² +
    Σ|F^H|² (rigid)."""
    keys = (
        ("velocities", "angular_velocities", "stresslets")
        if fn is _solve
        else ("velocity", "angular_velocity", "stresslet", "bead_forces")
    )

    def loss(x):
        res = fn(x, level)  # one solve, several outputs
        return sum(jnp.sum(getattr(res, k) ** 2) for k in keys)

    return loss


# The rigid body is differentiated at the FTS level only (the FT rigid body shares its code
# path, and each gradient compilation costs seconds).
GRAD_CASES = [(_solve, level) for level in LEVELS] + [(_rigid, "fts")]
GRAD_IDS = [f"solve-{level}" for level in LEVELS] + ["rigid-fts"]


@pytest.mark.parametrize(("fn", "level"), GRAD_CASES, ids=GRAD_IDS)
def test_position_gradient_matches_central_differences(fn, level):
    """jax.grad of the solution loss w.r.t. positions vs central differences along 3 random
    directions (float64), at a configuration with overlaps: agreement to 1e-6 relative. At a
    configuration with a pair exactly at r = 2a (and the self pairs, d = 0, present in every
    matrix) the gradient is finite."""
    value_and_grad = jax.jit(jax.value_and_grad(_loss(fn, level)))
    loss = lambda y: value_and_grad(y)[0]  # reuse the one compiled function
    x = jnp.asarray(XS[1])
    _, g = value_and_grad(x)
    rng = np.random.default_rng(11)
    h = 1e-5
    for _ in range(3):
        v = jnp.asarray(rng.normal(size=x.shape))
        fd = (loss(x + h * v) - loss(x - h * v)) / (2 * h)
        np.testing.assert_allclose(jnp.vdot(g, v), fd, rtol=FD_RTOL)
    contact = x.at[2].set(x[3] + jnp.array([0.0, 2.0 * A, 0.0]))
    _, g_contact = value_and_grad(contact)
    assert np.all(np.isfinite(g_contact))
    assert np.abs(g_contact).max() > 0


def test_gradient_is_finite_for_coincident_beads_at_ft_level():
    """Two distinct beads at the same position (pair displacement d = 0): the FT solve and its
    position gradient are finite (NaN-safe geometry), and the two beads move together (velocities
    equal to 1e-14 relative)."""
    x = jnp.asarray(XS[2]).at[4].set(XS[2][1])
    loss = _loss(_solve, "ft")
    assert np.all(np.isfinite(jax.jit(jax.grad(loss))(x)))
    u = np.asarray(jax.jit(lambda x: _solve(x, "ft").velocities)(x))
    # identical mobility rows => identical velocities
    np.testing.assert_allclose(u[4], u[1], rtol=0, atol=1e-14 * np.abs(u).max())


@pytest.mark.parametrize("fn", (_solve, _rigid), ids=("solve_mobility", "rigid_body_response"))
@pytest.mark.parametrize("level", LEVELS)
def test_float32_inputs_give_float32_outputs(fn, level):
    """float32 positions, loads, flow, radius and viscosity in ⇒ every result leaf float32 (under
    jit, where the dtype is fixed at trace time), within 1e-4 of the float64 result."""
    f32 = lambda v: np.asarray(v, np.float32)
    if fn is _solve:
        call = lambda x, f, t, grad_u, a, eta: jf.solve_mobility(
            x, f, t, bead_radius=a, viscosity=eta, velocity_gradient=grad_u, hydrodynamics=level
        )
        res32 = jax.jit(call)(f32(XS[0]), f32(F), f32(T), f32(GRAD_U), f32(A), f32(ETA))
    else:
        call = lambda x, grad_u, a, eta, force, torque: jf.rigid_body_response(
            x,
            bead_radius=a,
            viscosity=eta,
            velocity_gradient=grad_u,
            hydrodynamics=level,
            force=force,
            torque=torque,
        )
        res32 = jax.jit(call)(f32(XS[0]), f32(GRAD_U), f32(A), f32(ETA), f32([0.2, -0.5, 0.1]), f32([0.0, 0.3, -0.2]))
    for leaf in jax.tree.leaves(res32):
        assert leaf.dtype == jnp.float32, leaf.dtype
    _assert_trees_close(res32, _jitted(fn, level)(XS[0]), F32_RTOL)


def test_float32_positions_with_python_scalars_stay_float32():
    """Plain call: Python-float radius/viscosity and a float64 NumPy velocity gradient and forces
    do not promote float32 positions (free-drain level; the canonicalisation at the API boundary
    is shared by all levels)."""
    res = jf.solve_mobility(
        XS[0].astype(np.float32),
        F,
        T,
        bead_radius=A,
        viscosity=ETA,
        velocity_gradient=GRAD_U,
        hydrodynamics="free_drain",
    )
    assert {leaf.dtype for leaf in jax.tree.leaves(res)} == {jnp.dtype(jnp.float32)}


@pytest.mark.parametrize("hydro", (jf.FreeDrain(), jf.ForceTorque(), jf.ForceTorqueStresslet()), ids=LEVELS)
def test_float32_matrices_and_matrix_free_apply_stay_float32(hydro):
    """Dense matrix and matrix-free mat-vec keep float32 (and agree to 1e-5 relative in float32)."""
    x32 = jnp.asarray(XS[0], jnp.float32)
    v32 = jnp.ones(hydro.n_per_bead * x32.shape[0], jnp.float32)
    m = eqx.filter_jit(lambda h, x: h.matrix(x, jnp.float32(A), jnp.float32(ETA)))(hydro, x32)
    mv = eqx.filter_jit(lambda h, x, v: h.apply(x, v, jnp.float32(A), jnp.float32(ETA)))(hydro, x32, v32)
    assert m.dtype == jnp.float32 and mv.dtype == jnp.float32
    np.testing.assert_allclose(mv, m @ v32, rtol=0, atol=1e-5 * float(jnp.abs(m @ v32).max()))


def test_float32_general_traceless_velocity_gradient_is_accepted():
    """A velocity gradient traceless to float64 round-off (diag 0.1, −0.4, 0.3) with float32
    positions must be accepted (its float32 trace, 7e-9, is round-off, ~eps32·|L|), and the
    result must be float32."""
    grad_u = np.array([[0.1, 0.9, 0.0], [0.3, -0.4, 0.2], [0.0, -0.5, 0.3]])
    res = jf.solve_mobility(
        XS[0].astype(np.float32),
        None,
        None,
        bead_radius=A,
        viscosity=ETA,
        velocity_gradient=grad_u,
        hydrodynamics="ft",
    )
    assert res.velocities.dtype == jnp.float32
