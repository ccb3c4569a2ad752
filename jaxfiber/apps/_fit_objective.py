r"""The fit's objective and its optimizer steps: compiled programs shared by every fit of one model structure.

`FitObjective` holds everything the loss needs (model, initial state, save times, target measure; loss, adjoint and
integrator settings as static configuration). Its loss is a function of the model's log-parameters $\log k$: the
log-stiffness of every elastic term present (stretch, bend, twist; $k$ in force/length or force·length), then, if
the model has loads on chosen beads, the log of the factor $s_F$ on them (dimensionless); the model's stiffness
and load leaves are replaced with `eqx.tree_at` (the tree's structure never changes), so one compiled program
serves every iterate.

The module-level programs, compiled once per (model structure, loss, target shape, integrator settings):

* `objective(log_k, objective)`: the dimensionless loss and its gradient with respect to `log_k` (all rows), by
  `jax.value_and_grad` through `simulate`;
* `adam_step`: one `optax.adam` update (a tiny program);
* `lbfgs_direction`: the L-BFGS search direction (`optax.lbfgs` without its line search; a tiny program). The line
  search (`weak_wolfe_search`) runs in Python on `objective`, so a fit compiles the simulation's gradient once:
  optax's zoom line search inside the step's program compiled it a second time (measured: two compilations of
  5-7 min each for a stiff FTS fiber).

Each is wrapped in `eqx.debug.assert_max_traces(max_traces=None)`: nothing is forbidden (another structure traces
anew), but `eqx.debug.get_num_traces` counts the traces, which `FitResult.n_traces` and the tests read.

The optimisers work on $\theta$, the log of the fitted parameters padded to `N_SLOTS`; $\log k$ = offset +
matrix @ $\theta$ (`jaxfiber.apps._fit_parameters`) is applied outside the objective, so every parameter subset
shares its program. Only this module imports optax.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..dynamics._flexible import FlexibleFiber
from ..integrate import Problem, simulate
from ..scene import Scene, build
from ._fit_parameters import elastic_terms, model_rows, with_load_scale
from ._fit_targets import loss_scale, prepare_target, shape_measure

ACCEPTED = "a Scene, a Problem (as `jaxfiber.scene.build` returns), or a callable returning either"


def resolve_problem(scene_or_problem) -> tuple[Problem, Scene | None]:
    """`(problem, scene or None)` from a `Scene`, a `jaxfiber.integrate.Problem`, or a callable returning either.

    Raises:
        TypeError: anything else (a tuple, say).
        ValueError: the model is not a flexible fiber.
    """
    obj = scene_or_problem
    if callable(obj) and not isinstance(obj, Scene | Problem):
        obj = obj()
    scene = obj if isinstance(obj, Scene) else None
    if scene is not None:
        obj = build(scene)
    if not isinstance(obj, Problem):
        raise TypeError(
            f"`scene_or_builder` must be {ACCEPTED}; got {type(scene_or_problem).__name__}"
            + (f" returning {type(obj).__name__}" if obj is not scene_or_problem else "")
            + "."
        )
    if not isinstance(obj.model, FlexibleFiber):
        raise ValueError(f"Only flexible fibers have elastic parameters to fit, got a {type(obj.model).__name__}.")
    return obj.replace(save_times=np.asarray(obj.save_times, dtype=float)), scene


class FitObjective(eqx.Module):
    """The fit's loss as a function of the model's log-parameters (`terms`: each elastic term's log-stiffness, then
    the log load scale if the model has loads; arrays traced, settings static and hashable). Make one with
    `FitObjective.create`.

    Attributes:
        model: the `FlexibleFiber` (its stiffnesses and loads are replaced at every evaluation).
        y0: the initial `FiberState`.
        save_times: `(n_save,)` save times (time units).
        target: the target measure (see `jaxfiber.apps._fit_targets.shape_measure` for its shape and unit).
        loss: a name of `LOSSES`. term_indices: index in `model.energies` of each `log_k` entry.
        solve_options: sorted `(name, value)` pairs of `simulate` options. adjoint: a name of `ADJOINTS`.
    """

    model: FlexibleFiber
    y0: object
    save_times: jax.Array
    target: jax.Array
    loss: str = eqx.field(static=True)
    term_indices: tuple = eqx.field(static=True)
    solve_options: tuple = eqx.field(static=True)
    adjoint: str = eqx.field(static=True)

    @classmethod
    def create(cls, scene_or_problem, target, *, loss="positions", adjoint="recursive_checkpoint") -> FitObjective:
        """The objective of matching `target` (see `prepare_target`) with the scene's or problem's simulation."""
        problem, _ = resolve_problem(scene_or_problem)
        target_data = prepare_target(target, loss, problem.save_times, int(problem.y0.positions.shape[0]))
        dtype = problem.y0.positions.dtype
        return cls(
            model=problem.model,
            y0=problem.y0,
            save_times=jnp.asarray(problem.save_times, dtype),
            target=jnp.asarray(target_data, dtype),
            loss=loss,
            term_indices=tuple(elastic_terms(problem.model).values()),
            solve_options=tuple(sorted(problem.options.as_kwargs().items())),
            adjoint=adjoint,
        )

    @property
    def terms(self) -> tuple[str, ...]:
        """Names of the rows of `log_k`: the elastic terms (of `"stretch"`, `"bend"`, `"twist"`), then `"loads"` if
        the model has loads on chosen beads."""
        return model_rows(self.model)

    def log_stiffness(self) -> np.ndarray:
        """The model's own log-parameters `(n_rows,)`: log of each stiffness (force/length or force·length), then
        0 for the loads (the factor 1 on them as the model holds them)."""
        log_k = np.log([float(self.model.energies[i].stiffness) for i in self.term_indices])
        return np.concatenate([log_k, np.zeros(len(self.terms) - len(log_k))])

    def with_log_stiffness(self, log_k):
        """The model with each elastic term's stiffness set to exp(log_k) and its loads multiplied by exp of the last
        row if it has loads (leaves replaced, tree unchanged)."""
        where = lambda m: tuple(m.energies[i].stiffness for i in self.term_indices)
        values = tuple(
            jnp.exp(log_k[j]).astype(self.model.energies[i].stiffness.dtype) for j, i in enumerate(self.term_indices)
        )
        model = eqx.tree_at(where, self.model, values) if self.term_indices else self.model
        if self.model.loads is not None:
            model = with_load_scale(model, jnp.exp(log_k[len(self.term_indices)]))
        return model

    def loss_value(self, log_k):
        """The dimensionless loss (mean squared residual of the measure, bead radius as the length unit)."""
        model = self.with_log_stiffness(log_k)
        sol = simulate(model, self.y0, self.save_times, adjoint=self.adjoint, **dict(self.solve_options))
        prediction = shape_measure(self.loss, sol.ys.positions)
        residual = prediction - self.target.astype(prediction.dtype)
        scale = loss_scale(self.loss, model.bead_radius.astype(prediction.dtype))
        return jnp.mean(residual * residual) * scale


@eqx.filter_jit
@eqx.debug.assert_max_traces(max_traces=None)
def objective(log_k, problem: FitObjective):
    """(loss, d loss / d log_k) for the model's log-parameters (`FitObjective.terms`; dimensionless, per unit log)."""
    return jax.value_and_grad(problem.loss_value)(log_k)


@eqx.filter_jit
@eqx.debug.assert_max_traces(max_traces=None)
def adam_step(theta, state, grad, learning_rate):
    """One `optax.adam` update of `theta` (log-parameters)."""
    updates, state = optax.adam(learning_rate).update(grad, state, theta)
    return optax.apply_updates(theta, updates), state


@eqx.filter_jit
@eqx.debug.assert_max_traces(max_traces=None)
def lbfgs_direction(theta, state, grad):
    """The L-BFGS search direction $-H g$ at `theta` with gradient `grad` (`optax.scale_by_lbfgs`; the memory takes
    the difference from the previous call's iterate and gradient). A tiny program: the line search runs outside."""
    return _LBFGS.update(grad, state, theta)


_LBFGS = optax.lbfgs(learning_rate=None, linesearch=None)
"""L-BFGS without its line search: `update` returns the direction $-H g$ (memory 10, first step scaled to a unit
ball, `scale_init_precond`)."""

_C1, _C2, _TRIALS = 1e-4, 0.9, 30
"""The line search's sufficient decrease and curvature constants (weak Wolfe conditions) and its most trials."""


def weak_wolfe_search(evaluate, theta, value, grad, direction, step):
    """A step along `direction` that satisfies the weak Wolfe conditions, by bracketing and bisection (Lewis &
    Overton 2013): a trial that does not lower the loss enough (or fails: non-finite loss or gradient) caps the step,
    one whose slope is still steeply downhill raises the floor; the step doubles until capped, then bisects.

    Every trial is one call of `evaluate` (the compiled `objective`), so the line search compiles nothing of its own
    and its trials return the gradient the next iteration needs. `step`: the first trial step (1 for L-BFGS, whose
    direction carries its scale). Returns `(theta, value, grad, found)`; when no trial satisfies both conditions,
    the last one that lowered the loss enough (`found` False), or the start if none did."""
    value, slope = float(value), float(jnp.vdot(grad, direction))
    if not slope < 0:  # not a descent direction (a spoiled memory): steepest descent instead
        direction, slope = -grad, -float(jnp.vdot(grad, grad))
    lo, hi, best = 0.0, math.inf, (theta, value, grad)
    for _ in range(_TRIALS):
        trial = theta + step * direction
        v, g = evaluate(trial)
        v = float(v)
        if not (math.isfinite(v) and bool(jnp.all(jnp.isfinite(g)))) or v > value + _C1 * step * slope:
            hi = step
        elif float(jnp.vdot(g, direction)) < _C2 * slope:
            lo, best = step, (trial, v, g)
        else:
            return trial, v, g, True
        step = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * step
    return (*best, False)


PROGRAMS = (objective, adam_step, lbfgs_direction)
"""The module's compiled programs, each counting its traces (`eqx.debug.get_num_traces`)."""


def trace_count() -> int:
    """Traces of every program of this module so far (this process)."""
    return sum(eqx.debug.get_num_traces(f) for f in PROGRAMS)


def _strong(tree):
    """Every array leaf with a strong (not weak) dtype, so optimizer states keep one type (no retrace)."""
    return jax.tree.map(lambda a: jnp.asarray(a, dtype=a.dtype) if isinstance(a, jax.Array) else a, tree)


@dataclasses.dataclass
class _Stepper:
    """An optimizer on $\\theta$: its state, and updates that return the new iterate with its loss and gradient."""

    problem: FitObjective
    matrix: jax.Array
    offset: jax.Array
    learning_rate: jax.Array | None
    state: object = None
    stalled: bool = False  # the last step's line search found no lower loss (L-BFGS only)

    default_learning_rate = None

    def evaluate(self, theta):
        """(loss, d loss / d theta) at `theta`, by the shared objective and the chain rule through the map."""
        value, g_log_k = objective(self.offset + self.matrix @ theta, self.problem)
        return value, self.matrix.T @ g_log_k


class _Adam(_Stepper):
    default_learning_rate = 0.1

    def start(self, theta) -> None:
        self.state = _strong(optax.adam(self.learning_rate).init(theta))

    def step(self, theta, value, grad):
        theta, self.state = adam_step(theta, self.state, grad, self.learning_rate)
        return (theta, *self.evaluate(theta))


class _Lbfgs(_Stepper):
    def start(self, theta) -> None:
        self.state = _strong(_LBFGS.init(theta))

    def step(self, theta, value, grad):
        direction, self.state = lbfgs_direction(theta, self.state, grad)
        first = 1.0 if self.learning_rate is None else float(self.learning_rate)
        new, new_value, new_grad, found = weak_wolfe_search(self.evaluate, theta, value, grad, direction, first)
        # no trial lowered the loss enough: the search returned the start, and the fit must not read the unchanged
        # loss as convergence (`_iterate` stops with `converged=False`, naming this)
        self.stalled = not found and new is theta
        return new, new_value, new_grad


STEPPERS = {"adam": _Adam, "lbfgs": _Lbfgs}
"""Optimizer name → its stepper class."""


def default_learning_rate(optimizer: str) -> float | None:
    """The learning rate a fit uses when given none: 0.1 (in log space) for Adam, `None` (line search) for L-BFGS."""
    return STEPPERS[optimizer].default_learning_rate


def make_stepper(optimizer: str, problem: FitObjective, matrix, offset, learning_rate, theta) -> _Stepper:
    """The optimizer `optimizer` on `problem`, started at `theta`; `matrix`, `offset` map theta to log_k."""
    dtype = theta.dtype
    lr = None if learning_rate is None else jnp.asarray(learning_rate, dtype)
    stepper = STEPPERS[optimizer](problem, jnp.asarray(matrix, dtype), jnp.asarray(offset, dtype), lr)
    stepper.start(theta)
    return stepper
