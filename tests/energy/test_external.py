"""Effects beyond the bonds (jaxfiber/energy/_external.py): ExcludedVolume and BodyForce against closed forms.

Excluded volume: $\\sum_{i<j,\\,|i-j|\\ge2} \\tfrac12 k(\\sigma - r_{ij})^2$ over pairs closer than the contact
distance $\\sigma$ (neighbours excluded: their spacing is the bond's). Body force: $U = -F\\cdot\\sum_i x_i$, i.e. a
force $F$ on every bead and no torque. Forces and torques come from `jaxfiber.forces.generalized_forces`.
float64 comes from tests/conftest.py.
"""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxfiber.energy import BodyForce, ExcludedVolume
from jaxfiber.forces import generalized_forces

K, SIGMA = 3.0, 2.0  # force/length, length
N = 6
Q = np.tile([1.0, 0, 0, 0], (N, 1))  # orientations: unused by both terms

energy = jax.jit(lambda term, x, q: term(x, q))
forces = jax.jit(lambda term, x, q: generalized_forces(term, x, q))
batched_energy = jax.jit(jax.vmap(lambda term, x, q: term(x, q), in_axes=(None, 0, None)))


def excluded(n=N, dtype=jnp.float64):
    return ExcludedVolume(jnp.asarray(K, dtype), jnp.asarray(SIGMA, dtype), n_beads=n)


def closed_form(x):
    """Σ over non-neighbour pairs closer than σ of ½ k (σ − r)², by a plain loop."""
    u = 0.0
    for i, j in itertools.combinations(range(len(x)), 2):
        r = np.linalg.norm(x[i] - x[j])
        if j - i >= 2 and r < SIGMA:
            u += 0.5 * K * (SIGMA - r) ** 2
    return u


def folded_chain():
    """A 6-bead chain folded back on itself: several non-neighbour pairs overlap, none within 1e-2 of contact."""
    return np.array([[0.0, 0, 0], [1.9, 0, 0], [2.6, 1.6, 0.2], [1.0, 2.2, -0.3], [-0.4, 1.1, 0.5], [1.0, -0.5, 1.2]])


def generic_rotation():
    return Rotation.from_rotvec([0.4, -1.1, 2.0])


# --- excluded volume -----------------------------------------------------------------------------------------------


def test_excluded_volume_of_one_overlapping_pair():
    # beads 0 and 2 at 1.2 (< σ = 2): ½ k 0.8²; the neighbour pairs are closer still but do not count
    x = np.array([[0.0, 0, 0], [0.6, 0.8, 0], [1.2, 0, 0], [1.2, 10, 0], [1.2, 20, 0], [1.2, 30, 0]])
    assert float(energy(excluded(), x, Q)) == pytest.approx(0.5 * K * 0.8**2, rel=1e-14)


def test_excluded_volume_matches_the_pair_sum_and_ignores_neighbours():
    x = folded_chain()
    pairs = [np.linalg.norm(x[i] - x[j]) for i, j in itertools.combinations(range(N), 2) if j - i >= 2]
    assert sum(r < SIGMA for r in pairs) >= 3 and min(abs(r - SIGMA) for r in pairs) > 1e-2
    assert float(energy(excluded(), x, Q)) == pytest.approx(closed_form(x), rel=1e-14)
    # only neighbours overlap: zero; everything far apart: zero
    tight = np.stack([np.arange(N) * 1.5, np.zeros(N), np.zeros(N)], axis=1)  # 0-2 at 3 > σ, neighbours at 1.5
    assert float(energy(excluded(), tight, Q)) == 0.0
    assert float(energy(excluded(), 10 * folded_chain(), Q)) == 0.0


def test_excluded_volume_force_vanishes_continuously_at_contact():
    """C¹ at r = σ: just inside contact the repulsion is k (σ − r) along the line of centres."""
    gap = 1e-6
    x = np.array([[0.0, 0, 0], [1.5, 1.0, 0], [SIGMA - gap, 0, 0], [0, 10, 0], [0, 20, 0], [0, 30, 0]])
    f, _ = forces(excluded(), x, Q)
    assert np.allclose(f[0], [-K * gap, 0, 0], atol=1e-15) and np.allclose(f[2], [K * gap, 0, 0], atol=1e-15)


def test_excluded_volume_forces_match_central_differences_and_exert_no_torque():
    x = folded_chain()
    f, t = (np.asarray(a) for a in forces(excluded(), x, Q))
    h = 1e-6
    steps = h * np.eye(3 * N).reshape(3 * N, N, 3)
    u = np.asarray(batched_energy(excluded(), np.concatenate([x + steps, x - steps]), Q))
    fd = -(u[: 3 * N] - u[3 * N :]).reshape(N, 3) / (2 * h)
    assert np.abs(f).max() > 0.5
    assert np.allclose(f, fd, atol=1e-8) and np.array_equal(t, np.zeros((N, 3)))


def test_excluded_volume_is_invariant_under_rigid_motions_and_exerts_no_net_force_or_torque():
    x = folded_chain()
    u0 = float(energy(excluded(), x, Q))
    rot = generic_rotation()
    moved_q = (rot * Rotation.from_quat(Q[:, [1, 2, 3, 0]])).as_quat()[:, [3, 0, 1, 2]]
    assert float(energy(excluded(), rot.apply(x) + np.array([5.0, -3.0, 1.0]), moved_q)) == pytest.approx(u0)
    f, t = (np.asarray(a) for a in forces(excluded(), x, Q))
    assert np.allclose(f.sum(axis=0), 0, atol=1e-13)
    assert np.allclose(np.sum(np.cross(x, f) + t, axis=0), 0, atol=1e-12)


def test_excluded_volume_float32_in_float32_out():
    x32 = jnp.asarray(folded_chain(), jnp.float32)
    q32 = jnp.asarray(Q, jnp.float32)
    u = energy(excluded(dtype=jnp.float32), x32, q32)
    f, t = forces(excluded(dtype=jnp.float32), x32, q32)
    assert u.dtype == f.dtype == t.dtype == jnp.float32
    assert float(u) == pytest.approx(closed_form(folded_chain()), rel=1e-5)
    assert energy(ExcludedVolume(K, SIGMA, n_beads=N), x32, q32).dtype == jnp.float32  # Python floats too


# --- body force ----------------------------------------------------------------------------------------------------

G = np.array([0.3, -1.5, 0.8])  # force per bead


def test_body_force_energy_force_and_torque():
    x = folded_chain()
    term = BodyForce(jnp.asarray(G))
    assert float(energy(term, x, Q)) == pytest.approx(-G @ x.sum(axis=0), rel=1e-14)  # −F·Σx
    f, t = forces(term, x, Q)
    assert np.allclose(f, np.broadcast_to(G, (N, 3)), atol=1e-15) and np.array_equal(t, np.zeros((N, 3)))
    # a translation by d changes the energy by −N F·d; a rotation of the frames not at all
    d = np.array([1.0, 2.0, -3.0])
    assert float(energy(term, x + d, Q)) == pytest.approx(-G @ x.sum(axis=0) - N * G @ d, rel=1e-14)
    turned = generic_rotation().as_quat()[[3, 0, 1, 2]]
    assert float(energy(term, x, np.broadcast_to(turned, Q.shape))) == float(energy(term, x, Q))


def test_body_force_dtype_follows_the_positions():
    x32 = jnp.asarray(folded_chain(), jnp.float32)
    term = BodyForce(jnp.asarray(G))  # float64 force
    u = energy(term, x32, jnp.asarray(Q, jnp.float32))
    f, t = forces(term, x32, jnp.asarray(Q, jnp.float32))
    assert u.dtype == f.dtype == t.dtype == jnp.float32
    assert energy(term, folded_chain(), Q).dtype == jnp.float64


def test_body_force_must_be_a_3_vector():
    with pytest.raises(ValueError, match=r"`force` must have shape \(3,\)"):
        BodyForce(np.ones(2))
