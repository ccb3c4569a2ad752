"""Validation of the NumPy oracle ``tests/reference.py`` against the numbers in docs/physics.md.

Plain float64 NumPy, no JAX: these tests check the oracle itself, so that it can later be used to
check jaxfiber. Section numbers refer to ``docs/physics.md``.
"""

import numpy as np
import pytest
import reference as ref

# Named tolerances (absolute unless stated).
ATOL_EXACT = 1e-12  # identities that hold to round-off
ATOL_TABLE7 = 1e-6  # docs/physics.md regression numbers printed with ~7 decimals
ATOL_4DP = 6e-5  # numbers printed to 4 decimal places
ATOL_5DP = 6e-6  # numbers printed to 5 decimal places
FD_ATOL = 1e-8  # central finite-difference slopes of smooth polynomials / rationals

PI = np.pi


def _simple_shear(gamma_dot=1.0):
    L = np.zeros((3, 3))
    L[0, 1] = gamma_dot
    return L


def _chain(n, spacing, axis=(1.0, 0.0, 0.0)):
    """``n`` beads centred at the origin along ``axis`` with the given centre spacing."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    s = spacing * (np.arange(n) - (n - 1) / 2.0)
    return s[:, None] * axis[None, :]


# --------------------------------------------------------------------------------------------------
# Basis and layout
# --------------------------------------------------------------------------------------------------


def test_grpy_basis_is_orthonormal_symmetric_traceless():
    Y = ref.GRPY_BASIS
    assert Y.shape == (5, 3, 3)
    gram = np.einsum("mij,nij->mn", Y, Y)
    np.testing.assert_allclose(gram, np.eye(5), atol=ATOL_EXACT)
    np.testing.assert_allclose(Y, np.transpose(Y, (0, 2, 1)), atol=ATOL_EXACT)
    np.testing.assert_allclose(np.trace(Y, axis1=1, axis2=2), 0.0, atol=ATOL_EXACT)
    s2 = np.sqrt(2.0)
    assert Y[0][0, 1] == pytest.approx(1 / s2) and Y[1][1, 2] == pytest.approx(-1 / s2)
    assert Y[2][2, 2] == pytest.approx(2 / np.sqrt(6.0)) and Y[3][0, 2] == pytest.approx(-1 / s2)
    assert Y[4][0, 0] == pytest.approx(1 / s2) and Y[4][1, 1] == pytest.approx(-1 / s2)


def test_vec5_round_trip_and_contraction():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    S = ref.sym0(A)
    B = ref.sym0(rng.normal(size=(3, 3)))
    np.testing.assert_allclose(ref.vec5_to_tensor(ref.tensor_to_vec5(S)), S, atol=ATOL_EXACT)
    assert ref.tensor_to_vec5(S) @ ref.tensor_to_vec5(B) == pytest.approx(np.sum(S * B), abs=ATOL_EXACT)


def test_grand_mobility_layout_is_bead_major_by_group():
    rng = np.random.default_rng(2)
    x = rng.uniform(-3, 3, size=(3, 3))
    a, eta = 0.7, 1.3
    m = ref.grand_mobility(x, a, eta)
    n = 3
    assert m.shape == (11 * n, 11 * n)
    i, j = 2, 0
    blk = ref.pair_block(x[i], x[j], a, eta)
    rows = np.r_[3 * i : 3 * i + 3, 3 * n + 3 * i : 3 * n + 3 * i + 3, 6 * n + 5 * i : 6 * n + 5 * i + 5]
    cols = np.r_[3 * j : 3 * j + 3, 3 * n + 3 * j : 3 * n + 3 * j + 3, 6 * n + 5 * j : 6 * n + 5 * j + 5]
    np.testing.assert_allclose(m[np.ix_(rows, cols)], blk, atol=ATOL_EXACT)
    # Translational entry [3i+p, 3j+q] is the U_i <- F_j coupling.
    np.testing.assert_allclose(m[3 * i + 1, 3 * j + 2], blk[1, 2], atol=ATOL_EXACT)
    np.testing.assert_allclose(ref.mobility_ft(x, a, eta), m[: 6 * n, : 6 * n], atol=ATOL_EXACT)


def test_self_block_values():
    a, eta = 0.8, 2.0
    blk = ref.self_block(a, eta)
    expected = np.diag(
        [1 / (6 * PI * eta * a)] * 3 + [1 / (8 * PI * eta * a**3)] * 3 + [3 / (20 * PI * eta * a**3)] * 5
    )
    np.testing.assert_allclose(blk, expected, atol=ATOL_EXACT)
    np.testing.assert_allclose(
        ref.mobility_free_drain(np.zeros((2, 3)), a, eta),
        np.diag([expected[0, 0]] * 6 + [expected[3, 3]] * 6),
        atol=ATOL_EXACT,
    )


def test_coincident_distinct_beads_give_self_block():
    a, eta = 1.1, 0.9
    np.testing.assert_allclose(
        ref.pair_block([0.3, -0.2, 0.5], [0.3, -0.2, 0.5], a, eta),
        ref.self_block(a, eta),
        atol=ATOL_EXACT,
    )
    # Continuity of the overlap branch towards r -> 0 from an arbitrary direction.
    np.testing.assert_allclose(
        ref.pair_block([1e-9, 2e-9, -1e-9], [0.0, 0.0, 0.0], a, eta),
        ref.self_block(a, eta),
        atol=1e-8,
    )


# --------------------------------------------------------------------------------------------------
# §2.4 regression numbers
# --------------------------------------------------------------------------------------------------

F_BETA = np.array([1.0, 2.0, 3.0])
T_BETA = np.array([0.5, -1.0, 2.0])
S_BETA = np.array([[1.0, 0.3, -0.2], [0.3, -0.4, 0.5], [-0.2, 0.5, -0.6]])

REGRESSION = {
    3.0: (
        [0.035466, 0.0378042, 0.0468426],
        [0.0007368, 0.0131155, -0.0116419],
        [
            [-0.0137541, -0.0051382, -0.0051382],
            [-0.0051382, 0.0069164, 0.0001965],
            [-0.0051382, 0.0001965, 0.0068378],
        ],
    ),
    1.5: (
        [0.0571549, 0.0914809, 0.1023814],
        [0.0052067, 0.0350483, -0.0325615],
        [
            [-0.0194903, -0.0330961, -0.0315108],
            [-0.0330961, 0.010673, 0.0046394],
            [-0.0315108, 0.0046394, 0.0088172],
        ],
    ),
}


@pytest.mark.parametrize("rho", sorted(REGRESSION))
def test_pair_response_matches_physics_md_regression_numbers(rho):
    """§2.4: eta = a = 1, alpha at (rho, 0, 0), beta at the origin, contribution of beta only."""
    x = np.array([[rho, 0.0, 0.0], [0.0, 0.0, 0.0]])
    m = ref.grand_mobility(x, 1.0, 1.0)
    n = 2
    gen_force = np.zeros(11 * n)  # only bead beta = 1 carries F, T, S
    gen_force[3:6] = F_BETA
    gen_force[3 * n + 3 : 3 * n + 6] = T_BETA
    gen_force[6 * n + 5 : 6 * n + 10] = ref.tensor_to_vec5(S_BETA)
    # Bead alpha (index 0) carries no load, so its rows hold the contribution of beta only.
    v = m @ gen_force
    u_alpha, om_alpha = v[0:3], v[3 * n : 3 * n + 3]
    minus_e_alpha = ref.vec5_to_tensor(v[6 * n : 6 * n + 5])
    u_ref, om_ref, me_ref = REGRESSION[rho]
    np.testing.assert_allclose(u_alpha, u_ref, atol=ATOL_TABLE7)
    np.testing.assert_allclose(om_alpha, om_ref, atol=ATOL_TABLE7)
    np.testing.assert_allclose(minus_e_alpha, me_ref, atol=ATOL_TABLE7)


# --------------------------------------------------------------------------------------------------
# Symmetry / positive definiteness and the scalar functions
# --------------------------------------------------------------------------------------------------


def test_grand_mobility_symmetric_positive_definite_for_overlapping_cloud():
    rng = np.random.default_rng(0)
    a, eta = 1.0, 1.0
    x = rng.uniform(-1.5, 1.5, size=(6, 3))
    dists = [np.linalg.norm(x[i] - x[j]) for i in range(6) for j in range(i)]
    assert min(dists) < 2 * a and max(dists) > 2 * a  # both branches are exercised
    m = ref.grand_mobility(x, a, eta)
    np.testing.assert_allclose(m, m.T, atol=ATOL_EXACT)
    assert np.linalg.eigvalsh(0.5 * (m + m.T)).min() > 0.0
    mft = ref.mobility_ft(x, a, eta)
    assert np.linalg.eigvalsh(mft).min() > 0.0


# Values and slopes at rho = 2 from the §2.4 table.
SCALARS_AT_2 = {
    "xa": (0.625, -0.1875),
    "ya": (0.4375, -0.28125),
    "yb": (-0.1875, 0.1875),
    "xc": (0.09375, -0.140625),
    "yc": (-0.046875, 0.0703125),
    "xg": (0.3375, -0.1125),
    "yg": (0.075, -0.15),
    "yh": (-0.140625, 0.2109375),
    "xm": (-0.225, 0.0),
    "ym": (0.05625, 0.140625),
    "zm": (0.05625, -0.140625),
}


@pytest.mark.parametrize("name", ref.SCALAR_NAMES)
def test_scalar_functions_are_c1_at_contact(name):
    value, slope = SCALARS_AT_2[name]
    h = 1e-5
    far, near = ref.far_scalars, ref.overlap_scalars
    assert far(2.0)[name] == pytest.approx(value, abs=ATOL_EXACT)
    assert near(2.0)[name] == pytest.approx(value, abs=ATOL_EXACT)
    assert ref.scalar_functions(2.0)[name] == pytest.approx(value, abs=ATOL_EXACT)
    assert ref.scalar_functions(2.0 - 1e-12)[name] == pytest.approx(value, abs=1e-10)
    slope_far = (far(2.0 + h)[name] - far(2.0 - h)[name]) / (2 * h)
    slope_near = (near(2.0 + h)[name] - near(2.0 - h)[name]) / (2 * h)
    assert slope_far == pytest.approx(slope, abs=FD_ATOL)
    assert slope_near == pytest.approx(slope, abs=FD_ATOL)


def test_overlap_branch_tends_to_self_values():
    s = ref.scalar_functions(0.0)
    expected = dict(xa=1, ya=1, yb=0, xc=0.75, yc=0.75, xg=0, yg=0, yh=0, xm=0.9, ym=0.9, zm=0.9)
    for k, v in expected.items():
        assert s[k] == pytest.approx(v, abs=ATOL_EXACT)


def test_far_branch_matches_kim_karrila_rpy_values():
    """§3.1: RPY x^a_12, y^a_12, y^b_12 at s' = 3 (K&K: b over 4πηa², c over 8πηa³)."""
    s = ref.scalar_functions(3.0)
    assert s["xa"] == pytest.approx(0.462963, abs=ATOL_TABLE7)
    assert s["ya"] == pytest.approx(0.268519, abs=ATOL_TABLE7)
    assert 2.0 / 3.0 * s["yb"] == pytest.approx(-0.055556, abs=ATOL_TABLE7)
    assert 4.0 / 3.0 * s["xc"] == pytest.approx(0.037037, abs=ATOL_TABLE7)
    assert 4.0 / 3.0 * s["yc"] == pytest.approx(-0.018519, abs=ATOL_TABLE7)


# --------------------------------------------------------------------------------------------------
# Ambient flow and single-sphere limits
# --------------------------------------------------------------------------------------------------


def test_strain_rate_and_vorticity_of_simple_shear():
    E, om = ref.strain_rate_and_vorticity(_simple_shear(2.0))
    np.testing.assert_allclose(E, [[0, 1, 0], [1, 0, 0], [0, 0, 0]], atol=ATOL_EXACT)
    np.testing.assert_allclose(om, [0, 0, -1.0], atol=ATOL_EXACT)
    # Solid-body rotation L x = w x x recovers w.
    w = np.array([0.3, -1.2, 0.7])
    E, om = ref.strain_rate_and_vorticity(ref._cross_matrix(w))
    np.testing.assert_allclose(E, 0.0, atol=ATOL_EXACT)
    np.testing.assert_allclose(om, w, atol=ATOL_EXACT)


def test_single_sphere_in_pure_strain_has_einstein_stresslet():
    a, eta = 0.6, 1.7
    E = np.array([[0.4, 0.3, -0.1], [0.3, -0.1, 0.2], [-0.1, 0.2, -0.3]])
    x = np.array([[0.5, -0.3, 0.2]])
    U, Om, SH = ref.solve_mobility(x, np.zeros((1, 3)), np.zeros((1, 3)), a, eta, E, "fts")
    np.testing.assert_allclose(SH[0], 20 / 3 * PI * eta * a**3 * E, atol=ATOL_EXACT)
    np.testing.assert_allclose(U[0], E @ x[0], atol=ATOL_EXACT)
    np.testing.assert_allclose(Om[0], 0.0, atol=ATOL_EXACT)
    # Same through the rigid-body solve: [eta] = S_p:E / (2 eta E:E V_p) = 5/2.
    res = ref.rigid_body_response(x, a, eta, E, "fts")
    vp = 4 / 3 * PI * a**3
    assert np.sum(res["stresslet"] * E) / (2 * eta * np.sum(E * E) * vp) == pytest.approx(2.5, abs=1e-12)


def test_single_sphere_translation_and_rotation():
    a, eta = 0.5, 2.0
    L = _simple_shear(1.5)
    x = np.array([[0.0, 1.0, 0.0]])
    F = np.array([[1.0, -2.0, 0.5]])
    T = np.array([[0.2, 0.1, -0.3]])
    _, om_inf = ref.strain_rate_and_vorticity(L)
    for level in ref.LEVELS:
        U, Om, _ = ref.solve_mobility(x, F, T, a, eta, L, level)
        np.testing.assert_allclose(U[0], L @ x[0] + F[0] / (6 * PI * eta * a), atol=ATOL_EXACT)
        np.testing.assert_allclose(Om[0], om_inf + T[0] / (8 * PI * eta * a**3), atol=ATOL_EXACT)
        res = ref.rigid_body_response(x, a, eta, L, level, force=F[0], torque=T[0])
        np.testing.assert_allclose(res["velocity"], U[0], atol=ATOL_EXACT)
        np.testing.assert_allclose(res["angular_velocity"], Om[0], atol=ATOL_EXACT)
        np.testing.assert_allclose(res["bead_forces"][0], -F[0], atol=ATOL_EXACT)


# --------------------------------------------------------------------------------------------------
# Two-sphere checks (§0 #4, #5, #7, #13; §3.1)
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "level, direction, expected",
    [("fts", 0, 0.64205), ("ft", 0, 0.61538), ("fts", 1, 0.71996), ("ft", 1, 0.71768)],
)
def test_touching_doublet_translational_drag(level, direction, expected):
    """Both spheres translate with U, no rotation; at FTS stresslets are eliminated (E_inf = 0)."""
    a, eta = 1.0, 1.0
    x = np.array([[0.0, 0.0, 0.0], [2.0 * a, 0.0, 0.0]])
    m = ref.grand_mobility(x, a, eta) if level == "fts" else ref.mobility_ft(x, a, eta)
    v = np.zeros(m.shape[0])  # [U; Omega = 0; -E_inf = 0]
    v[direction] = v[3 + direction] = 1.0
    f = np.linalg.inv(m) @ v
    lam = f[direction] / (6 * PI * eta * a)
    assert f[3 + direction] == pytest.approx(f[direction], rel=1e-12)
    assert lam == pytest.approx(expected, abs=ATOL_5DP)


def test_stokes_radius_of_overlapping_doublet():
    """§0 #7: two spheres a = 1 at distance 1 (PyGRPY doc value at FT; 1.2123153 at FTS)."""
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    for level, expected, tol in [("ft", 1.1860816944024204, 1e-13), ("fts", 1.2123153, 1e-7)]:
        # Rigid-body mobility from unit forces and torques applied to the body.
        mob = np.zeros((6, 6))
        for k in range(6):
            load = np.zeros(6)
            load[k] = 1.0
            res = ref.rigid_body_response(x, 1.0, 1.0, np.zeros((3, 3)), level, load[:3], load[3:])
            mob[:, k] = np.concatenate([res["velocity"], res["angular_velocity"]])
        np.testing.assert_allclose(mob, mob.T, atol=ATOL_EXACT)
        radius = 1.0 / (6 * PI * np.trace(mob[:3, :3]) / 3)
        assert radius == pytest.approx(expected, abs=tol)


@pytest.mark.parametrize("rho, expected", [(3.0, 0.17619), (4.0, 0.07531), (6.0, 0.02261), (10.0, 0.00494)])
def test_batchelor_green_relative_velocity_function(rho, expected):
    """§3.1: A(rho), two force/torque-free spheres in uniaxial extension along their line."""
    a, eta = 1.0, 1.0
    E = np.diag([1.0, -0.5, -0.5])
    x = np.array([[-rho / 2, 0.0, 0.0], [rho / 2, 0.0, 0.0]])
    U, _, _ = ref.solve_mobility(x, np.zeros((2, 3)), np.zeros((2, 3)), a, eta, E, "fts")
    rel = U[1] - U[0]
    big_a = 1.0 - rel[0] / (E @ (x[1] - x[0]))[0]
    assert big_a == pytest.approx(expected, abs=ATOL_5DP)


@pytest.mark.parametrize("rho, expected", [(2.0, 1.33333), (3.0, 1.15714), (4.0, 1.07113), (10.0, 1.00490)])
def test_pair_stresslet_in_uniaxial_extension(rho, expected):
    a, eta = 1.0, 1.0
    E = np.diag([1.0, -0.5, -0.5])
    x = np.array([[-rho / 2, 0.0, 0.0], [rho / 2, 0.0, 0.0]])
    _, _, SH = ref.solve_mobility(x, np.zeros((2, 3)), np.zeros((2, 3)), a, eta, E, "fts")
    for i in range(2):
        assert SH[i][0, 0] / (20 / 3 * PI * eta * a**3 * E[0, 0]) == pytest.approx(expected, abs=ATOL_5DP)


# --------------------------------------------------------------------------------------------------
# Many-sphere checks (§0 #6, #9; §3.6)
# --------------------------------------------------------------------------------------------------

DBB_FIG1_FTS_RPY = [0.5023, 0.5031, 0.5058, 0.5106, 0.5186, 0.5316, 0.5553, 0.6176]


@pytest.mark.parametrize("level", ["fts", "ft"])
def test_dbb_fig1_sedimenting_chain(level):
    """§0 #6: 15 torque-free spheres, spacing 4a, equal forces perpendicular to the chain."""
    a, eta, n = 1.0, 1.0, 15
    x = _chain(n, 4.0 * a)
    F = np.tile([0.0, 0.0, 1.0], (n, 1))
    U, _, _ = ref.solve_mobility(x, F, np.zeros((n, 3)), a, eta, np.zeros((3, 3)), level)
    lam = 1.0 / (6 * PI * eta * a * U[:, 2])
    np.testing.assert_allclose(lam[7:], DBB_FIG1_FTS_RPY, atol=ATOL_4DP)
    np.testing.assert_allclose(lam[7::-1], lam[7:], atol=ATOL_EXACT)  # symmetric about the centre


def test_free_drain_rigid_chain_shape_factor():
    """§1.3, §0 #9: (omega - Omega_inf)_z = B gamma_dot / 2, B = (N^2-1)/(N^2+3), for p = e_x."""
    n, a, eta, gamma_dot = 10, 1.0, 1.0, 1.0
    x = _chain(n, 2.0 * a)
    L = _simple_shear(gamma_dot)
    res = ref.rigid_body_response(x, a, eta, L, "free_drain")
    _, om_inf = ref.strain_rate_and_vorticity(L)
    b = (n**2 - 1) / (n**2 + 3)
    np.testing.assert_allclose(res["angular_velocity"] - om_inf, [0, 0, b * gamma_dot / 2], atol=ATOL_EXACT)
    np.testing.assert_allclose(res["velocity"], 0.0, atol=ATOL_EXACT)
    r_e = np.sqrt((1 + b) / (1 - b))
    assert r_e == pytest.approx(7.1063, abs=ATOL_4DP)
    assert 2 * PI * (r_e + 1 / r_e) == pytest.approx(45.535, abs=5e-4)


@pytest.mark.parametrize("phi", [0.0, np.pi / 4, 0.3])
def test_free_drain_rigid_chain_instantaneous_viscosity(phi):
    """§3.6, free drain, in the shear plane:

    [eta](phi) = 5/2 + (3/8)(N^2-1)[(1-B) cos^2 2phi + sin^2 2phi].
    """
    n, a, eta, gamma_dot = 10, 1.0, 1.0, 1.0
    x = _chain(n, 2.0 * a, axis=(np.cos(phi), np.sin(phi), 0.0)) + np.array([0.3, -0.4, 0.1])
    res = ref.rigid_body_response(x, a, eta, _simple_shear(gamma_dot), "free_drain")
    b = (n**2 - 1) / (n**2 + 3)
    vp = n * 4 / 3 * PI * a**3
    expected = 2.5 + 3 / 8 * (n**2 - 1) * ((1 - b) * np.cos(2 * phi) ** 2 + np.sin(2 * phi) ** 2)
    assert res["stresslet"][0, 1] / (eta * gamma_dot * vp) == pytest.approx(expected, abs=1e-10)


@pytest.mark.parametrize("level", ref.LEVELS)
def test_rigid_body_forces_reproduce_rigid_motion(level):
    """Rigid-body bead loads fed back into solve_mobility give the rigid motion and the net load."""
    rng = np.random.default_rng(5)
    a, eta, n = 1.0, 1.0, 5
    x = _chain(n, 1.8 * a, axis=(1.0, 0.5, -0.3)) + 0.2 * rng.normal(size=(n, 3))
    L = rng.normal(size=(3, 3))
    force, torque = np.array([0.3, -0.2, 0.5]), np.array([-0.1, 0.4, 0.2])
    res = ref.rigid_body_response(x, a, eta, L, level, force=force, torque=torque)
    F, T = -res["bead_forces"], -res["bead_torques"]
    d = x - x.mean(axis=0)
    np.testing.assert_allclose(F.sum(axis=0), force, atol=1e-10)
    np.testing.assert_allclose(np.cross(d, F).sum(axis=0) + T.sum(axis=0), torque, atol=1e-10)
    U, Om, _ = ref.solve_mobility(x, F, T, a, eta, L, level)
    V, w = res["velocity"], res["angular_velocity"]
    np.testing.assert_allclose(U, V + np.cross(w, d), atol=1e-10)
    np.testing.assert_allclose(Om, np.tile(w, (n, 1)), atol=1e-10)
