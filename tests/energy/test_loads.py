"""Loads on chosen beads: forces as -grad of -s(t) F·x, torques added directly, time profiles, indices, dtypes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfiber.energy import SineProfile, StepProfile, bead_loads
from jaxfiber.forces import generalized_forces

X = jnp.asarray(np.random.default_rng(0).normal(size=(5, 3)))


def test_forces_are_minus_the_gradient_of_the_load_potential_on_the_chosen_beads():
    """beads [0, -1] with one force each: -grad U puts exactly those forces on beads 0 and 4, nothing elsewhere."""
    f = np.array([[1.0, 2.0, 3.0], [-0.5, 0.0, 0.25]])
    loads = bead_loads([0, -1], 5, force=f)
    assert loads.beads == (0, 4)
    forces = -jax.grad(loads.energy)(X)
    expected = np.zeros((5, 3))
    expected[[0, 4]] = f
    np.testing.assert_array_equal(forces, expected)
    np.testing.assert_allclose(loads.energy(X), -np.sum(np.asarray(X)[[0, 4]] * f), rtol=1e-15)


def test_torques_are_added_directly_and_have_no_potential():
    """A torque load is not an energy (no -grad term) but is the torque on its bead; one vector is shared."""
    loads = bead_loads([1, 3], 5, torque=[0.0, 0.0, 2.0])
    np.testing.assert_array_equal(loads.energy(X), 0.0)
    torques = loads.bead_torques(X)
    np.testing.assert_array_equal(np.asarray(torques)[[1, 3]], [[0, 0, 2.0], [0, 0, 2.0]])
    assert float(np.abs(np.asarray(torques)[[0, 2, 4]]).max()) == 0.0
    q = jnp.tile(jnp.asarray([1.0, 0, 0, 0]), (5, 1))
    _, t_energy = generalized_forces(lambda x, q: loads.energy(x), X, q)
    assert float(jnp.abs(t_energy).max()) == 0.0


def test_step_and_sine_profiles_scale_the_load_in_time():
    """steps: s = factors[k] after the k-th switch (a switch time belongs to the later piece); sine: sin(2πft + φ)."""
    steps = StepProfile(jnp.asarray([1.0, 2.0]), jnp.asarray([1.0, -2.0, 0.0]))
    values = [float(steps(t, jnp.float64)) for t in (0.0, 0.999, 1.0, 1.5, 2.0, 9.0)]
    assert values == [1.0, 1.0, -2.0, -2.0, 0.0, 0.0]
    sine = SineProfile(0.25, 0.5)
    np.testing.assert_allclose(sine(1.0, jnp.float64), np.sin(2 * np.pi * 0.25 + 0.5), rtol=1e-15)
    loads = bead_loads([2], 5, force=[0.0, 1.0, 0.0], profile=steps)
    np.testing.assert_allclose(-jax.grad(loads.energy)(X, 1.5)[2], [0.0, -2.0, 0.0])
    with pytest.raises(ValueError, match="needs the time"):
        loads.energy(X)


def test_dtype_in_is_dtype_out():
    loads = bead_loads([0], 5, force=[1.0, 0.0, 0.0], torque=[0.0, 1.0, 0.0], profile=SineProfile(1.0))
    x32 = X.astype(jnp.float32)
    assert jax.grad(loads.energy)(x32, 0.1).dtype == jnp.float32
    assert loads.bead_torques(x32, 0.1).dtype == jnp.float32


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(beads=[5], force=[1.0, 0, 0]), "out of range"),
        (dict(beads=[-6], force=[1.0, 0, 0]), "out of range"),
        (dict(beads=[1, -4], force=[1.0, 0, 0]), "loaded twice"),
        (dict(beads=[1, 2], force=[[1.0, 0, 0]] * 3), r"one per loaded bead \(2, 3\)"),
        (dict(beads=[1]), "needs a `force`"),
    ],
)
def test_bad_loads_raise_naming_the_problem(kwargs, match):
    with pytest.raises(ValueError, match=match):
        bead_loads(kwargs.pop("beads"), 5, **kwargs)


def test_step_profile_needs_one_more_factor_than_times():
    with pytest.raises(ValueError, match="one value more"):
        StepProfile(jnp.asarray([1.0]), jnp.asarray([1.0]))
