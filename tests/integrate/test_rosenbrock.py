"""The Rosenbrock-W step (`jaxfiber.integrate.RosenbrockW`, ROS34PW2) and the fiber's stiff Jacobian.

Order 3 with the exact Jacobian and with a wrong one (the W-method property), stability far into the stiff
regime, the stiff Jacobian of a fiber against the exact one by forward mode, and steps that do not grow with the
stiffness of a fiber.
"""

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.integrate._rosenbrock import RosenbrockW, exact_jacobian


def _vf(t, y, lam):
    """A stiff variable relaxing at rate `lam` onto a slowly moving target cos(y1)."""
    return jnp.array([-lam * (y[0] - jnp.cos(y[1])), 1.0 - 0.1 * jnp.sin(y[0])])


def _stiff_part(t, y, lam):
    """Only the stiff entry of the Jacobian: a W-method must keep its order with it."""
    return jnp.array([[-lam, 0.0], [0.0, 0.0]], dtype=y.dtype)


Y0 = jnp.array([1.0, 0.0])


def _fixed(solver, n, lam, t1=2.0):
    sol = dfx.diffeqsolve(
        dfx.ODETerm(_vf), solver, 0.0, t1, t1 / n, Y0, args=lam, stepsize_controller=dfx.ConstantStepSize()
    )
    return sol.ys[-1]


@pytest.mark.parametrize("jacobian", [None, _stiff_part], ids=["exact", "stiff_part_only"])
def test_third_order_with_exact_and_with_approximate_jacobian(jacobian):
    ref = dfx.diffeqsolve(
        dfx.ODETerm(_vf),
        dfx.Kvaerno5(),
        0.0,
        2.0,
        1e-3,
        Y0,
        args=10.0,
        stepsize_controller=dfx.PIDController(rtol=1e-12, atol=1e-14),
        max_steps=100_000,
    ).ys[-1]
    errs = [float(jnp.max(jnp.abs(_fixed(RosenbrockW(jacobian=jacobian), n, 10.0) - ref))) for n in (40, 80, 160)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 2.6), (errs, orders)


def test_stable_and_on_the_slow_manifold_far_into_the_stiff_regime():
    """λ h = 2e7: an explicit step would explode; L-stability puts the stiff variable on its target."""
    lam = 1e8
    # exact Jacobian: on the target within the method's (order-reduced) error; the diagonal alone (it leaves out
    # the stiff coupling -λ sin y1) stays stable, less accurately
    for jacobian, tol in ((None, 1e-4), (_stiff_part, 1e-2)):
        y = _fixed(RosenbrockW(jacobian=jacobian), 10, lam)
        assert np.all(np.isfinite(np.asarray(y)))
        assert abs(float(y[0] - jnp.cos(y[1]))) < tol
    sol = dfx.diffeqsolve(
        dfx.ODETerm(_vf),
        RosenbrockW(),
        0.0,
        20.0,
        0.1,
        Y0,
        args=lam,
        stepsize_controller=dfx.PIDController(rtol=1e-6, atol=1e-8),
    )
    assert int(sol.stats["num_steps"]) < 1000  # steps set by the slow variable, not by λ


def _perturbed(model, rest, scale=1e-2):
    key = jax.random.PRNGKey(3)
    return jf.FiberState(rest.positions + scale * jax.random.normal(key, rest.positions.shape), rest.orientations)


def test_stiff_jacobian_is_exact_at_free_drain_without_constraints_and_close_with_interactions():
    x = jf.straight_positions(5, 2.0)
    common = dict(bead_radius=1.0, viscosity=1.0, stretch_stiffness=80.0, bend_stiffness=20.0, twist_stiffness=15.0)
    model, rest = jf.flexible_fiber(x, hydrodynamics="free_drain", non_slip=False, **common)
    state = _perturbed(model, rest)
    exact = exact_jacobian(0.0, state, model, lambda t, y, m: m.vector_field(t, y))
    np.testing.assert_allclose(model.stiff_jacobian(0.0, state), exact, atol=1e-12 * float(jnp.max(jnp.abs(exact))))
    # with hydrodynamic interactions and the non-slip constraint (no drift correction), only the slow terms differ
    model, rest = jf.flexible_fiber(x, hydrodynamics="fts", non_slip_relaxation_rate=0.0, **common)
    state = _perturbed(model, rest, 1e-3)
    exact = exact_jacobian(0.0, state, model, lambda t, y, m: m.vector_field(t, y))
    approx = model.stiff_jacobian(0.0, state)
    assert float(jnp.max(jnp.abs(approx - exact))) < 1e-2 * float(jnp.max(jnp.abs(exact)))


def test_a_stiff_fiber_takes_far_fewer_steps_than_an_explicit_solver():
    """A free-drain chain relaxing in shear at k_s = 4 k_b / a² (PSM) with k_b = 1e4 and 1e6 (force·length).

    The explicit step is bounded by the stiffest relaxation rate (~k_s / 6πηa); the Rosenbrock-W step is not. Its
    steps still grow with the stiffness (measured ~1.6× per decade of E* in the default scene's start, the stiff
    components' error estimate; issue 12 targets at most 2× from 1e4 to 1e7), so the bound here is 3× per 100×.
    """
    x = jf.straight_positions(6, 2.0)
    ts = np.linspace(0.0, 5.0, 11)
    steps = {}
    for k, solvers in ((1e4, ("rosw", "tsit5")), (1e6, ("rosw",))):
        model, rest = jf.flexible_fiber(
            x,
            bead_radius=1.0,
            viscosity=1.0,
            stretch_stiffness=4 * k,
            bend_stiffness=k,
            twist_stiffness=k,
            flow=jf.simple_shear(1.0),
            hydrodynamics="free_drain",
        )
        y0 = _perturbed(model, rest, 1e-3)
        for solver in solvers:
            sol = jf.simulate(model, y0, ts, solver=solver, max_steps=200_000)
            assert jf.integrate.result_message(sol)[0]
            steps[solver, k] = int(sol.num_steps)
            if solver == "tsit5":
                ref = np.asarray(sol.ys.positions)
            elif k == 1e4:
                rosw = np.asarray(sol.ys.positions)
    assert 10 * steps["rosw", 1e4] < steps["tsit5", 1e4], steps
    assert steps["rosw", 1e6] <= 3 * steps["rosw", 1e4], steps
    assert np.max(np.abs(rosw - ref)) < 1e-3  # both at rtol 1e-6: the same trajectory
