r"""Unit quaternions for bead orientations (scalar first: $q = (w, x, y, z)$; angles in radians).

A bead's orientation maps body-frame vectors to the lab frame, $v_{lab} = R(q) v_{body}$. An angular velocity
$\omega$ (lab frame, rad/time) moves it as $\dot q = \tfrac12 (0, \omega) \otimes q$. Quaternions are normalised
wherever they are used, so the small norm drift of a numerical integrator never changes the physics. Bond relative
rotations built from these are those of docs/physics.md §1.3.

Two implementations of the same conventions live here:

* `jax.numpy` (`multiply`, `conjugate`, `to_matrix`, `rotate`, `from_rotation_vector`, `to_rotation_vector`,
  `normalize`): traceable, differentiable, used inside the model (energies, constraints, dynamics).
* the host-side NumPy twin (`host_multiply`, `host_conjugate`, `host_to_matrix`, `host_from_axis_angle`,
  `from_matrix`): float64 NumPy, for building shapes, bead frames, rest rotations and initial placements. Set-up
  stays in NumPy because every eager `jax.numpy` op is compiled once per process (per shape and dtype), and those
  compilations, not the arithmetic, would dominate the time to build a scene. The twin is tested against the
  `jax.numpy` versions (tests/geometry/test_quaternion.py).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def normalize(q):
    """`(..., 4)` → unit quaternions."""
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def multiply(p, q):
    """Hamilton product $p \\otimes q$ of `(..., 4)` quaternions."""
    pw, pv = p[..., :1], p[..., 1:]
    qw, qv = q[..., :1], q[..., 1:]
    w = pw * qw - jnp.sum(pv * qv, axis=-1, keepdims=True)
    v = pw * qv + qw * pv + jnp.cross(pv, qv)
    return jnp.concatenate([w, v], axis=-1)


def conjugate(q):
    """Conjugate $(w, -v)$ of `(..., 4)` quaternions (the inverse rotation of a unit quaternion)."""
    return q * jnp.asarray([1, -1, -1, -1], dtype=q.dtype)


def to_matrix(q):
    """`(..., 4)` (normalised inside) → `(..., 3, 3)` rotation matrices."""
    q = normalize(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def rotate(q, v):
    """Rotate `(..., 3)` body vectors by `(..., 4)` quaternions."""
    return jnp.einsum("...ij,...j->...i", to_matrix(q), v)


def from_rotation_vector(phi):
    """Rotation vector (axis × angle, radians) `(..., 3)` → unit quaternion, smooth at zero."""
    th2 = jnp.sum(phi * phi, axis=-1, keepdims=True)
    small = th2 < 1e-8
    th = jnp.sqrt(jnp.where(small, jnp.ones_like(th2), th2))
    half_sinc = jnp.where(small, 0.5 - th2 / 48, jnp.sin(th / 2) / th)
    w = jnp.where(small, 1 - th2 / 8, jnp.cos(th / 2))
    return jnp.concatenate([w, half_sinc * phi], axis=-1)


def to_rotation_vector(q):
    """Unit quaternion `(..., 4)` → rotation vector `(..., 3)` with angle in [0, π]; smooth near identity."""
    q = normalize(q)
    q = q * jnp.where(q[..., :1] < 0, -1, 1).astype(q.dtype)
    w, v = q[..., :1], q[..., 1:]
    s2 = jnp.sum(v * v, axis=-1, keepdims=True)
    tiny = jnp.finfo(q.dtype).eps
    small = s2 < tiny
    s = jnp.sqrt(jnp.where(small, jnp.ones_like(s2), s2))
    w_safe = jnp.where(small, jnp.ones_like(w), w)
    factor = jnp.where(small, 2 / w_safe * (1 - s2 / (3 * w_safe**2)), 2 * jnp.arctan2(s, w) / s)
    return factor * v


# --- host-side NumPy twin (set-up only; see the module docstring) ---------------------------------------------


def host_multiply(p, q) -> np.ndarray:
    """Hamilton product $p \\otimes q$ of `(..., 4)` quaternions (NumPy float64; twin of `multiply`)."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    pw, pv, qw, qv = p[..., :1], p[..., 1:], q[..., :1], q[..., 1:]
    w = pw * qw - np.sum(pv * qv, axis=-1, keepdims=True)
    return np.concatenate([w, pw * qv + qw * pv + np.cross(pv, qv)], axis=-1)


def host_conjugate(q) -> np.ndarray:
    """Conjugate $(w, -v)$ of `(..., 4)` quaternions (NumPy float64; twin of `conjugate`)."""
    return np.asarray(q, dtype=np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def host_to_matrix(q) -> np.ndarray:
    """`(..., 4)` quaternions (normalised inside) → `(..., 3, 3)` rotation matrices (NumPy float64; twin of
    `to_matrix`)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def host_from_axis_angle(axis, angle) -> np.ndarray:
    """Rotation by `angle` (radians, `(...)`) about `axis` (`(..., 3)`, any nonzero length) → unit quaternions
    `(..., 4)` $(\\cos\\tfrac\\theta2, \\sin\\tfrac\\theta2\\,\\hat n)$ (NumPy float64; `from_rotation_vector` of
    $\\theta\\hat n$ on the host)."""
    axis = np.asarray(axis, dtype=np.float64)
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm == 0):
        raise ValueError(f"`axis` must be a nonzero vector (its direction is the rotation axis), got {axis.tolist()}.")
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]
    v = np.sin(half) * (axis / norm)
    w = np.broadcast_to(np.cos(half), v.shape[:-1] + (1,))
    return np.concatenate([w, v], axis=-1)


def from_matrix(m):
    """Rotation matrix `(3, 3)` → unit quaternion (w ≥ 0), NumPy float64: the host-side inverse of `to_matrix`
    (branches on the trace and the largest diagonal entry, so the divisor never gets small: accurate at any
    angle)."""
    m = np.asarray(m, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q = q / np.linalg.norm(q)
    return q if q[0] >= 0 else -q
