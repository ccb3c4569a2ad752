"""Bead chains: the DBB 1987 sedimenting chain, mirror symmetry, and rigid chains in shear
(docs/physics.md §0, §1.3, §3.3)."""

import equinox as eqx
import numpy as np
import pytest

import jaxfiber as jf

RTOL_EXACT = 1e-12  # closed forms evaluated in float64
ATOL_4DP = 1e-4  # FTS-RPY values printed to 4 decimals (§0 #6)
ATOL_DBB = 1e-3  # DBB 1987 Fig. 1 values scraped from the figure (§0 #6)

solve = eqx.filter_jit(jf.solve_mobility)
_rigid = eqx.filter_jit(jf.rigid_body_response)


def rigid(x, grad_u, level, force=np.zeros(3), torque=np.zeros(3)):
    """Rigid-body call with one argument structure for every test, so each (N, level) compiles
    once."""
    return _rigid(
        x,
        bead_radius=1.0,
        viscosity=1.0,
        velocity_gradient=np.asarray(grad_u),
        hydrodynamics=level,
        force=force,
        torque=torque,
    )


def _shear(gamma):
    return np.asarray(jf.simple_shear(gamma).velocity_gradient)


def _chain(n, spacing, direction=(1.0, 0.0, 0.0)):
    """`n` beads centred on the origin along `direction`, centre-to-centre `spacing`."""
    p = np.asarray(direction, dtype=float)
    p = p / np.linalg.norm(p)
    return (spacing * (np.arange(n) - (n - 1) / 2))[:, None] * p[None, :]


# docs/physics.md §0 #6: λ_i = F/(6πηa U_i), bead 8 (centre) … bead 15 (end).
DBB_FTS_RPY = [0.5023, 0.5031, 0.5058, 0.5106, 0.5186, 0.5316, 0.5553, 0.6176]
DBB_SCRAPED = [0.5018, 0.5029, 0.5054, 0.5102, 0.5183, 0.5321, 0.5559, 0.6170]


@pytest.mark.parametrize("level", ("fts", "ft"))
def test_dbb_fig1_fifteen_sphere_chain_sedimenting_broadside(level):
    """15 spheres, spacing 4a along x, equal forces along −y, no torque, quiescent: λ_i from
    centre to end equal the FTS-RPY values of §0 #6 to ±1e-4 (FT identical to 4 d.p.) and the DBB
    figure to ±1e-3; mirror-symmetric (1e-13)."""
    a, eta, f = 1.0, 1.0, 1.0
    x = _chain(15, 4.0 * a)
    forces = np.tile([0.0, -f, 0.0], (15, 1))
    res = solve(x, forces, None, bead_radius=a, viscosity=eta, hydrodynamics=level)
    u = np.asarray(res.velocities)
    lam = f / (6 * np.pi * eta * a * -u[:, 1])
    np.testing.assert_allclose(lam[7:], DBB_FTS_RPY, atol=ATOL_4DP, rtol=0)
    np.testing.assert_allclose(lam[7:], DBB_SCRAPED, atol=ATOL_DBB, rtol=0)
    np.testing.assert_allclose(lam, lam[::-1], rtol=1e-13)
    np.testing.assert_allclose(u[:, 2], 0.0, atol=1e-15)  # no motion out of the plane of chain and force


@pytest.mark.parametrize("level", ("fts", "ft"))
def test_symmetric_chain_spins_antisymmetrically(level):
    """7 beads, spacing 2a along x, equal forces along y: Ω_z,i = −Ω_z,N+1−i, the centre bead
    does not spin and the other components vanish (all to 1e-13 relative to max |Ω_z|);
    velocities mirror-symmetric (1e-13 relative)."""
    x = _chain(7, 2.0)
    forces = np.tile([0.0, 1.0, 0.0], (7, 1))
    res = solve(x, forces, None, bead_radius=1.0, viscosity=1.0, hydrodynamics=level)
    w = np.asarray(res.angular_velocities)
    scale = np.abs(w[:, 2]).max()
    assert scale > 1e-3  # the end beads do spin (the test is not vacuous)
    np.testing.assert_allclose(w[:, 2], -w[::-1, 2], rtol=0, atol=1e-13 * scale)
    assert abs(w[3, 2]) < 1e-13 * scale
    np.testing.assert_allclose(w[:, :2], 0.0, atol=1e-13 * scale)
    u = np.asarray(res.velocities)
    np.testing.assert_allclose(u, u[::-1], rtol=0, atol=1e-13 * np.abs(u).max())


def _shape_factor(n):
    return (n**2 - 1) / (n**2 + 3)


@pytest.mark.parametrize("n", (2, 5, 10))
def test_free_drain_rigid_chain_in_shear_has_closed_form_shape_factor(n):
    """Touching free-draining chain along the flow direction in simple shear: (ω − Ω∞)_z = Bγ̇/2
    with B = (N²−1)/(N²+3) (§1.3, exact) to 1e-12; no translation of the centre, no other
    rotation (1e-14)."""
    gamma = 1.7
    x = _chain(n, 2.0)
    res = rigid(x, _shear(gamma), "free_drain")
    w = np.asarray(res.angular_velocity)
    np.testing.assert_allclose(w[2] - (-gamma / 2), _shape_factor(n) * gamma / 2, rtol=RTOL_EXACT)
    np.testing.assert_allclose(w[:2], 0.0, atol=1e-14)
    np.testing.assert_allclose(res.velocity, 0.0, atol=1e-14)


@pytest.mark.parametrize("level", ("free_drain", "ft", "fts"))
def test_rigid_chain_follows_jeffery_cos_two_phi_law(level):
    """Axisymmetric body in the shear plane at angle φ: (ω − Ω∞)_z = B(γ̇/2)cos2φ with one B per
    body (Bretherton). B from φ = 0 reproduces φ = π/6 and φ = π/3 to 1e-10 relative; free drain
    gives the closed-form B (1e-12); hydrodynamic interactions make the chain effectively more
    slender: B_free-drain < B < 1 (for N = 5 the Cox slender-body estimate r_e = 4.887 gives B =
    0.92)."""
    n, gamma = 5, 1.0

    def rotation_rate(phi):
        x = _chain(n, 2.0, (np.cos(phi), np.sin(phi), 0.0)) + np.array([0.3, -0.2, 0.1])
        res = rigid(x, _shear(gamma), level)
        return float(res.angular_velocity[2]) + gamma / 2

    b = rotation_rate(0.0) / (gamma / 2)
    for phi in (np.pi / 6, np.pi / 3):
        np.testing.assert_allclose(rotation_rate(phi), b * gamma / 2 * np.cos(2 * phi), rtol=1e-10)
    if level == "free_drain":
        np.testing.assert_allclose(b, _shape_factor(n), rtol=RTOL_EXACT)
    else:
        assert _shape_factor(n) < b < 1, b


@pytest.mark.parametrize("level", ("free_drain", "ft", "fts"))
def test_rigid_body_moves_every_bead_rigidly_and_balances_the_load(level):
    """Rigid bent chain under force + torque in a general linear flow: bead forces sum to −F and
    bead torques plus moments to −T about the centre (1e-12 relative); the solve_mobility
    velocities of the beads under those bead loads are exactly V + ω×(x − x_c) and ω (1e-10
    relative)."""
    x = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.9, 0.6, 0.0], [5.5, 1.7, 0.4], [6.8, 3.2, 0.9]])
    grad_u = np.array([[0.1, 0.8, 0.0], [0.2, -0.3, 0.4], [-0.5, 0.1, 0.2]])
    force = np.array([0.3, -1.0, 0.5])
    torque = np.array([0.2, 0.4, -0.7])
    res = rigid(x, grad_u, level, force, torque)
    rel = np.asarray(x - x.mean(axis=0))
    bf, bt = np.asarray(res.bead_forces), np.asarray(res.bead_torques)
    np.testing.assert_allclose(bf.sum(0), -force, rtol=RTOL_EXACT, atol=1e-13)
    np.testing.assert_allclose(bt.sum(0) + np.cross(rel, bf).sum(0), -torque, rtol=RTOL_EXACT, atol=1e-13)
    check = solve(x, -bf, -bt, bead_radius=1.0, viscosity=1.0, velocity_gradient=grad_u, hydrodynamics=level)
    v, w = np.asarray(res.velocity), np.asarray(res.angular_velocity)
    u_rigid = v[None] + np.cross(w[None], rel)
    scale = np.abs(u_rigid).max()
    np.testing.assert_allclose(check.velocities, u_rigid, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(check.angular_velocities, np.broadcast_to(w, (5, 3)), rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(check.stresslets, res.bead_stresslets, rtol=0, atol=1e-10 * np.abs(res.stresslet).max())
