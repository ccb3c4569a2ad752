"""Scalar mobility functions, pair blocks and dense matrices: C¹ joins, regression numbers, symmetry
and definiteness.

Sources: docs/physics.md §2.4 (the table of the eleven functions with their value and slope at ρ = 2, and
the regression numbers at ρ = 3 and ρ = 1.5) and §0 #2, #3.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.hydro._basis import from_five, to_five
from jaxfiber.hydro._pair import fts_apply, fts_block
from jaxfiber.hydro._scalars import far_scalars, overlap_scalars, pair_scalars

RTOL_EXACT = 1e-13  # rational numbers evaluated in float64
ATOL_TABLE7 = 6e-7  # §2.4 regression numbers, printed with ≤ 7 decimals / ~5 significant digits
SPD_RTOL = 1e-12  # symmetry error and negative-eigenvalue tolerance relative to the largest entry

_block = jax.jit(fts_block)
_apply = jax.jit(fts_apply)

# docs/physics.md §2.4: value and slope at ρ = 2 of each function (DBB normalisation).
AT_CONTACT = {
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
SELF_VALUES = {
    "xa": 1,
    "ya": 1,
    "yb": 0,
    "xc": 0.75,
    "yc": 0.75,
    "xg": 0,
    "yg": 0,
    "yh": 0,
    "xm": 0.9,
    "ym": 0.9,
    "zm": 0.9,
}


def _grad(branch, name):
    return jax.grad(lambda r: getattr(branch(r), name))


@pytest.mark.parametrize("name", sorted(AT_CONTACT))
def test_scalar_function_is_continuous_and_c1_at_contact(name):
    """Far branch, overlap branch and the joined function all have the §2.4 value and slope at ρ
    = 2 (to 1e-13), the joined gradient is finite there, and one-sided values at ρ = 2 ∓ 1e-7
    agree with the linearisation."""
    value, slope = AT_CONTACT[name]
    two = jnp.asarray(2.0)
    for branch in (far_scalars, overlap_scalars, pair_scalars):
        np.testing.assert_allclose(getattr(branch(two), name), value, rtol=RTOL_EXACT, atol=1e-15)
        np.testing.assert_allclose(_grad(branch, name)(two), slope, rtol=RTOL_EXACT, atol=1e-15)
    h = 1e-7
    for side in (
        -1.0,
        1.0,
    ):  # the joined function takes the overlap branch below 2 and the far branch above
        rho = jnp.asarray(2.0 + side * h)
        np.testing.assert_allclose(getattr(pair_scalars(rho), name), value + side * h * slope, atol=1e-13)
        np.testing.assert_allclose(_grad(pair_scalars, name)(rho), slope, atol=1e-6)


@pytest.mark.parametrize("name", sorted(SELF_VALUES))
def test_overlap_branch_equals_self_mobility_at_zero_separation(name):
    """ρ = 0: x^a = y^a = 1, x^c = y^c = 3/4, x^m = y^m = z^m = 9/10, others 0 (§2.4), exactly;
    gradient finite."""
    zero = jnp.asarray(0.0)
    np.testing.assert_allclose(getattr(pair_scalars(zero), name), SELF_VALUES[name], rtol=RTOL_EXACT, atol=1e-16)
    assert np.isfinite(_grad(pair_scalars, name)(zero))


# §2.4 regression numbers: η = a = 1, α at (ρ, 0, 0), β at the origin; contribution of β to α.
F_B = np.array([1.0, 2.0, 3.0])
T_B = np.array([0.5, -1.0, 2.0])
S_B = np.array([[1.0, 0.3, -0.2], [0.3, -0.4, 0.5], [-0.2, 0.5, -0.6]])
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
def test_pair_contribution_matches_regression_numbers(rho):
    """Dense 11×11 pair block and the matrix-free vector form both reproduce §2.4 (U, Ω, −E) at ρ
    = 3 and ρ = 1.5 to ±6e-7 (the printed precision), and agree with each other to 1e-15."""
    u_ref, w_ref, minus_e_ref = (np.asarray(v) for v in REGRESSION[rho])
    d = jnp.array([rho, 0.0, 0.0])
    gen = jnp.concatenate([jnp.asarray(F_B), jnp.asarray(T_B), to_five(jnp.asarray(S_B))])
    out = _block(d, 1.0, 1.0) @ gen
    u, w, minus_e = out[:3], out[3:6], from_five(out[6:])
    np.testing.assert_allclose(u, u_ref, atol=ATOL_TABLE7, rtol=0)
    np.testing.assert_allclose(w, w_ref, atol=ATOL_TABLE7, rtol=0)
    np.testing.assert_allclose(minus_e, minus_e_ref, atol=ATOL_TABLE7, rtol=0)
    u2, w2, e5 = _apply(d, 1.0, 1.0, jnp.asarray(F_B), jnp.asarray(T_B), to_five(jnp.asarray(S_B)))
    np.testing.assert_allclose(u2, u, atol=1e-15)
    np.testing.assert_allclose(w2, w, atol=1e-15)
    np.testing.assert_allclose(e5, out[6:], atol=1e-15)


def _configurations():
    """Random clouds (some pairs overlapping), a compressed chain, and a pair exactly at contact
    (N ≤ 10)."""
    rng = np.random.default_rng(1234)
    cloud = rng.uniform(-2.0, 2.0, (10, 3))  # unit radius ⇒ many overlaps
    dense_cloud = rng.uniform(-0.8, 0.8, (8, 3))  # nearly all pairs overlap
    chain = np.stack([0.7 * np.arange(9), 0.1 * np.sin(np.arange(9)), np.zeros(9)], -1)
    contact = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, np.sqrt(3.0), 0.0], [1.0, 0.5, 1.9]])
    return {"cloud": cloud, "dense_cloud": dense_cloud, "chain": chain, "contact": contact}


CONFIGS = _configurations()
MATRIX_FNS = {
    "free_drain": lambda x, a, eta: jf.FreeDrain().matrix(x, a, eta),
    "ft": jax.jit(jf.hydro.ft_matrix),
    "fts": jax.jit(jf.hydro.fts_matrix),
}


def _min_eig_and_asymmetry(m):
    m = np.asarray(m)
    scale = np.abs(m).max()
    return np.linalg.eigvalsh(0.5 * (m + m.T)).min() / scale, np.abs(m - m.T).max() / scale


@pytest.mark.parametrize("config", sorted(CONFIGS))
@pytest.mark.parametrize("level", sorted(MATRIX_FNS))
def test_dense_mobility_is_symmetric_positive_definite(level, config):
    """Symmetric to 1e-12 (relative to the largest entry) and strictly positive definite
    (smallest eigenvalue of the 6N/11N matrix > 1e-6 × largest entry) for overlapping, chained
    and touching configurations."""
    x = jnp.asarray(CONFIGS[config])
    min_eig, asym = _min_eig_and_asymmetry(MATRIX_FNS[level](x, 1.0, 1.0))
    assert asym < SPD_RTOL, asym
    assert min_eig > 1e-6, min_eig


@pytest.mark.parametrize("level", ("ft", "fts"))
def test_coincident_beads_give_positive_semidefinite_matrix_with_self_block_coupling(level):
    """Two coincident beads act as one sphere: their pair block equals the self block exactly
    (1e-15), so the matrix is symmetric positive *semi*-definite with one null vector per
    generalized-force component (6 at FT, 11 at FTS: equal and opposite loads on the two beads);
    all other eigenvalues stay > 1e-6 × largest entry."""
    x = jnp.asarray(CONFIGS["cloud"]).at[4].set(CONFIGS["cloud"][7])
    n, k = x.shape[0], 6 if level == "ft" else 11
    m = np.asarray(MATRIX_FNS[level](x, 1.0, 1.0))
    fields = (3, 3) if level == "ft" else (3, 3, 5)
    offsets = np.cumsum((0,) + fields[:-1]) * n

    def rows(bead):
        return np.concatenate([o + bead * f + np.arange(f) for o, f in zip(offsets, fields, strict=True)])

    np.testing.assert_allclose(m[np.ix_(rows(4), rows(7))], m[np.ix_(rows(4), rows(4))], atol=1e-15)
    np.testing.assert_allclose(m[rows(4)], m[rows(7)], atol=1e-15)
    eig = np.linalg.eigvalsh(m) / np.abs(m).max()
    assert np.all(np.abs(eig[:k]) < 1e-13), eig[: k + 1]
    assert eig[k] > 1e-6, eig[: k + 1]
    assert np.abs(m - m.T).max() / np.abs(m).max() < SPD_RTOL
