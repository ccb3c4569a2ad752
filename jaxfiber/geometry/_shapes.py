"""Shapes and rest data on the host (NumPy float64): straight chains, helices, bead frames along the bonds.

Lengths are in the caller's length unit, angles in radians. Everything here runs once at set-up, so it uses the
host-side quaternion twin of `_quaternion` (no eager `jax.numpy` op, hence no per-op compilation). Body axis 3 of a
bead frame is the fiber tangent (docs/physics.md §1.3).
"""

from __future__ import annotations

import math

import numpy as np

from ._quaternion import from_matrix, host_conjugate, host_from_axis_angle, host_multiply, host_to_matrix


def frame_along(direction):
    """A rotation matrix `(3, 3)` whose third column is `direction` (`(3,)`, any nonzero length; normalised)."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    helper = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = helper - d * (helper @ d)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return np.stack([e1, e2, d], axis=1)


def frames_along_bonds(positions):
    """Bead frames (N, 4) with body axis 3 along the chain tangent, parallel-transported bond to bond.

    `positions` `(N, 3)` (length). Bead $i < N$ has axis 3 along bond $i$; the last bead takes the frame of the last
    bond. From bond to bond the frame turns by the smallest rotation taking one tangent onto the next (axis
    $t_{b-1}\\times t_b$, angle between them), so consecutive frames differ by a pure bend (no twist).
    """
    x = np.asarray(positions, float)
    n = x.shape[0]
    if n == 1:
        return np.array([[1.0, 0, 0, 0]])
    t = x[1:] - x[:-1]
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    mats = [frame_along(t[0])]
    for b in range(1, n - 1):
        prev = mats[-1]
        axis = np.cross(t[b - 1], t[b])
        s, c = np.linalg.norm(axis), float(t[b - 1] @ t[b])  # sine and cosine of the turning angle
        rot = np.eye(3) if s < 1e-14 else host_to_matrix(host_from_axis_angle(axis, math.atan2(s, c)))
        mats.append(rot @ prev)
    mats.append(mats[-1])
    return np.stack([from_matrix(m) for m in mats])


def straight_positions(n_beads, bond_length, direction=(1.0, 0.0, 0.0), center=(0.0, 0.0, 0.0)):
    """`(N, 3)` positions of a straight chain with centre-to-centre spacing `bond_length`."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    s = (np.arange(n_beads) - (n_beads - 1) / 2) * bond_length
    return np.asarray(center, float) + s[:, None] * d


def helix_positions(n_beads, bond_length, radius, pitch):
    """`(N, 3)` positions on a helix about z (radius, pitch: length per turn), consecutive beads `bond_length` apart."""
    # the angle step that gives the requested chord length (chord grows monotonically on (0, π]): bisection

    def chord(dphi):
        return np.sqrt((2 * radius * np.sin(dphi / 2)) ** 2 + (pitch * dphi / (2 * np.pi)) ** 2) - bond_length

    lo, hi = 1e-12, np.pi
    if chord(hi) < 0:
        raise ValueError(f"helix radius {radius} and pitch {pitch} are too small for bond length {bond_length}.")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if chord(mid) < 0 else (lo, mid)
    dphi = 0.5 * (lo + hi)
    phi = dphi * (np.arange(n_beads) - (n_beads - 1) / 2)
    return np.stack([radius * np.cos(phi), radius * np.sin(phi), pitch * phi / (2 * np.pi)], axis=1)


def rest_rotations(orientations):
    """Rest relative rotations `(N-1, 4)` of each bond, $q_b^{-1} q_{b+1}$, from rest frames `(N, 4)` (normalised
    inside); NumPy float64."""
    q = np.asarray(orientations, float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return host_multiply(host_conjugate(q[:-1]), q[1:])
