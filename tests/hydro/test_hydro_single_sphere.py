"""One sphere at every hydrodynamic level: Stokes drag, rotlet drag and the Einstein stresslet
(docs/physics.md §2.3, §0 #1).

A lone sphere has no hydrodynamic partner, so every level must give exactly
U = u∞(x) + F/(6πηa), Ω = Ω∞ + T/(8πηa³), and S^H = (20/3)πηa³E at the free-drain and FTS levels
(zero at FT). All quantities are compared to round-off (float64).
"""

import equinox as eqx
import numpy as np
import pytest

import jaxfiber as jf

RTOL_EXACT = 1e-13  # closed forms evaluated in float64; only round-off separates them
LEVELS = ("free_drain", "ft", "fts")

A = 0.7  # bead radius (length)
ETA = 1.3  # viscosity
X0 = np.array([[0.3, -1.2, 0.7]])
FORCE = np.array([[0.4, -1.1, 2.3]])
TORQUE = np.array([[-0.6, 0.25, 1.7]])
# A general traceless velocity gradient (strain + rotation), L_ij = du_i/dx_j.
L = np.array([[0.2, 1.1, -0.3], [0.4, -0.5, 0.7], [0.9, -0.2, 0.3]])

solve = eqx.filter_jit(jf.solve_mobility)
rigid = eqx.filter_jit(jf.rigid_body_response)


def _flow_parts(L):
    e = 0.5 * (L + L.T)
    omega = 0.5 * np.array([L[2, 1] - L[1, 2], L[0, 2] - L[2, 0], L[1, 0] - L[0, 1]])
    return e, omega


@pytest.mark.parametrize("level", LEVELS)
def test_single_sphere_velocity_angular_velocity_and_stresslet(level):
    """U = L·x + F/(6πηa), Ω = Ω∞ + T/(8πηa³), S^H = (20/3)πηa³E (0 at FT), all to 1e-13
    relative."""
    res = solve(X0, FORCE, TORQUE, bead_radius=A, viscosity=ETA, velocity_gradient=L, hydrodynamics=level)
    e, omega = _flow_parts(L)
    u_expected = X0 @ L.T + FORCE / (6 * np.pi * ETA * A)
    w_expected = omega[None] + TORQUE / (8 * np.pi * ETA * A**3)
    s_expected = (0.0 if level == "ft" else 20.0 / 3.0 * np.pi * ETA * A**3) * e[None]
    np.testing.assert_allclose(res.velocities, u_expected, rtol=RTOL_EXACT, atol=0)
    np.testing.assert_allclose(res.angular_velocities, w_expected, rtol=RTOL_EXACT, atol=0)
    np.testing.assert_allclose(res.stresslets, s_expected, rtol=RTOL_EXACT, atol=1e-15)


@pytest.mark.parametrize("level", ("free_drain", "fts"))
def test_single_sphere_in_pure_strain_gives_intrinsic_viscosity_five_halves(level):
    """Force-free sphere in pure strain: S^H:E / (η E:E V) = 5/2 exactly (Einstein), to 1e-13; U
    = E·x, Ω = 0."""
    e = np.array([[0.3, 0.5, 0.0], [0.5, -0.1, -0.4], [0.0, -0.4, -0.2]])
    zero = np.zeros((1, 3))  # explicit zeros (not None) reuse the compiled call of the first test
    res = solve(X0, zero, zero, bead_radius=A, viscosity=ETA, velocity_gradient=e, hydrodynamics=level)
    s = np.asarray(res.stresslets[0])
    volume = 4.0 / 3.0 * np.pi * A**3
    # σ^p = n S^H = 2 η [η] φ E with φ = n V  ⇒  [η] = S^H:E / (2 η V E:E)
    intrinsic = np.sum(s * e) / (2 * ETA * volume * np.sum(e * e))
    np.testing.assert_allclose(intrinsic, 2.5, rtol=RTOL_EXACT)
    np.testing.assert_allclose(res.velocities, X0 @ e.T, rtol=RTOL_EXACT)
    np.testing.assert_allclose(res.angular_velocities, 0.0, atol=1e-15)


@pytest.mark.parametrize("level", LEVELS)
def test_single_sphere_rigid_body_with_force_and_torque(level):
    """Rigid 'body' of one bead with prescribed load: V = u∞(x) + F/(6πηa), ω = Ω∞ + T/(8πηa³) to
    1e-13; hydrodynamic bead force/torque balance the load exactly; particle stresslet = bead
    stresslet."""
    f = FORCE[0]
    t = TORQUE[0]
    res = rigid(
        X0,
        bead_radius=A,
        viscosity=ETA,
        velocity_gradient=L,
        hydrodynamics=level,
        force=f,
        torque=t,
    )
    e, omega = _flow_parts(L)
    np.testing.assert_allclose(res.velocity, L @ X0[0] + f / (6 * np.pi * ETA * A), rtol=RTOL_EXACT)
    np.testing.assert_allclose(res.angular_velocity, omega + t / (8 * np.pi * ETA * A**3), rtol=RTOL_EXACT)
    np.testing.assert_allclose(res.bead_forces[0], -f, rtol=RTOL_EXACT)
    np.testing.assert_allclose(res.bead_torques[0], -t, rtol=RTOL_EXACT)
    s_expected = (0.0 if level == "ft" else 20.0 / 3.0 * np.pi * ETA * A**3) * e
    np.testing.assert_allclose(res.stresslet, s_expected, rtol=RTOL_EXACT, atol=1e-15)


def test_rigid_sphere_sediments_with_stokes_velocity_at_every_level():
    """V = F/(6πηa) for a lone sphere in a quiescent fluid (to 1e-13) — the rigid-body force
    option."""
    f = np.array([0.0, 0.0, -2.0])
    for level in LEVELS:
        res = rigid(
            X0,
            bead_radius=A,
            viscosity=ETA,
            velocity_gradient=np.zeros((3, 3)),
            hydrodynamics=level,
            force=f,
            torque=np.zeros(3),
        )
        np.testing.assert_allclose(res.velocity, f / (6 * np.pi * ETA * A), rtol=RTOL_EXACT, atol=1e-16)
        np.testing.assert_allclose(res.angular_velocity, 0.0, atol=1e-16)
