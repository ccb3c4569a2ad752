"""Two equal spheres: RPY closed forms, exact two-sphere data, and the PyGRPY Stokes radius
(docs/physics.md §0, §2.4, §3.1).

Mobility functions are read off jaxfiber's dense matrices (field-major layout `[U(3N), Ω(3N),
(−E)(5N)]`, see `jaxfiber/_hydro/_assembly.py`). Resistances come from the mobility with the
stresslets eliminated by the Schur complement, M_eff = M_uu − M_us M_ss⁻¹ M_su (rigid beads, no
imposed strain), R = M_eff⁻¹.
"""

import equinox as eqx
import jax
import numpy as np
import pytest

import jaxfiber as jf

ATOL_TABLE6 = 6e-7  # §3.1 table printed with 6 decimals (round-off ≤ 5e-7)
ATOL_TABLE5 = 6e-6  # values printed with 5 decimals
RTOL_EXACT = 1e-12  # closed forms evaluated in float64
PI = np.pi

ft_matrix = jax.jit(jf.hydro.ft_matrix)
fts_matrix = jax.jit(jf.hydro.fts_matrix)
rigid = eqx.filter_jit(jf.rigid_body_response)

# docs/physics.md §3.1, Kim & Karrila normalisation (a: 1/(6πηa), b: 1/(4πηa²), c: 1/(8πηa³)),
# d = (x₂ − x₁)/r.
# s' → (exact, RPY) for xa12, ya12, yb12, xc12, yc12, and exact xa11, ya11, yb11, xc11, yc11.
KK_TABLE = {
    2.1: {
        "xa12": (0.700721, 0.606306),
        "ya12": (0.417674, 0.411133),
        "yb12": (-0.115933, -0.113379),
        "xc12": (0.111931, 0.107980),
        "yc12": (-0.023091, -0.053990),
        "self": (0.835613, 0.974065, 0.024635, 0.985189, 0.878824),
    },
    2.5: {
        "xa12": (0.562687, 0.536000),
        "ya12": (0.332484, 0.332000),
        "yb12": (-0.080223, -0.080000),
        "xc12": (0.064213, 0.064000),
        "yc12": (-0.027838, -0.032000),
        "self": (0.923383, 0.993896, 0.004621, 0.997168, 0.974187),
    },
    3.0: {
        "xa12": (0.470760, 0.462963),
        "ya12": (0.268565, 0.268519),
        "yb12": (-0.055584, -0.055556),
        "xc12": (0.037051, 0.037037),
        "yc12": (-0.017839, -0.018519),
        "self": (0.961280, 0.998237, 0.001063, 0.999418, 0.992894),
    },
    4.0: {
        "xa12": (0.360471, 0.359375),
        "ya12": (0.195314, 0.195313),
        "yb12": (-0.031251, -0.031250),
        "xc12": (0.015625, 0.015625),
        "yc12": (-0.007769, -0.007813),
        "self": (0.986769, 0.999716, 0.000120, 0.999948, 0.998914),
    },
}


def _pair(rho, a=1.0):
    """Sphere 1 at the origin, sphere 2 at (ρa, 0, 0): d = e_x."""
    return np.array([[0.0, 0.0, 0.0], [rho * a, 0.0, 0.0]])


def _kk_mobility_functions(m, a, eta):
    """K&K mobility functions of a 2-bead FT (or FT part of FTS) matrix, field-major (U1 U2 Ω1
    Ω2)."""
    u1, u2, w1, w2 = 0, 3, 6, 9
    x, y, z = 0, 1, 2
    return {
        "xa11": m[u1 + x, u1 + x] * 6 * PI * eta * a,
        "ya11": m[u1 + y, u1 + y] * 6 * PI * eta * a,
        "yb11": m[w1 + y, u1 + z] * 4 * PI * eta * a**2,
        "xc11": m[w1 + x, w1 + x] * 8 * PI * eta * a**3,
        "yc11": m[w1 + y, w1 + y] * 8 * PI * eta * a**3,
        "xa12": m[u1 + x, u2 + x] * 6 * PI * eta * a,
        "ya12": m[u1 + y, u2 + y] * 6 * PI * eta * a,
        # Ω₁ = b¹² · F₂ with b¹²_ij = y^b ε_ijk d_k, d = e_x ⇒ b_yz = +y^b
        "yb12": m[w1 + y, u2 + z] * 4 * PI * eta * a**2,
        "xc12": m[w1 + x, w2 + x] * 8 * PI * eta * a**3,
        "yc12": m[w1 + y, w2 + y] * 8 * PI * eta * a**3,
    }


def _effective_ft_mobility(x, a, eta, level):
    """6N mobility for rigid beads in a quiescent fluid (stresslets eliminated by the Schur
    complement at FTS)."""
    n = x.shape[0]
    if level == "ft":
        return np.asarray(ft_matrix(x, a, eta))
    m = np.asarray(fts_matrix(x, a, eta))
    k = 6 * n
    return m[:k, :k] - m[:k, k:] @ np.linalg.solve(m[k:, k:], m[k:, :k])


@pytest.mark.parametrize("rho", sorted(KK_TABLE))
@pytest.mark.parametrize("level", ("ft", "fts"))
def test_two_sphere_mobility_functions_match_rpy_closed_forms(rho, level):
    """Pair mobility functions = K&K 'RPY' column of §3.1 (±6e-7, the table's rounding) and the
    §3.1 closed forms (1e-12); self functions exactly 1, 1, 0, 1, 1. Distances and viscosity ≠ 1
    check the dimensional prefactors."""
    a, eta = 0.8, 1.7
    x = _pair(rho, a)
    m = np.asarray(ft_matrix(x, a, eta) if level == "ft" else fts_matrix(x, a, eta))
    got = _kk_mobility_functions(m, a, eta)
    row = KK_TABLE[rho]
    for name in ("xa12", "ya12", "yb12", "xc12", "yc12"):
        np.testing.assert_allclose(got[name], row[name][1], atol=ATOL_TABLE6, rtol=0, err_msg=name)
    closed = {
        "xa12": 3 / (2 * rho) - 1 / rho**3,
        "ya12": 3 / (4 * rho) + 1 / (2 * rho**3),
        "yb12": -1 / (2 * rho**2),
        "xc12": 1 / rho**3,
        "yc12": -1 / (2 * rho**3),
    }
    for name, value in closed.items():
        np.testing.assert_allclose(got[name], value, rtol=RTOL_EXACT, err_msg=name)
    for name, value in zip(("xa11", "ya11", "yb11", "xc11", "yc11"), (1, 1, 0, 1, 1), strict=True):
        np.testing.assert_allclose(got[name], value, rtol=RTOL_EXACT, atol=1e-15, err_msg=name)


def test_rpy_pair_functions_approach_exact_data_with_distance():
    """Model error vs the exact two-sphere mobility (§3.1): |RPY − exact| of x^a_12 and y^a_12
    decreases with s' and is below 0.4% at s' = 4 (computed from jaxfiber's matrix; table values
    to 6 decimals)."""
    errs = []
    for rho in sorted(KK_TABLE):
        got = _kk_mobility_functions(np.asarray(ft_matrix(_pair(rho), 1.0, 1.0)), 1.0, 1.0)
        errs.append([abs(got[k] - KK_TABLE[rho][k][0]) / abs(KK_TABLE[rho][k][0]) for k in ("xa12", "ya12")])
    errs = np.array(errs)
    assert np.all(np.diff(errs[:, 0]) < 0), errs
    assert np.all(np.diff(errs[:, 1]) < 0), errs
    assert errs[-1].max() < 4e-3, errs


def test_fts_resistance_at_four_radii_is_close_to_exact_resistance():
    """Schur-complement FTS resistance at s' = 4 vs exact XA, YA, XC, YC (§3.1 resistance table,
    5 decimals): model (no lubrication) error < 0.5% on every function; RPY values pinned to
    ±1e-5 (computed once here)."""
    a, eta = 1.0, 1.0
    r = np.linalg.inv(_effective_ft_mobility(_pair(4.0, a), a, eta, "fts"))
    got = {
        "XA11": r[0, 0] / (6 * PI),
        "XA12": r[0, 3] / (6 * PI),
        "YA11": r[1, 1] / (6 * PI),
        "YA12": r[1, 4] / (6 * PI),
        "XC11": r[6, 6] / (8 * PI),
        "YC11": r[7, 7] / (8 * PI),
    }
    exact = {
        "XA11": 1.16947,
        "XA12": -0.42721,
        "YA11": 1.04330,
        "YA12": -0.20448,
        "XC11": 1.00030,
        "YC11": 1.00423,
    }
    model = {
        "XA11": 1.16714,
        "XA12": -0.42543,
        "YA11": 1.04303,
        "YA12": -0.20437,
        "XC11": 1.00024,
        "YC11": 1.00405,
    }
    for k in exact:
        assert abs(got[k] - exact[k]) < 5e-3 * abs(exact[k]), (k, got[k], exact[k])
        np.testing.assert_allclose(got[k], model[k], atol=1e-5, err_msg=k)


def _touching_doublet_drag(level):
    """λ_∥, λ_⊥ of two touching spheres translating together without rotating: F₁ = 6πηa λ U."""
    a, eta = 1.0, 1.0
    r = np.linalg.inv(_effective_ft_mobility(_pair(2.0, a), a, eta, level))
    lam_par = (r[0, 0] + r[0, 3]) / (6 * PI * eta * a)  # X^A_11 + X^A_12
    lam_perp = (r[1, 1] + r[1, 4]) / (6 * PI * eta * a)  # Y^A_11 + Y^A_12
    return lam_par, lam_perp


@pytest.mark.parametrize(
    ("level", "par", "perp"),
    [("fts", 0.64205, 0.71996), ("ft", 0.61538, 0.71768)],
)
def test_touching_doublet_drag_matches_rpy_values(level, par, perp):
    """Touching doublet (§0 #4, #5): RPY-model λ_∥, λ_⊥ to the 5 printed decimals (±6e-6); FT λ_∥
    = 8/13 to 1e-12."""
    lam_par, lam_perp = _touching_doublet_drag(level)
    np.testing.assert_allclose(lam_par, par, atol=ATOL_TABLE5)
    np.testing.assert_allclose(lam_perp, perp, atol=ATOL_TABLE5)
    if level == "ft":  # F = 6πηaU/(1 + x^a_12(2)), x^a_12(2) = 5/8
        np.testing.assert_allclose(lam_par, 8 / 13, rtol=RTOL_EXACT)


def test_touching_doublet_drag_vs_exact_within_model_error():
    """Exact λ_∥ = 0.64527, λ_⊥ = 0.72467 (§0 #4, #5). FTS-RPY is within 0.6% (∥) and 1% (⊥), FT
    within 5% and 1%, and adding stresslets moves both values towards the exact ones."""
    exact_par, exact_perp = 0.64527, 0.72467
    fts_par, fts_perp = _touching_doublet_drag("fts")
    ft_par, ft_perp = _touching_doublet_drag("ft")
    assert abs(fts_par / exact_par - 1) < 6e-3
    assert abs(fts_perp / exact_perp - 1) < 1e-2
    assert abs(ft_par / exact_par - 1) < 5e-2
    assert abs(ft_perp / exact_perp - 1) < 1e-2
    assert abs(fts_par - exact_par) < abs(ft_par - exact_par)
    assert abs(fts_perp - exact_perp) < abs(ft_perp - exact_perp)


def test_stokes_radius_of_overlapping_doublet_ft_matches_pygrpy():
    """PyGRPY doc value (§0 #7): two spheres a = 1 at centre distance 1, 6N GRPY ⇒ R_s =
    1.1860816944024204 (1e-12). Rigid friction KᵀM⁻¹K (6×6, about the centroid), inverted; R_s =
    1/(6πη tr(μ_tt)/3)."""
    a, eta = 1.0, 1.0
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    n = 2
    m = np.asarray(ft_matrix(x, a, eta))
    rel = x - x.mean(axis=0)
    k = np.zeros((6 * n, 6))
    for i in range(n):
        k[3 * i : 3 * i + 3, :3] = np.eye(3)
        d = rel[i]
        k[3 * i : 3 * i + 3, 3:] = -np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
        k[3 * n + 3 * i : 3 * n + 3 * i + 3, 3:] = np.eye(3)
    mu = np.linalg.inv(k.T @ np.linalg.solve(m, k))
    radius = 1 / (6 * PI * eta * np.trace(mu[:3, :3]) / 3)
    np.testing.assert_allclose(radius, 1.1860816944024204, rtol=1e-12)


@pytest.mark.parametrize(("level", "expected", "rtol"), [("ft", 1.1860816944024204, 1e-12), ("fts", 1.2123153, 1e-6)])
def test_stokes_radius_of_overlapping_doublet_from_rigid_body_response(level, expected, rtol):
    """Same body through `rigid_body_response` with a prescribed force: for this symmetric body V
    = μ_tt·F, so tr(μ_tt) = (V_x/F_x + 2 V_y/F_y). FT: PyGRPY value to 1e-12; FTS (11N rigid
    body, §0 #7): 1.2123153 to 1e-6."""
    a, eta = 1.0, 1.0
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    vx = rigid(x, bead_radius=a, viscosity=eta, hydrodynamics=level, force=np.array([1.0, 0, 0])).velocity
    vy = rigid(x, bead_radius=a, viscosity=eta, hydrodynamics=level, force=np.array([0, 1.0, 0])).velocity
    np.testing.assert_allclose([vx[1], vx[2], vy[0], vy[2]], 0.0, atol=1e-15)  # no translation–translation coupling
    trace = float(vx[0]) + 2 * float(vy[1])  # μ_yy = μ_zz by symmetry about the x axis
    radius = 1 / (6 * PI * eta * trace / 3)
    np.testing.assert_allclose(radius, expected, rtol=rtol)


def _cross(v):
    """`[v]ₓ` with `[v]ₓ w = v × w`."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@pytest.mark.parametrize("rho", (1.4, 2.0, 3.3, 1000.0))
def test_pair_blocks_match_dimensional_rpy_forms(rho):
    """§2.4 dimensional forms (= PyGRPY `mu`) for the 1→2 pair blocks of the FT matrix, to 1e-12
    relative: μ_tt, μ_rr, and U₁ ← T₂ = (1/8πηr²) T×r̂ (far) / (1/16πηa²)(r/a)(1 − 3r/8a) T×r̂
    (overlap), r̂ = (x₁ − x₂)/r. At r = 1000a μ_tt is also the Oseen tensor (1/8πηr)(I + r̂r̂) to
    3e-6 (the a²/r² correction is 2e-6)."""
    a, eta = 0.9, 1.3
    r = rho * a
    direction = np.array([2.0, -1.0, 2.0]) / 3.0
    x = np.array([[0.1, 0.2, -0.3], [0.1, 0.2, -0.3] - r * direction])
    e = (x[0] - x[1]) / r
    m = np.asarray(ft_matrix(x, a, eta))
    eye, ee = np.eye(3), np.outer(e, e)
    if rho >= 2:
        mu_tt = ((1 + 2 * a**2 / (3 * r**2)) * eye + (1 - 2 * a**2 / r**2) * ee) / (8 * PI * eta * r)
        mu_rr = (3 * ee - eye) / (16 * PI * eta * r**3)
        mu_tr = -_cross(e) / (8 * PI * eta * r**2)
    else:
        mu_tt = ((1 - 9 * r / (32 * a)) * eye + (3 * r / (32 * a)) * ee) / (6 * PI * eta * a)
        mu_rr = (
            (1 - 27 * r / (32 * a) + 5 * r**3 / (64 * a**3)) * eye + (9 * r / (32 * a) - 3 * r**3 / (64 * a**3)) * ee
        ) / (8 * PI * eta * a**3)
        mu_tr = -(r / a) * (1 - 3 * r / (8 * a)) * _cross(e) / (16 * PI * eta * a**2)
    scale = np.abs(mu_tt).max()
    np.testing.assert_allclose(m[0:3, 3:6], mu_tt, rtol=1e-12, atol=1e-14 * scale)
    np.testing.assert_allclose(m[6:9, 9:12], mu_rr, rtol=1e-12, atol=1e-14 * np.abs(mu_rr).max())
    np.testing.assert_allclose(m[0:3, 9:12], mu_tr, rtol=1e-12, atol=1e-14 * np.abs(mu_tr).max())
    np.testing.assert_allclose(m[6:9, 3:6], mu_tr, rtol=1e-12, atol=1e-14 * np.abs(mu_tr).max())  # Ω₁←F₂ likewise
    if rho == 1000.0:
        oseen = (eye + ee) / (8 * PI * eta * r)
        np.testing.assert_allclose(m[0:3, 3:6], oseen, rtol=3e-6, atol=3e-6 * scale)
