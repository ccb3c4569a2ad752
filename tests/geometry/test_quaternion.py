"""Unit quaternions (jaxfiber/geometry/_quaternion.py): algebra, matrices, rotation vectors, the NumPy twin.

The oracle is SciPy's `Rotation` (scalar-last quaternions, its own code path) and closed forms written here.
float64 comes from tests/conftest.py; float32 is tested by passing float32 inputs.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxfiber.geometry._quaternion import (
    conjugate,
    from_matrix,
    from_rotation_vector,
    host_conjugate,
    host_from_axis_angle,
    host_multiply,
    host_to_matrix,
    multiply,
    normalize,
    rotate,
    to_matrix,
    to_rotation_vector,
)

TIGHT = 1e-13

# One compiled program per helper and shape (eager jnp would compile every primitive separately: slow to start).
j_multiply, j_conjugate, j_normalize = jax.jit(multiply), jax.jit(conjugate), jax.jit(normalize)
j_to_matrix, j_rotate = jax.jit(to_matrix), jax.jit(rotate)
j_from_rv, j_to_rv = jax.jit(from_rotation_vector), jax.jit(to_rotation_vector)
j_jac_to_rv, j_jac_from_rv = jax.jit(jax.jacobian(to_rotation_vector)), jax.jit(jax.jacobian(from_rotation_vector))


def random_quaternions(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def scipy_rotation(q):
    """SciPy rotation of scalar-first quaternions."""
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def same_up_to_sign(a, b, atol=TIGHT):
    a, b = np.asarray(a), np.asarray(b)
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return np.allclose(a, sign * b, atol=atol, rtol=0)


# --- algebra -------------------------------------------------------------------------------------------------------


def test_multiply_composes_rotations_like_scipy():
    p, q = random_quaternions(5, 1), random_quaternions(5, 2)
    expected = (scipy_rotation(p) * scipy_rotation(q)).as_matrix()  # apply q first, then p
    got = np.asarray(j_to_matrix(j_multiply(jnp.asarray(p), jnp.asarray(q))))
    assert np.allclose(got, expected, atol=TIGHT)


def test_multiply_is_associative_and_has_identity():
    p, q, r = (jnp.asarray(random_quaternions(6, s)) for s in (3, 4, 5))
    left = j_multiply(j_multiply(p, q), r)
    right = j_multiply(p, j_multiply(q, r))
    assert np.allclose(left, right, atol=TIGHT)
    one = jnp.asarray([1.0, 0, 0, 0])
    assert np.allclose(j_multiply(one, p), p, atol=0) and np.allclose(j_multiply(p, one), p, atol=0)


def test_conjugate_is_the_inverse_of_a_unit_quaternion():
    q = jnp.asarray(random_quaternions(7, 6))
    one = np.tile([1.0, 0, 0, 0], (7, 1))
    assert np.allclose(j_multiply(q, j_conjugate(q)), one, atol=TIGHT)
    assert np.allclose(j_multiply(j_conjugate(q), q), one, atol=TIGHT)
    assert np.allclose(j_to_matrix(j_conjugate(q)), np.swapaxes(j_to_matrix(q), -1, -2), atol=TIGHT)


def test_to_matrix_is_a_proper_rotation_that_matches_rotate():
    q = random_quaternions(8, 7)
    m = np.asarray(j_to_matrix(jnp.asarray(3.7 * q)))  # not unit: normalised inside
    assert np.allclose(m @ np.swapaxes(m, -1, -2), np.eye(3), atol=TIGHT)
    assert np.allclose(np.linalg.det(m), 1.0, atol=TIGHT)
    assert np.allclose(m, scipy_rotation(q).as_matrix(), atol=TIGHT)
    v = np.random.default_rng(8).normal(size=(8, 3))
    assert np.allclose(j_rotate(jnp.asarray(q), jnp.asarray(v)), np.einsum("nij,nj->ni", m, v), atol=TIGHT)
    # and the quaternion sandwich q (0, v) q*
    qv = j_multiply(j_multiply(q, np.concatenate([np.zeros((8, 1)), v], 1)), j_conjugate(q))
    assert np.allclose(qv[:, 0], 0, atol=TIGHT) and np.allclose(qv[:, 1:], j_rotate(q, v), atol=TIGHT)


def test_normalize_gives_unit_quaternions():
    q = np.random.default_rng(9).normal(size=(4, 4)) * 5
    assert np.allclose(np.linalg.norm(j_normalize(q), axis=-1), 1.0, atol=TIGHT)


# --- rotation vectors ----------------------------------------------------------------------------------------------

ANGLES = [0.0, 1e-12, 1e-9, 3e-8, 1e-6, 9.9e-5, 1.01e-4, 0.01, 0.05, 0.3, 2.0, np.pi - 1e-3, np.pi - 1e-7]


@pytest.mark.parametrize("angle", ANGLES)
def test_rotation_vector_round_trip(angle):
    axes = np.random.default_rng(10).normal(size=(5, 3))
    phi = angle * axes / np.linalg.norm(axes, axis=1, keepdims=True)
    q = np.asarray(j_from_rv(jnp.asarray(phi)))
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=TIGHT)
    assert same_up_to_sign(q[:, [1, 2, 3, 0]], Rotation.from_rotvec(phi).as_quat())
    back = np.asarray(j_to_rv(jnp.asarray(q)))
    # the angle of a rotation near π is ill-conditioned in the quaternion's w (dθ = -2 dw / sin(θ/2)): 1e-12 there
    assert np.allclose(back, phi, atol=1e-12 if angle > 3 else TIGHT, rtol=1e-12)
    # q and -q are the same rotation
    assert np.allclose(j_to_rv(jnp.asarray(-q)), back, atol=TIGHT)


def test_to_rotation_vector_at_pi_and_beyond():
    n = np.array([2.0, -1.0, 2.0]) / 3
    at_pi = np.concatenate([[0.0], n])
    assert np.allclose(np.abs(j_to_rv(jnp.asarray(at_pi))), np.pi * np.abs(n), atol=TIGHT)
    # a rotation by π + 0.2 is returned as the equivalent rotation by π - 0.2 about -n (angle in [0, π])
    beyond = np.concatenate([[np.cos((np.pi + 0.2) / 2)], np.sin((np.pi + 0.2) / 2) * n])
    assert np.allclose(j_to_rv(jnp.asarray(beyond)), -(np.pi - 0.2) * n, atol=TIGHT)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-9, 3e-8, 1e-6, 1e-3])
def test_rotation_vector_derivatives_are_finite_near_the_identity(angle):
    n = np.array([0.6, -0.0, 0.8])
    phi = angle * n
    q = np.asarray(j_from_rv(phi))
    jac = np.asarray(j_jac_to_rv(q))
    assert np.all(np.isfinite(jac))
    h = 1e-6
    steps = h * np.eye(4)
    fd = (np.asarray(j_to_rv(q + steps)) - np.asarray(j_to_rv(q - steps))).T / (2 * h)  # 4 columns at once
    assert np.allclose(jac, fd, atol=1e-8)
    # near the identity d phi / d v → 2 I and d phi / d w → 0 (normalisation included: v ⟂ q there)
    assert np.allclose(jac[:, 1:], 2 * np.eye(3), atol=5 * angle + 1e-12)
    jac_from = np.asarray(j_jac_from_rv(phi))
    assert np.all(np.isfinite(jac_from))
    assert np.allclose(jac_from[1:], 0.5 * np.eye(3), atol=angle + 1e-12)


def test_half_squared_angle_has_unit_hessian_at_the_identity():
    """½|log q|² with q = exp(φ) is ½|φ|²: its Hessian at φ = 0 is I (what a bend energy needs at rest)."""
    f = lambda phi: 0.5 * jnp.sum(j_to_rv(j_from_rv(phi)) ** 2)
    hess = np.asarray(jax.jit(jax.hessian(f))(np.zeros(3)))
    assert np.allclose(hess, np.eye(3), atol=1e-12)


# --- from_matrix ---------------------------------------------------------------------------------------------------


def test_from_matrix_inverts_to_matrix_up_to_sign():
    q = random_quaternions(40, 11)
    for qi in q:
        back = from_matrix(np.asarray(j_to_matrix(jnp.asarray(qi))))
        assert back[0] >= 0 and same_up_to_sign(back, qi)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]])
@pytest.mark.parametrize("angle", [np.pi, np.pi - 1e-9, 2.5, 1e-9])
def test_from_matrix_every_branch(axis, angle):
    """Near π the trace is ≈ -1 and the largest diagonal entry picks x, y or z: every branch is exercised."""
    phi = angle * np.asarray(axis, float) / np.linalg.norm(axis)
    m = Rotation.from_rotvec(phi).as_matrix()
    assert same_up_to_sign(from_matrix(m), Rotation.from_rotvec(phi).as_quat()[[3, 0, 1, 2]])


# --- the host-side NumPy twin --------------------------------------------------------------------------------------


def test_host_twin_matches_the_jax_versions():
    p, q = random_quaternions(6, 12), random_quaternions(6, 13)
    assert np.allclose(host_multiply(p, q), j_multiply(jnp.asarray(p), jnp.asarray(q)), atol=TIGHT)
    assert np.allclose(host_conjugate(q), j_conjugate(jnp.asarray(q)), atol=0)
    assert np.allclose(host_to_matrix(2.5 * q), j_to_matrix(jnp.asarray(2.5 * q)), atol=TIGHT)
    assert host_to_matrix(q[0]).shape == (3, 3) and np.allclose(host_to_matrix(q[0]), j_to_matrix(jnp.asarray(q[0])))
    axes = np.random.default_rng(14).normal(size=(6, 3))
    angles = np.array([0.0, 1e-9, 0.4, 1.5, 3.0, -2.0])
    phi = angles[:, None] * axes / np.linalg.norm(axes, axis=1, keepdims=True)
    assert np.allclose(host_from_axis_angle(axes, angles), j_from_rv(jnp.asarray(phi)), atol=TIGHT)
    for out in (host_multiply(p, q), host_conjugate(q), host_to_matrix(q), host_from_axis_angle(axes, angles)):
        assert isinstance(out, np.ndarray) and out.dtype == np.float64


def test_host_from_axis_angle_closed_form_and_broadcasting():
    angles = np.linspace(-3, 3, 7)
    q = host_from_axis_angle([0.0, 0.0, 2.0], angles)  # one axis, many angles
    expected = np.stack([np.cos(angles / 2), 0 * angles, 0 * angles, np.sin(angles / 2)], axis=1)
    assert q.shape == (7, 4) and np.allclose(q, expected, atol=0)
    assert np.allclose(
        host_to_matrix(host_from_axis_angle([1, 2, 2], 0.7)),
        Rotation.from_rotvec(0.7 * np.array([1, 2, 2]) / 3).as_matrix(),
        atol=TIGHT,
    )
    with pytest.raises(ValueError, match="axis"):
        host_from_axis_angle([0.0, 0.0, 0.0], 1.0)


def test_host_twin_accepts_float32_and_returns_float64():
    q = random_quaternions(3, 15).astype(np.float32)
    assert host_multiply(q, q).dtype == np.float64 and host_to_matrix(q).dtype == np.float64


# --- dtype ---------------------------------------------------------------------------------------------------------


def test_float32_stays_float32():
    q = jnp.asarray(random_quaternions(4, 16), jnp.float32)
    v = jnp.ones((4, 3), jnp.float32)
    phi = jnp.asarray([[0.0, 0, 0], [1e-5, 0, 0], [0.3, -0.2, 0.1], [0, 0, 3.0]], jnp.float32)
    outs = [j_multiply(q, q), j_conjugate(q), j_normalize(q), j_to_matrix(q), j_rotate(q, v), j_from_rv(phi)]
    outs += [j_to_rv(q), j_jac_to_rv(q), j_jac_from_rv(phi)]
    assert all(o.dtype == jnp.float32 for o in outs)
    assert np.all(np.isfinite(np.asarray(j_jac_to_rv(j_from_rv(phi)))))
    assert np.allclose(j_to_rv(j_from_rv(phi)), phi, atol=1e-6)
