"""Imposed linear flows (jaxfiber/flow.py): values of the named flows, E and Ω of any gradient, checks, dtypes.

Conventions of docs/physics.md §2.1: $L_{ij} = \\partial u_i/\\partial x_j$, $E = (L + L^T)/2$,
$\\Omega_i = -\\tfrac12 \\varepsilon_{ijk} L_{jk}$ (half the vorticity).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxfiber.flow import LinearFlow, as_flow, planar_extension, quiescent, simple_shear, uniaxial_extension

TIGHT = 1e-14
POINTS = np.random.default_rng(0).normal(size=(6, 3))


def levi_civita():
    eps = np.zeros((3, 3, 3))
    for i, j, k in [(0, 1, 2), (1, 2, 0), (2, 0, 1)]:
        eps[i, j, k], eps[i, k, j] = 1.0, -1.0
    return eps


def test_simple_shear_velocity_vorticity_and_strain_rate():
    rate = 2.5
    flow = simple_shear(rate)
    x, y = POINTS[:, 0], POINTS[:, 1]
    expected = np.stack([rate * y, 0 * x, 0 * x], axis=1)  # u = γ̇ y e_x
    assert np.allclose(flow.velocity(POINTS), expected, atol=TIGHT)
    assert np.allclose(flow.angular_velocity, [0.0, 0.0, -rate / 2], atol=TIGHT)  # Ω = −γ̇/2 e_z
    e = np.asarray(flow.strain_rate)
    assert np.allclose(e, e.T, atol=0) and abs(np.trace(e)) < TIGHT
    assert np.allclose(e, (rate / 2) * np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]]), atol=TIGHT)


def test_planar_extension_values():
    rate = 0.7
    flow = planar_extension(rate)
    expected = rate * POINTS * np.array([1.0, -1.0, 0.0])  # u = ε̇ (x, −y, 0)
    assert np.allclose(flow.velocity(POINTS), expected, atol=TIGHT)
    assert np.allclose(flow.angular_velocity, 0, atol=0)
    assert np.allclose(flow.strain_rate, np.diag([rate, -rate, 0.0]), atol=TIGHT)


def test_uniaxial_extension_values():
    rate = 1.3
    flow = uniaxial_extension(rate)
    expected = rate * POINTS * np.array([1.0, -0.5, -0.5])  # u = ε̇ (x, −y/2, −z/2)
    assert np.allclose(flow.velocity(POINTS), expected, atol=TIGHT)
    assert np.allclose(flow.angular_velocity, 0, atol=0)
    assert np.allclose(flow.strain_rate, np.diag([rate, -rate / 2, -rate / 2]), atol=TIGHT)


def test_quiescent_is_zero():
    flow = quiescent()
    assert np.array_equal(flow.velocity(POINTS), np.zeros((6, 3)))
    assert np.array_equal(flow.velocity_gradient, np.zeros((3, 3)))


def test_any_traceless_gradient_velocity_strain_rate_and_angular_velocity():
    L = np.random.default_rng(1).normal(size=(3, 3))
    L -= np.trace(L) / 3 * np.eye(3)
    flow = LinearFlow(L)
    assert np.allclose(flow.velocity(POINTS), np.einsum("ij,nj->ni", L, POINTS), atol=TIGHT)  # u = L·x
    assert np.allclose(flow.strain_rate, (L + L.T) / 2, atol=TIGHT)
    assert np.allclose(flow.angular_velocity, -0.5 * np.einsum("ijk,jk->i", levi_civita(), L), atol=TIGHT)
    # Ω × x + E·x = L·x: the decomposition is complete
    rebuilt = np.cross(np.asarray(flow.angular_velocity), POINTS) + POINTS @ np.asarray(flow.strain_rate).T
    assert np.allclose(rebuilt, flow.velocity(POINTS), atol=1e-13)


def test_a_compressible_gradient_is_rejected_naming_it():
    L = np.diag([1.0, 1.0, -1.5])  # trace 0.5
    with pytest.raises(ValueError, match=r"`velocity_gradient` must be traceless") as err:
        LinearFlow(L)
    assert "0.5" in str(err.value)  # the trace is named
    with pytest.raises(ValueError, match="traceless"):
        as_flow(L, jnp.float64)


def test_bad_shape_and_non_finite_gradients_are_rejected():
    with pytest.raises(ValueError, match=r"`velocity_gradient` must have shape \(3, 3\)"):
        LinearFlow(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        LinearFlow(np.array([[0.0, np.nan, 0], [0, 0, 0], [0, 0, 0]]))


def test_round_off_trace_is_accepted_in_float32_and_float64():
    rng = np.random.default_rng(2)
    for _ in range(20):
        L = 1e3 * rng.normal(size=(3, 3))
        L -= np.trace(L) / 3 * np.eye(3)  # traceless to float64 round-off, large entries
        LinearFlow(L)
        LinearFlow(L.astype(np.float32), dtype=jnp.float32)  # traceless to float32 round-off only


def test_dtype_follows_the_input_or_the_argument():
    assert simple_shear(1.0).velocity_gradient.dtype == jnp.float64  # x64 on in the tests
    assert simple_shear(np.float32(1.0)).velocity_gradient.dtype == jnp.float32
    for make in (simple_shear, planar_extension, uniaxial_extension):
        flow = make(2.0, dtype=jnp.float32)
        assert flow.velocity_gradient.dtype == jnp.float32
        assert flow.velocity(POINTS.astype(np.float32)).dtype == jnp.float32
        assert flow.strain_rate.dtype == jnp.float32 and flow.angular_velocity.dtype == jnp.float32
    assert quiescent(jnp.float32).velocity_gradient.dtype == jnp.float32
    assert LinearFlow(np.zeros((3, 3), np.float32)).velocity_gradient.dtype == jnp.float32
    down = simple_shear(2.0).astype(jnp.float32)
    assert down.velocity_gradient.dtype == jnp.float32 and float(down.velocity_gradient[0, 1]) == 2.0


def test_as_flow_accepts_none_a_flow_or_a_gradient_in_the_given_dtype():
    assert np.array_equal(as_flow(None, jnp.float32).velocity_gradient, np.zeros((3, 3)))
    assert as_flow(None, jnp.float32).velocity_gradient.dtype == jnp.float32
    shear = as_flow(simple_shear(3.0), jnp.float32)
    assert shear.velocity_gradient.dtype == jnp.float32 and float(shear.velocity_gradient[0, 1]) == 3.0
    L = np.array([[0.0, 1.0, 0], [0, 0, 0], [0, 0, 0]])
    assert np.array_equal(as_flow(L, jnp.float64).velocity_gradient, L)


def test_flows_can_be_built_from_a_traced_rate():
    """Under jit the trace check is skipped (no concrete values) and the flow is still built."""
    u = jax.jit(lambda rate: simple_shear(rate).velocity(POINTS))(2.0)
    assert np.allclose(u[:, 0], 2.0 * POINTS[:, 1], atol=TIGHT) and np.allclose(u[:, 1:], 0, atol=0)
    du = jax.grad(lambda rate: planar_extension(rate).velocity(POINTS).sum())(1.0)
    assert float(du) == pytest.approx(np.sum(POINTS[:, 0] - POINTS[:, 1]), rel=1e-12)
