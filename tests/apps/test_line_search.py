"""The fit's L-BFGS line search (`jaxfiber.apps._fit_objective.weak_wolfe_search`) on closed-form functions.

Its trials call the compiled objective from Python; here the objective is a plain function, so the conditions it
promises (sufficient decrease, curvature) and its handling of failed trials are checked exactly and in no time.
"""

import math

import jax.numpy as jnp
import numpy as np

from jaxfiber.apps._fit_objective import _C1, _C2, weak_wolfe_search


def _quartic(x):
    """f = Σ (x − 1)⁴ + ½|x|², with its gradient: convex, not quadratic (a unit step is not exact)."""
    d = x - 1.0
    return jnp.sum(d**4) + 0.5 * jnp.sum(x * x), 4.0 * d**3 + x


def _wolfe_holds(theta, value, grad, direction, new, new_value, new_grad):
    step = float(jnp.vdot(new - theta, direction) / jnp.vdot(direction, direction))
    slope = float(jnp.vdot(grad, direction))
    return new_value <= value + _C1 * step * slope and float(jnp.vdot(new_grad, direction)) >= _C2 * slope


def test_the_accepted_step_meets_both_weak_wolfe_conditions_from_too_long_and_too_short_first_trials():
    theta = jnp.array([3.0, -2.0, 0.5])
    value, grad = _quartic(theta)
    direction = -grad
    for first in (1e-6, 1.0, 50.0):  # far too short (doubling), far too long (bisection)
        calls = []

        def evaluate(x, calls=calls):
            calls.append(x)
            return _quartic(x)

        new, v, g, found = weak_wolfe_search(evaluate, theta, value, grad, direction, first)
        assert found, first
        assert _wolfe_holds(theta, value, grad, direction, new, v, g), first
        assert v < float(value)
        np.testing.assert_allclose(g, _quartic(new)[1], rtol=1e-12)  # the gradient of the accepted trial
        assert len(calls) < 30


def test_failed_trials_shorten_the_step_and_a_non_descent_direction_falls_back_to_steepest_descent():
    theta = jnp.array([3.0, -2.0, 0.5])
    value, grad = _quartic(theta)

    def failing_far(x):  # a simulation that fails (NaN loss) beyond a short distance
        v, g = _quartic(x)
        return (jnp.nan, g) if float(jnp.linalg.norm(x - theta)) > 0.05 else (v, g)

    new, v, _, _ = weak_wolfe_search(failing_far, theta, value, grad, -grad, 1.0)
    assert math.isfinite(v) and v < float(value)
    assert float(jnp.linalg.norm(new - theta)) <= 0.05

    new, v, g, found = weak_wolfe_search(_quartic, theta, value, grad, grad, 1.0)  # uphill: replaced by -grad
    assert found and v < float(value)
    assert _wolfe_holds(theta, value, grad, -grad, new, v, g)


def test_no_acceptable_step_returns_the_start():
    theta = jnp.array([0.2, 0.1])
    value, grad = _quartic(theta)
    new, v, g, found = weak_wolfe_search(lambda x: (jnp.nan, x), theta, value, grad, -grad, 1.0)
    assert not found
    assert np.array_equal(new, theta) and v == value and np.array_equal(g, grad)


def test_a_fit_whose_line_search_finds_no_lower_loss_stops_unconverged_and_says_why(monkeypatch):
    """The stalled search returns the start; the fit's loop must not read the unchanged loss as convergence."""
    import types

    from jaxfiber.apps import _fit, _fit_objective

    class Cliff(_fit_objective._Lbfgs):  # the loss is finite only at the start: every trial fails
        def evaluate(self, theta):
            value, grad = _quartic(theta)
            return jnp.where(jnp.all(theta == self.origin), value, jnp.nan), grad

    def make(optimizer, problem, matrix, offset, lr, theta):
        stepper = Cliff(problem, matrix, offset, lr)
        stepper.origin = theta
        stepper.start(theta)
        return stepper

    monkeypatch.setattr(_fit, "make_stepper", make)
    setup = types.SimpleNamespace(
        names=("bend_stiffness",),
        objective=types.SimpleNamespace(y0=types.SimpleNamespace(positions=jnp.zeros((3, 3)))),
        initial={"bend_stiffness": 2.0},
        matrix=None,
        offset=None,
    )
    bar = types.SimpleNamespace(update=lambda *args: None)
    history = _fit._iterate(setup, "lbfgs", None, 20, 1e-10, bar, 0.0)
    assert not history.converged
    assert "line search found no lower loss" in history.status and "iterate 0" in history.status
    assert len(history.losses) == 1  # the start, kept as the result
