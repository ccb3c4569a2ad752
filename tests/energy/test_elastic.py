"""Bond elasticity (jaxfiber/energy/_elastic.py): Stretch, Bend, Twist against closed forms written here.

docs/physics.md §1.2–1.3: $U = \\sum_b \\tfrac12 k_s(|r_b| - r_0)^2 + \\tfrac12 k_b|\\theta_b - \\theta_{b0}|^2
+ \\tfrac12 k_t(\\theta_{t,b} - \\theta_{t0,b})^2$, bend and twist being the components perpendicular to and along body
axis 3 of the rotation vector of each bond's relative rotation (measured from its rest value). Quaternions are built
here from cos/sin and composed with SciPy, not with the package. Forces and torques come from
`jaxfiber.forces.generalized_forces` ($T_i = -\\partial U/\\partial\\phi_i$, $\\phi_i$ a lab-frame rotation of bead $i$)
and are checked against central finite differences of exact rotations. float64 comes from tests/conftest.py.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxfiber.energy import Bend, Stretch, Twist
from jaxfiber.forces import generalized_forces

KS, KB, KT = 3.0, 2.0, 0.7  # force/length, force·length, force·length
N = 5


def quat(axis, angle):
    """Unit quaternion (w, x, y, z) of a rotation by `angle` (radians) about `axis`."""
    n = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * n])


def compose(*qs):
    """q1 ⊗ q2 ⊗ … (the last applied first), through SciPy (scalar-last inside)."""
    r = Rotation.identity()
    for q in qs:
        r = r * Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])
    return r.as_quat()[..., [3, 0, 1, 2]]


def matrix(q):
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]]).as_matrix()


def rest_and_state(seed=0):
    """Random rest rotations (N-1, 4) and a generic chain state deformed from them by ~0.5 rad per bond."""
    rng = np.random.default_rng(seed)
    rest = np.stack([quat(rng.normal(size=3), rng.uniform(0.1, 0.8)) for _ in range(N - 1)])
    q = [quat(rng.normal(size=3), rng.uniform(0, 3))]
    for b in range(N - 1):
        q.append(compose(q[-1], rest[b], quat(rng.normal(size=3), rng.uniform(0.2, 0.7))))
    x = np.cumsum(rng.normal(size=(N, 3)), axis=0)
    return rest, x, np.stack(q)


def make(name, stiffness, rest, dtype=jnp.float64):
    """A term with its parameters as arrays of `dtype` (one compiled program per term and parameter shape)."""
    f = lambda v: jnp.asarray(v, dtype)
    if name == "stretch":
        return Stretch(f(stiffness), f(rest))
    return (Bend if name == "bend" else Twist)(f(stiffness), f(rest))


def terms(rest, dtype=jnp.float64):
    """The three elastic terms of a 5-bead chain: per-bond rest lengths, scalar stiffnesses."""
    lengths = np.linspace(0.8, 1.4, N - 1)
    return {
        name: make(name, k, r, dtype)
        for name, k, r in [("stretch", KS, lengths), ("bend", KB, rest), ("twist", KT, rest)]
    }


energy = jax.jit(lambda term, x, q: term(x, q))
forces = jax.jit(lambda term, x, q: generalized_forces(term, x, q))
batched_energy = jax.jit(jax.vmap(lambda term, x, q: term(x, q), in_axes=(None, 0, 0)))

IDENTITY = np.tile([1.0, 0, 0, 0], (N - 1, 1))  # straight, untwisted rest rotations
LINE = 2.0 * np.arange(N)[:, None] * np.array([1.0, 0, 0])  # positions (unused by bend and twist)


def first_bond_turned(q0, turn):
    """Orientations (N, 4): bead 0 at `q0`, beads 1… at q0 ⊗ turn (bond 0 deviates by `turn`, the others not)."""
    q1 = compose(q0, turn)
    return np.stack([q0] + [q1] * (N - 1))


# --- values --------------------------------------------------------------------------------------------------------


def test_stretch_is_half_ks_squared_extension():
    x = np.array([[0.0, 0, 0], [1.0, 2.0, 2.0], [1.0, 2.0, 4.5], [0.0, 0.0, 4.5], [0.0, 0.0, 6.0]])
    lengths = np.array([3.0, 2.5, np.sqrt(5.0), 1.5])
    q = np.tile([1.0, 0, 0, 0], (N, 1))
    r0 = np.array([2.0, 2.5, 1.0, 1.0])
    assert float(energy(terms(IDENTITY)["stretch"], x, q)) == pytest.approx(
        0.5 * KS * np.sum((lengths - np.linspace(0.8, 1.4, N - 1)) ** 2), rel=1e-14
    )
    k = np.array([1.0, 4.0, 0.5, 2.0])  # per bond
    assert float(energy(make("stretch", k, r0), x, q)) == pytest.approx(0.5 * np.sum(k * (lengths - r0) ** 2))
    assert float(energy(make("stretch", KS, 2.0), x, q)) == pytest.approx(0.5 * KS * np.sum((lengths - 2) ** 2))


@pytest.mark.parametrize("theta", [0.3, 1.2, 2.8])
@pytest.mark.parametrize("alpha", [0.0, 0.9, 2.0])
def test_a_pure_bend_costs_half_kb_theta_squared_and_no_twist(theta, alpha):
    """Bead 1 turned from bead 0 about a body axis ⟂ axis 3 (at angle `alpha` from axis 1) by `theta`."""
    q0 = quat([0.3, -1.0, 0.5], 1.1)
    n = np.array([np.cos(alpha), np.sin(alpha), 0.0])
    q = first_bond_turned(q0, quat(n, theta))
    term = terms(IDENTITY)
    assert float(energy(term["bend"], LINE, q)) == pytest.approx(0.5 * KB * theta**2, rel=1e-13)
    assert float(energy(term["twist"], LINE, q)) == pytest.approx(0.0, abs=1e-28)
    # torques (docs/physics.md §1.3): +k_b θ n on bead 0, −k_b θ n on bead 1, n in the lab frame; no forces
    f, t = forces(term["bend"], LINE, q)
    n_lab = matrix(q0) @ n
    expected = np.zeros((N, 3))
    expected[0], expected[1] = KB * theta * n_lab, -KB * theta * n_lab
    assert np.allclose(t, expected, atol=1e-13) and np.allclose(f, 0, atol=0)


@pytest.mark.parametrize("theta", [-2.5, 0.4, 1.7])
def test_a_pure_twist_costs_half_kt_theta_squared_and_no_bend(theta):
    q0 = quat([1.0, 1.0, 0.2], -0.6)
    q = first_bond_turned(q0, quat([0, 0, 1.0], theta))  # about body axis 3, the tangent
    term = terms(IDENTITY)
    assert float(energy(term["twist"], LINE, q)) == pytest.approx(0.5 * KT * theta**2, rel=1e-13)
    assert float(energy(term["bend"], LINE, q)) == pytest.approx(0.0, abs=1e-28)
    _, t = forces(term["twist"], LINE, q)
    axis_lab = matrix(q0)[:, 2]
    expected = np.zeros((N, 3))
    expected[0], expected[1] = KT * theta * axis_lab, -KT * theta * axis_lab
    assert np.allclose(t, expected, atol=1e-13)


def test_a_general_rotation_splits_into_bend_and_twist_components():
    n, theta = np.array([2.0, -1.0, 2.0]) / 3, 1.3
    q = first_bond_turned(quat([0.0, 1.0, 0.0], 0.4), quat(n, theta))
    term = terms(IDENTITY)
    assert float(energy(term["bend"], LINE, q)) == pytest.approx(0.5 * KB * theta**2 * (n[0] ** 2 + n[1] ** 2))
    assert float(energy(term["twist"], LINE, q)) == pytest.approx(0.5 * KT * theta**2 * n[2] ** 2)


def test_deviation_is_measured_from_the_rest_rotation_bond_by_bond():
    """q_{b+1} = q_b ⊗ rest_b ⊗ dev_b: only dev_b costs energy; per-bond stiffness is summed bond by bond."""
    rng = np.random.default_rng(3)
    rest = np.stack([quat(rng.normal(size=3), a) for a in (0.5, 1.0, 2.0, 2.9)])
    bends = [(0.2, 0.7), (1.1, 0.0), (0.4, 2.5), (0.0, 1.0)]  # (angle, direction in the body 1-2 plane)
    twists = [0.3, -0.9, 1.4, 0.0]
    k = np.array([1.0, 2.0, 3.0, 4.0])
    q = [quat([1.0, 2.0, 3.0], 0.8)]
    for (a, d), r in zip(bends, rest, strict=True):  # first pure bends, then (below) pure twists
        q.append(compose(q[-1], r, quat([np.cos(d), np.sin(d), 0], a)))
    q = np.stack(q)
    expected = 0.5 * sum(ki * a**2 for ki, (a, _) in zip(k, bends, strict=True))
    assert float(energy(make("bend", k, rest), LINE, q)) == pytest.approx(expected, rel=1e-13)
    assert float(energy(make("twist", k, rest), LINE, q)) == pytest.approx(0.0, abs=1e-26)
    q = [q[0]]
    for tw, r in zip(twists, rest, strict=True):
        q.append(compose(q[-1], r, quat([0, 0, 1.0], tw)))
    q = np.stack(q)
    assert float(energy(make("twist", k, rest), LINE, q)) == pytest.approx(0.5 * np.sum(k * np.square(twists)))
    assert float(energy(make("bend", k, rest), LINE, q)) == pytest.approx(0.0, abs=1e-26)


def test_rest_state_has_zero_energy_and_finite_zero_torques():
    rest, x, _ = rest_and_state(4)
    q = [quat([0.2, 0.1, 1.0], 2.0)]
    for r in rest:
        q.append(compose(q[-1], r))
    q = np.stack(q)
    for name in ("bend", "twist"):
        term = terms(rest)[name]
        assert float(energy(term, x, q)) == pytest.approx(0.0, abs=1e-26)
        f, t = forces(term, x, q)
        assert np.all(np.isfinite(t)) and np.allclose(t, 0, atol=1e-13) and np.allclose(f, 0, atol=0)


def test_parameters_must_be_scalars_or_one_per_bond():
    with pytest.raises(ValueError, match="`stiffness`"):
        Stretch(np.ones((2, 2)), 1.0)
    with pytest.raises(ValueError, match="`rest_length`"):
        Stretch(1.0, np.ones((2, 2)))


# --- derivatives and symmetries ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["stretch", "bend", "twist"])
def test_forces_and_torques_match_central_differences(name):
    rest, x, q = rest_and_state(5)
    term = terms(rest)[name]
    f, t = (np.asarray(a) for a in forces(term, x, q))
    h = 1e-5
    steps = h * np.eye(3 * N).reshape(3 * N, N, 3)
    xs = np.concatenate([x + steps, x - steps])
    u = np.asarray(batched_energy(term, xs, np.broadcast_to(q, (len(xs), N, 4))))
    fd_force = -(u[: 3 * N] - u[3 * N :]).reshape(N, 3) / (2 * h)
    # torques: turn bead i exactly by ±h about lab axis k (SciPy rotation), q_i ← exp(±h e_k) ⊗ q_i
    qs = []
    for sign in (1, -1):
        for i in range(N):
            for k in range(3):
                qi = q.copy()
                qi[i] = compose(quat(np.eye(3)[k], sign * h), q[i])
                qs.append(qi)
    u = np.asarray(batched_energy(term, np.broadcast_to(x, (len(qs), N, 3)), np.stack(qs)))
    fd_torque = -(u[: 3 * N] - u[3 * N :]).reshape(N, 3) / (2 * h)
    scale = max(np.abs(f).max(), np.abs(t).max())
    assert scale > 0.1  # a generic state: the check is not vacuous
    assert np.allclose(f, fd_force, atol=1e-8 * scale) and np.allclose(t, fd_torque, atol=1e-8 * scale)


@pytest.mark.parametrize("name", ["stretch", "bend", "twist"])
def test_energy_is_invariant_under_rigid_motions(name):
    rest, x, q = rest_and_state(6)
    term = terms(rest)[name]
    u0 = float(energy(term, x, q))
    turn = quat([1.0, -2.0, 0.5], 2.2)
    moved_x = x @ matrix(turn).T + np.array([3.0, -1.0, 7.0])
    moved_q = compose(np.broadcast_to(turn, q.shape), q)
    assert u0 > 0.05
    assert float(energy(term, x + np.array([3.0, -1.0, 7.0]), q)) == pytest.approx(u0, rel=1e-13)
    assert float(energy(term, moved_x, moved_q)) == pytest.approx(u0, rel=1e-12)


@pytest.mark.parametrize("name", ["stretch", "bend", "twist"])
def test_internal_terms_exert_no_net_force_or_torque(name):
    rest, x, q = rest_and_state(7)
    f, t = (np.asarray(a) for a in forces(terms(rest)[name], x, q))
    scale = max(np.abs(f).max(), np.abs(t).max())
    assert scale > 0.1
    assert np.allclose(f.sum(axis=0), 0, atol=1e-13 * scale)
    assert np.allclose(np.sum(np.cross(x, f) + t, axis=0), 0, atol=1e-12 * scale * np.abs(x).max())


# --- dtype ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["stretch", "bend", "twist"])
def test_float32_in_float32_out(name):
    rest, x, q = rest_and_state(8)
    term32 = terms(rest, jnp.float32)[name]
    x32, q32 = jnp.asarray(x, jnp.float32), jnp.asarray(q, jnp.float32)
    u = energy(term32, x32, q32)
    f, t = forces(term32, x32, q32)
    assert u.dtype == f.dtype == t.dtype == jnp.float32
    u64 = float(energy(terms(rest)[name], x, q))
    assert float(u) == pytest.approx(u64, rel=1e-4)
    # Python-float parameters (weakly typed) keep float32 too; float64 in stays float64
    if name == "stretch":
        weak = Stretch(KS, 1.0)
    else:
        weak = (Bend if name == "bend" else Twist)(KB, term32.rest_rotations)
    assert energy(weak, x32, q32).dtype == jnp.float32
    assert energy(terms(rest)[name], x, q).dtype == jnp.float64
    # float64 parameters (a model built in float64) on a float32 state: the state's dtype wins
    u_mixed = energy(terms(rest)[name], x32, q32)
    assert u_mixed.dtype == jnp.float32
    assert float(u_mixed) == pytest.approx(u64, rel=1e-4)
