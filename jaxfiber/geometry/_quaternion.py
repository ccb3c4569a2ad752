r"""Unit quaternions for bead orientations (scalar first: $q = (w, x, y, z)$).

A bead's orientation maps body-frame vectors to the lab frame, $v_{lab} = R(q) v_{body}$. An angular velocity
$\omega$ (lab frame) moves it as $\dot q = \tfrac12 (0, \omega) \otimes q$. Quaternions are normalised wherever they
are used, so the small norm drift of a numerical integrator never changes the physics.
"""

from __future__ import annotations

import jax.numpy as jnp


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


def from_matrix(m):
    """Rotation matrix `(3, 3)` → unit quaternion (w ≥ 0); host-side helper for building initial states."""
    import numpy as np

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
