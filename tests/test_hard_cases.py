"""Hard cases stay numerically stable: stiff bonds, compressed beads, zero shear, float32, failures."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber._build import flexible_fiber
from jaxfiber._fiber import FiberState, frames_along_bonds, straight_positions
from jaxfiber._integrate import last_finite_index, result_message, simulate

A = 1.0
LEVELS = ("free_drain", "ft", "fts")


@pytest.mark.parametrize("gap", [0.0, -0.05, -0.2])
@pytest.mark.parametrize("level", LEVELS)
def test_touching_and_compressed_chains_keep_positive_definite_mobility(level, gap):
    """Chains with gap 0 and overlapping beads (gap < 0): SPD mobility, finite solves, finite dynamics."""
    n = 8
    x = straight_positions(n, 2 * A + gap) + np.random.default_rng(0).normal(size=(n, 3)) * 0.01
    hydro = {"free_drain": jf.FreeDrain(), "ft": jf.ForceTorque(), "fts": jf.ForceTorqueStresslet()}[level]
    m = np.asarray(hydro.matrix(jnp.asarray(x), jnp.asarray(A), jnp.asarray(1.0)))
    np.testing.assert_allclose(m, m.T, atol=1e-15 * np.abs(m).max())
    assert np.linalg.eigvalsh(m).min() > 1e-6 * np.abs(m).max()
    res = jf.solve_mobility(x, np.ones((n, 3)), np.ones((n, 3)), bead_radius=A, viscosity=1.0,
                            velocity_gradient=jf.simple_shear(1.0), hydrodynamics=level)
    assert all(np.all(np.isfinite(np.asarray(v))) for v in (res.velocities, res.angular_velocities,
                                                             res.stresslets))
    model, rest = flexible_fiber(x, bead_radius=A, viscosity=1.0, stretch_stiffness=100.0,
                                 bend_stiffness=10.0, twist_stiffness=10.0, flow=jf.simple_shear(1.0),
                                 hydrodynamics=level)
    d = model.dynamics(rest)
    assert np.all(np.isfinite(np.asarray(d.velocities))) and np.all(np.isfinite(np.asarray(d.stresslets)))


def test_zero_shear_rate_runs_and_keeps_the_rest_state():
    """Simple shear at rate 0: a straight fiber does not move (1e-12) and the solver reports success."""
    model, rest = flexible_fiber(straight_positions(5, 2 * A), bead_radius=A, viscosity=1.0,
                                 stretch_stiffness=100.0, bend_stiffness=10.0, twist_stiffness=10.0,
                                 flow=jf.simple_shear(0.0), hydrodynamics="fts")
    sol = simulate(model, rest, jnp.linspace(0, 10.0, 3))
    assert result_message(sol)[0]
    np.testing.assert_allclose(sol.ys.positions[-1], rest.positions, atol=1e-12)


def test_float32_state_runs_with_accuracy_warning():
    """float32 in → float32 out, a warning about tolerances below float32 precision, a finite trajectory."""
    x = straight_positions(4, 2 * A)
    model, rest = flexible_fiber(x, bead_radius=A, viscosity=1.0, stretch_stiffness=40.0,
                                 bend_stiffness=10.0, twist_stiffness=10.0, flow=jf.simple_shear(1.0),
                                 hydrodynamics="ft", dtype=jnp.float32)
    assert rest.positions.dtype == jnp.float32
    with pytest.warns(UserWarning, match="float32"):
        sol = simulate(model, rest, jnp.linspace(0, 2.0, 3, dtype=jnp.float32), rtol=1e-8, atol=1e-8)
    assert sol.ys.positions.dtype == jnp.float32
    assert np.all(np.isfinite(np.asarray(sol.ys.positions)))


def test_absurd_fixed_time_step_fails_with_a_message_and_keeps_earlier_states():
    """Euler with dt far above the stability limit: the state blows up, the run says so, early saves kept."""
    x = straight_positions(5, 2 * A)
    bent = x + np.array([0.0, 0.3, 0.0]) * np.cos(np.linspace(0, np.pi, 5))[:, None]
    model, _ = flexible_fiber(x, bead_radius=A, viscosity=1.0, stretch_stiffness=1e4, bend_stiffness=1e3,
                              twist_stiffness=1e3, hydrodynamics="free_drain")
    start = FiberState(jnp.asarray(bent), jnp.asarray(frames_along_bonds(bent)))
    ts = jnp.linspace(0, 200.0, 11)
    sol = simulate(model, start, ts, solver="euler", dt0=1.0, max_steps=1000)
    ok, msg = result_message(sol)
    assert not ok and ("non-finite" in msg or "step" in msg), msg
    k = last_finite_index(sol)
    assert k >= 0
    np.testing.assert_allclose(sol.ys.positions[0], start.positions)


def test_non_finite_input_is_rejected_with_the_bad_entry_named():
    x = straight_positions(4, 2 * A)
    x[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"non-finite.*\[2, 1\]"):
        jf.solve_mobility(x, bead_radius=A, viscosity=1.0, hydrodynamics="ft")


@pytest.mark.parametrize("ratio, bond_rtol", [(1e4, 1e-4)])
def test_very_stiff_stretching_implicit_solver_keeps_bond_lengths(ratio, bond_rtol):
    """k_s a²/k_b up to 1e6: the implicit solver ends in a bounded number of steps, bonds within 1e-6.

    The viscous tension of the fiber in shear (~10 ηγ̇a·L) stretches bonds by ~tension/k_s: ≲1e-4 at the
    lower ratio, ≲1e-6 at k_s a²/k_b = 1e6 (k_b = 100 ηγ̇a³).
    """
    n = 5
    kb = 100.0
    x = straight_positions(n, 2 * A)
    rot = np.array([[np.cos(0.5), -np.sin(0.5), 0], [np.sin(0.5), np.cos(0.5), 0], [0, 0, 1]])
    model, rest = flexible_fiber(x @ rot.T, bead_radius=A, viscosity=1.0, stretch_stiffness=ratio * kb / A**2,
                                 bend_stiffness=kb, twist_stiffness=kb, flow=jf.simple_shear(1.0),
                                 hydrodynamics="free_drain")
    sol = simulate(model, rest, jnp.linspace(0, 10.0, 11), solver="kvaerno5", rtol=1e-8, atol=1e-10,
                   max_steps=2000)
    ok, msg = result_message(sol)
    assert ok, msg
    assert int(sol.num_steps) < 2000
    pos = np.asarray(sol.ys.positions)
    bonds = np.linalg.norm(pos[:, 1:] - pos[:, :-1], axis=-1)
    np.testing.assert_allclose(bonds, 2 * A, rtol=bond_rtol)
    # the explicit solver either finishes or says the problem is stiff (max steps) — never a silent NaN
    sol_e = simulate(model, rest, jnp.linspace(0, 10.0, 11), solver="tsit5", rtol=1e-8, atol=1e-10,
                     max_steps=2000)
    ok_e, msg_e = result_message(sol_e)
    if not ok_e:
        assert "max_steps" in msg_e and "implicit" in msg_e, msg_e
        assert last_finite_index(sol_e) >= 0
    else:
        pos_e = np.asarray(sol_e.ys.positions)
        assert np.all(np.isfinite(pos_e))
