"""Bad input to `solve_mobility` / `rigid_body_response` raises `ValueError` naming the argument and
the bad value.

Shape problems are caught at trace time; value problems (non-finite, non-positive) with concrete
inputs are plain Python `ValueError`s, and under `jit` become `eqx.EquinoxRuntimeError`s (CPU).
"""

import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf

X = np.array([[0.0, 0.0, 0.0], [2.5, 0.0, 0.0], [5.0, 0.5, 0.0], [7.0, 1.5, 0.3], [9.0, 2.0, 1.0]])
GOOD = {"bead_radius": 1.0, "viscosity": 1.0, "hydrodynamics": "free_drain"}


def _solve(x=X, forces=None, torques=None, **kwargs):
    return jf.solve_mobility(x, forces, torques, **{**GOOD, **kwargs})


def _rigid(x=X, **kwargs):
    return jf.rigid_body_response(x, **{**GOOD, **kwargs})


ENTRY_POINTS = {"solve_mobility": _solve, "rigid_body_response": _rigid}
entry = pytest.mark.parametrize("call", sorted(ENTRY_POINTS))


@entry
def test_no_beads(call):
    with pytest.raises(ValueError, match=re.escape("`positions` holds no beads (shape (0, 3))")):
        ENTRY_POINTS[call](x=np.zeros((0, 3)))


@entry
@pytest.mark.parametrize("bad", (np.nan, np.inf, -np.inf))
def test_non_finite_positions_name_the_bead_and_component(call, bad):
    x = X.copy()
    x[3, 1] = bad
    with pytest.raises(
        ValueError,
        match=re.escape("`positions` must be finite; non-finite entries at (bead, component) [[3, 1]]"),
    ):
        ENTRY_POINTS[call](x=x)


@entry
@pytest.mark.parametrize("shape", ((5, 2), (3,), (2, 5, 3), (5, 4)))
def test_wrong_position_shape(call, shape):
    with pytest.raises(
        ValueError,
        match=re.escape(f"`positions` must have shape (n_beads, 3) (units of length), got {shape}"),
    ):
        ENTRY_POINTS[call](x=np.zeros(shape))


@entry
@pytest.mark.parametrize("name", ("bead_radius", "viscosity"))
@pytest.mark.parametrize("value", (0.0, -1.5, np.nan, np.inf))
def test_non_positive_or_non_finite_radius_and_viscosity(call, name, value):
    with pytest.raises(
        ValueError,
        match=rf"`{name}` must be a finite positive number .*got {re.escape(repr(value))}",
    ):
        ENTRY_POINTS[call](**{name: value})


@entry
@pytest.mark.parametrize("name", ("bead_radius", "viscosity"))
def test_non_scalar_radius_and_viscosity(call, name):
    with pytest.raises(ValueError, match=re.escape(f"`{name}` must be a scalar") + r".*got shape \(2,\)"):
        ENTRY_POINTS[call](**{name: np.array([1.0, 2.0])})


@entry
def test_velocity_gradient_with_trace(call):
    grad_u = np.diag([1.0, 0.5, 0.0])
    with pytest.raises(ValueError, match=r"`velocity_gradient` must be traceless .*got trace 1\.5"):
        ENTRY_POINTS[call](velocity_gradient=grad_u)


@entry
def test_velocity_gradient_wrong_shape_or_non_finite(call):
    with pytest.raises(
        ValueError,
        match=re.escape("`velocity_gradient` must have shape (3, 3)") + r".*got \(2, 2\)",
    ):
        ENTRY_POINTS[call](velocity_gradient=np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"`velocity_gradient` must be finite, got .*nan"):
        ENTRY_POINTS[call](velocity_gradient=np.array([[0.0, np.nan, 0], [0, 0, 0], [0, 0, 0]]))


@pytest.mark.parametrize("name", ("forces", "torques"))
@pytest.mark.parametrize("shape", ((4, 3), (6, 3), (5,), (5, 2)))
def test_forces_and_torques_must_match_positions(name, shape):
    with pytest.raises(
        ValueError,
        match=re.escape(f"`{name}` must have shape (5, 3) to match `positions`") + rf".*got {re.escape(str(shape))}",
    ):
        _solve(**{name: np.ones(shape)})


@pytest.mark.parametrize("name", ("forces", "torques"))
def test_non_finite_forces_and_torques(name):
    bad = np.ones((5, 3))
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match=f"`{name}` must be finite"):
        _solve(**{name: bad})


@pytest.mark.parametrize("name", ("force", "torque"))
def test_rigid_body_load_shape_and_finiteness(name):
    with pytest.raises(ValueError, match=re.escape(f"`{name}` must have shape (3,)") + r".*got \(5, 3\)"):
        _rigid(**{name: np.ones((5, 3))})
    with pytest.raises(ValueError, match=f"`{name}` must be finite"):
        _rigid(**{name: np.array([1.0, np.inf, 0.0])})


@entry
def test_unknown_hydrodynamics_string_suggests_the_closest_level(call):
    """'fst' is one edit from both 'ft' (deletion) and 'fts' (transposition); difflib currently
    suggests 'ft'."""
    with pytest.raises(
        ValueError,
        match=r"`hydrodynamics` must be one of \['free_drain', 'ft', 'fts'\].*"
        r"got 'fst'\. Did you mean 'fts?'\?$",
    ):
        ENTRY_POINTS[call](hydrodynamics="fst")
    with pytest.raises(ValueError, match=r"got 'free-drain'\. Did you mean 'free_drain'\?$"):
        ENTRY_POINTS[call](hydrodynamics="free-drain")


@entry
@pytest.mark.parametrize("bad", ("lubrication", 3, None))
def test_unknown_hydrodynamics_without_close_match(call, bad):
    with pytest.raises(ValueError, match=rf"`hydrodynamics` must be one of .*got {re.escape(repr(bad))}\.$"):
        ENTRY_POINTS[call](hydrodynamics=bad)


def test_non_finite_positions_under_jit_raise_at_run_time():
    """Under jit the value check becomes eqx.error_if: the run raises EquinoxRuntimeError naming
    `positions`, and good positions pass through the same compiled function."""
    f = eqx.filter_jit(lambda x: _solve(x=x).velocities)
    np.testing.assert_allclose(f(X), np.zeros_like(X), atol=0)
    with pytest.raises(eqx.EquinoxRuntimeError, match="`positions` must be finite"):
        jax.block_until_ready(f(jnp.asarray(X).at[1, 2].set(jnp.nan)))


def test_non_positive_radius_under_jit_raises_at_run_time():
    f = eqx.filter_jit(lambda a: _solve(forces=np.ones((5, 3)), bead_radius=a).velocities)
    assert np.all(np.isfinite(f(jnp.asarray(1.0))))
    with pytest.raises(eqx.EquinoxRuntimeError, match="`bead_radius` must be finite and > 0"):
        jax.block_until_ready(f(jnp.asarray(-1.0)))


SHEAR = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
FD_STEP = 1e-6  # central differences in float64: error ~ h² · |f'''| + eps/h ~ 1e-10
FD_RTOL = 1e-7


def _velocity_of_gradient(call, level="fts"):
    """The entry point's velocity output as a function of the velocity gradient alone."""
    if call == "solve_mobility":
        return lambda grad_u: _solve(forces=np.ones((5, 3)), velocity_gradient=grad_u, hydrodynamics=level).velocities
    return lambda grad_u: _rigid(velocity_gradient=grad_u, hydrodynamics=level).velocity


@entry
@pytest.mark.parametrize(
    "grad_u",
    (np.diag([1.0, 0.5, 0.0]), np.array([[0.0, np.nan, 0], [0, 0, 0], [0, 0, 0]])),
    ids=("trace", "nan"),
)
def test_bad_velocity_gradient_under_jit_raises_at_run_time(call, grad_u):
    """A traced velocity gradient is checked by `eqx.error_if` at the entry point: under `jax.jit` too (an
    XlaRuntimeError carrying the message), not finite numbers for a compressible flow; a good one passes through
    the same compiled function."""
    velocity = _velocity_of_gradient(call, level="free_drain")
    message = r"`velocity_gradient` must be finite and traceless \(incompressible flow\); subtract trace/3"
    with pytest.raises(eqx.EquinoxRuntimeError, match=message):
        jax.block_until_ready(eqx.filter_jit(velocity)(jnp.asarray(grad_u)))
    compiled = jax.jit(velocity)
    with pytest.raises(Exception, match=message):
        jax.block_until_ready(compiled(jnp.asarray(grad_u)))
    np.testing.assert_allclose(compiled(jnp.asarray(SHEAR)), velocity(SHEAR), rtol=1e-13, atol=1e-15)


@entry
def test_eager_velocity_gradient_check_still_names_the_trace_and_the_way_out(call):
    with pytest.raises(ValueError, match=r"must be traceless .*got trace 1\.5 .*subtract trace/3 from the diagonal"):
        _velocity_of_gradient(call)(np.diag([1.0, 0.5, 0.0]))


@entry
def test_grad_and_vmap_over_a_good_velocity_gradient_still_work(call):
    """The run-time check leaves derivatives alone: `jax.grad` w.r.t. L equals central differences along a
    traceless direction (FTS, where L reaches the stresslets), and `jax.vmap` over gradients equals a loop."""
    velocity = _velocity_of_gradient(call)
    weights = np.random.default_rng(13).normal(size=np.shape(velocity(SHEAR)))
    scalar = lambda grad_u: jnp.sum(jnp.asarray(weights) * velocity(grad_u))
    grad = jax.jit(jax.grad(scalar))(jnp.asarray(SHEAR))
    direction = np.array([[0.3, -0.7, 0.2], [0.5, -0.1, 0.4], [-0.6, 0.8, -0.2]])  # trace 0
    fd = (scalar(SHEAR + FD_STEP * direction) - scalar(SHEAR - FD_STEP * direction)) / (2 * FD_STEP)
    assert float(jnp.sum(grad * direction)) == pytest.approx(float(fd), rel=FD_RTOL)
    batch = np.stack([SHEAR, 2.0 * SHEAR.T, np.diag([1.0, -1.0, 0.0])])
    np.testing.assert_allclose(
        jax.vmap(velocity)(jnp.asarray(batch)), np.stack([velocity(b) for b in batch]), rtol=1e-12, atol=1e-14
    )
