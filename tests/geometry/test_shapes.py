"""Chain shapes and bead frames (jaxfiber/geometry/_shapes.py), host-side NumPy.

Bead frames are checked through what they mean (body axis 3 along the tangent, frames parallel-transported from bond
to bond: consecutive frames differ by a pure bend of the angle between the tangents) and against a Rodrigues
construction written here.
"""

import numpy as np
import pytest

from jaxfiber.geometry._quaternion import host_conjugate, host_multiply, host_to_matrix
from jaxfiber.geometry._shapes import (
    frame_along,
    frames_along_bonds,
    helix_positions,
    rest_rotations,
    straight_positions,
)

TIGHT = 1e-12


def rodrigues(axis, angle):
    """Rotation matrix about `axis` (unit) by `angle` (radians)."""
    k = np.asarray(axis, float)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def chains():
    rng = np.random.default_rng(0)
    return {
        "straight": straight_positions(5, 2.0, direction=(1.0, 2.0, -0.5)),
        "helix": helix_positions(9, 2.0, 1.5, 8.0),
        "random": np.cumsum(rng.normal(size=(8, 3)), axis=0),
        "right_angles": np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 1, 0], [2, 1, 1.0]]),
    }


def test_straight_positions_spacing_direction_and_centre():
    x = straight_positions(4, 2.5, direction=(0.0, 3.0, 4.0), center=(1.0, -1.0, 2.0))
    assert x.shape == (4, 3)
    assert np.allclose(np.diff(x, axis=0), 2.5 * np.array([0.0, 0.6, 0.8]), atol=TIGHT)
    assert np.allclose(x.mean(axis=0), [1.0, -1.0, 2.0], atol=TIGHT)


def test_helix_positions_bond_length_radius_and_pitch():
    radius, pitch, bond = 1.5, 8.0, 2.0
    x = helix_positions(12, bond, radius, pitch)
    assert np.allclose(np.linalg.norm(np.diff(x, axis=0), axis=1), bond, rtol=1e-12)
    assert np.allclose(np.hypot(x[:, 0], x[:, 1]), radius, rtol=1e-12)
    angle = np.unwrap(np.arctan2(x[:, 1], x[:, 0]))
    assert np.allclose(np.diff(x[:, 2]), pitch * np.diff(angle) / (2 * np.pi), rtol=1e-12)  # pitch per turn
    with pytest.raises(ValueError, match="too small"):
        helix_positions(5, 10.0, 0.5, 1.0)


@pytest.mark.parametrize("direction", [[1, 0, 0], [0.95, 0.1, 0], [0, 0, -1], [1, 2, 3]])
def test_frame_along_is_a_rotation_with_axis_3_along_direction(direction):
    m = frame_along(direction)
    assert np.allclose(m.T @ m, np.eye(3), atol=TIGHT) and np.linalg.det(m) == pytest.approx(1.0, abs=TIGHT)
    assert np.allclose(m[:, 2], np.asarray(direction, float) / np.linalg.norm(direction), atol=TIGHT)


@pytest.mark.parametrize("name", list(chains()))
def test_frames_along_bonds_follow_the_tangent_without_twist(name):
    x = chains()[name]
    q = frames_along_bonds(x)
    assert q.shape == (len(x), 4) and np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=TIGHT)
    assert np.all(q[:, 0] >= 0)
    m = host_to_matrix(q)
    t = np.diff(x, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    assert np.allclose(m[:-1, :, 2], t, atol=TIGHT)  # axis 3 of bead i along bond i
    assert np.allclose(m[-1], m[-2], atol=TIGHT)  # the last bead takes the last bond's frame
    # consecutive frames: R_b = rot(t_{b-1} × t_b, angle) R_{b-1}, a bend with no twist (Rodrigues, here)
    for b in range(1, len(t)):
        axis = np.cross(t[b - 1], t[b])
        s = np.linalg.norm(axis)
        turn = np.eye(3) if s < 1e-14 else rodrigues(axis / s, np.arctan2(s, t[b - 1] @ t[b]))
        assert np.allclose(m[b], turn @ m[b - 1], atol=TIGHT)
    # body-frame relative rotation of each bond: axis ⟂ body axis 3 (no twist), angle = angle between tangents
    rel = host_to_matrix(rest_rotations(q))[:-1]  # the last bond joins two equal frames
    cos_angle = np.clip(np.sum(t[:-1] * t[1:], axis=1), -1, 1)
    assert np.allclose((np.trace(rel, axis1=1, axis2=2) - 1) / 2, cos_angle, atol=TIGHT)
    skew = rel - np.swapaxes(rel, 1, 2)  # 2 sin(angle) [axis]_×: its (0, 1) entry is −2 sin(angle) axis_3
    assert np.allclose(skew[:, 0, 1], 0, atol=TIGHT)


def test_frames_along_bonds_of_a_straight_chain_are_all_equal_and_one_bead_is_the_identity():
    q = frames_along_bonds(straight_positions(6, 2.0, direction=(0.3, -0.4, 0.2)))
    assert np.allclose(q, q[0], atol=TIGHT)
    assert np.array_equal(frames_along_bonds(np.zeros((1, 3))), [[1.0, 0, 0, 0]])


def test_rest_rotations_are_the_relative_rotations_of_the_frames():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(5, 4)) * 3  # not unit: normalised inside
    r = rest_rotations(q)
    assert isinstance(r, np.ndarray) and r.shape == (4, 4) and r.dtype == np.float64
    m = host_to_matrix(q)
    assert np.allclose(host_to_matrix(r), np.swapaxes(m[:-1], 1, 2) @ m[1:], atol=TIGHT)  # R_b^T R_{b+1}
    qn = q / np.linalg.norm(q, axis=1, keepdims=True)
    assert np.allclose(host_multiply(qn[:-1], r), qn[1:], atol=TIGHT)  # q_b ⊗ rest_b = q_{b+1}
    assert np.allclose(host_multiply(host_conjugate(qn[:-1]), qn[1:]), r, atol=0)
