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
