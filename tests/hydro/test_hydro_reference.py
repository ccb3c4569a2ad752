"""jaxfiber vs the independent NumPy double-loop oracle `tests/reference.py`, and dense vs
matrix-free paths.

One random configuration of 9 beads (a = 0.9) with several overlapping pairs and one pair exactly
at contact, random forces and torques and a general traceless velocity gradient. All paths must
agree to RTOL (1e-10 relative to the largest entry of each result): dense Cholesky paths agree with
the oracle to ~1e-14; the matrix-free paths are limited by the conjugate-gradient tolerance
(rtol = atol = 1e-12).
"""

import equinox as eqx
import jax
import numpy as np
import pytest
import reference as ref

import jaxfiber as jf

RTOL = 1e-10  # relative to max |entry| of the compared quantity
# Dense matrices vs the oracle: same formulas, different code, float64 round-off.
RTOL_MATRIX = 1e-13

solve = eqx.filter_jit(jf.solve_mobility)
rigid = eqx.filter_jit(jf.rigid_body_response)


def _configuration():
    rng = np.random.default_rng(7)
    x = rng.uniform(-3.0, 3.0, (9, 3))
    x[1] = x[0] + np.array([1.2, 0.3, -0.4])  # overlapping pair
    x[2] = x[0] + np.array([0.0, 0.0, 2 * 0.9])  # exactly at contact with bead 0 (a = 0.9)
    x[5] = x[4] + np.array([0.5, 0.5, 0.5])  # deep overlap
    forces = rng.normal(size=(9, 3))
    torques = rng.normal(size=(9, 3))
    grad_u = rng.normal(size=(3, 3))
    grad_u -= np.trace(grad_u) / 3 * np.eye(3)
    return x, forces, torques, grad_u


X, FORCES, TORQUES, GRAD_U = _configuration()
A, ETA = 0.9, 1.4
N = X.shape[0]


def _assert_close(actual, desired, rtol=RTOL, what=""):
    desired = np.asarray(desired)
    scale = max(np.abs(desired).max(), 1e-300)
    np.testing.assert_allclose(np.asarray(actual), desired, rtol=0, atol=rtol * scale, err_msg=what)


def test_fixture_has_overlaps_and_a_contact():
    """Guard: the configuration really contains overlapping pairs (r < 2a) and a pair at r = 2a."""
    r = np.linalg.norm(X[:, None] - X[None], axis=-1)[np.triu_indices(N, 1)]
    assert np.sum(r < 2 * A) >= 2
    assert np.any(np.abs(r - 2 * A) < 1e-14)


@pytest.mark.parametrize("level", ("free_drain", "ft", "fts"))
def test_dense_matrices_match_reference(level):
    """FreeDrain().matrix / ft_matrix / fts_matrix equal mobility_free_drain / mobility_ft /
    grand_mobility entry by entry (same field-major layout and GRPY 5-basis), to 1e-13 relative."""
    if level == "free_drain":
        got, want = jf.FreeDrain().matrix(X, A, ETA), ref.mobility_free_drain(X, A, ETA)
    elif level == "ft":
        got, want = jax.jit(jf.hydro.ft_matrix)(X, A, ETA), ref.mobility_ft(X, A, ETA)
    else:
        got, want = jax.jit(jf.hydro.fts_matrix)(X, A, ETA), ref.grand_mobility(X, A, ETA)
    _assert_close(got, want, RTOL_MATRIX, level)


@pytest.mark.parametrize(
    "hydro",
    [jf.FreeDrain(), jf.ForceTorque(chunk_size=4), jf.ForceTorqueStresslet(chunk_size=4)],
    ids=["free_drain", "ft", "fts"],
)
def test_matrix_free_apply_equals_dense_matrix_product(hydro):
    """`apply` (chunked mat-vec, chunk 4 with N = 9 so the last chunk is partial) = dense matrix
    @ v, to 1e-13."""
    v = np.random.default_rng(3).normal(size=hydro.n_per_bead * N)
    dense = eqx.filter_jit(lambda h, x, v: h.matrix(x, A, ETA) @ v)(hydro, X, v)
    free = eqx.filter_jit(lambda h, x, v: h.apply(x, v, A, ETA))(hydro, X, v)
    _assert_close(free, dense, RTOL_MATRIX, hydro.name)


# Default chunk size here (one chunk for N = 9): the partial-chunk path is covered by the apply
# test above, and a second code path per solve would double the compile time.
HYDRO = {
    "free_drain": {"dense": "free_drain"},
    "ft": {"dense": jf.ForceTorque(), "matrix_free": jf.ForceTorque(matrix_free=True)},
    "fts": {
        "dense": jf.ForceTorqueStresslet(),
        "matrix_free": jf.ForceTorqueStresslet(matrix_free=True),
    },
}


@pytest.mark.parametrize("level", sorted(HYDRO))
def test_solve_mobility_dense_matrix_free_and_reference_agree(level):
    """Velocities, angular velocities and stresslets: dense = matrix-free =
    reference.solve_mobility to 1e-10."""
    u_ref, w_ref, s_ref = ref.solve_mobility(X, FORCES, TORQUES, A, ETA, GRAD_U, level)
    for path, hydro in HYDRO[level].items():
        res = solve(
            X,
            FORCES,
            TORQUES,
            bead_radius=A,
            viscosity=ETA,
            velocity_gradient=GRAD_U,
            hydrodynamics=hydro,
        )
        _assert_close(res.velocities, u_ref, what=f"{level} {path} U")
        _assert_close(res.angular_velocities, w_ref, what=f"{level} {path} Ω")
        if level == "ft":
            np.testing.assert_array_equal(res.stresslets, 0.0)
        else:
            _assert_close(res.stresslets, s_ref, what=f"{level} {path} S")


@pytest.mark.parametrize("level", sorted(HYDRO))
def test_rigid_body_response_dense_matrix_free_and_reference_agree(level):
    """Rigid cluster under force + torque in the flow: velocity, angular velocity, particle
    stresslet, bead forces and torques: dense = matrix-free (CG) = reference.rigid_body_response
    to 1e-10."""
    force, torque = np.array([0.4, -0.2, 1.1]), np.array([-0.3, 0.8, 0.25])
    want = ref.rigid_body_response(X, A, ETA, GRAD_U, level, force=force, torque=torque)
    for path, hydro in HYDRO[level].items():
        res = rigid(
            X,
            bead_radius=A,
            viscosity=ETA,
            velocity_gradient=GRAD_U,
            hydrodynamics=hydro,
            force=force,
            torque=torque,
        )
        for key in ("velocity", "angular_velocity", "stresslet", "bead_forces", "bead_torques"):
            _assert_close(getattr(res, key), want[key], what=f"{level} {path} {key}")
