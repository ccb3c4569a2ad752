r"""Fitting elastic parameters and load magnitudes to observed fiber motion, by gradients through the whole diffrax
solve: `fit`.

A fit chooses some of the stiffnesses $k_s$ (force/length), $k_b$, $k_t$ (force·length), or the moduli $E$, $G$
(force/length²), which set them through the PSM relations (`jaxfiber.dynamics.psm_stiffness`; docs/physics.md §1.2),
and the factor $s_F$ on the loads on chosen beads (`load_scale`, dimensionless), so that a simulated shape measure
matches a target. Parameters are optimised in log space ($\theta = \log p$:
positive, scale free); gradients come from `jax.value_and_grad` of the loss through `simulate`.

The pieces, one module each: `_fit_targets` (losses' measures, reading and checking targets),
`_fit_parameters` (names, the map from parameters to log-stiffnesses, the fitted scene), `_fit_objective` (the
compiled objective and optimizer steps, the only importer of optax), `_fit_result` (`FitResult`); this module
validates, sets up, iterates and packages. The command line is `jaxfiber.cli._fit`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from .._misc import nearest
from ..dynamics._parameters import PARAMETERS
from ..integrate import ADJOINTS
from ._fit_objective import (
    STEPPERS,
    FitObjective,
    default_learning_rate,
    make_stepper,
    objective,
    resolve_problem,
    trace_count,
)
from ._fit_parameters import (
    N_SLOTS,
    canonical_parameters,
    check_scalar_stiffness,
    elastic_terms,
    fitted_load_scale,
    fitted_scene,
    fitted_stiffness,
    fitted_values,
    parameter_map,
    with_load_scale,
    with_stiffness,
)
from ._fit_result import FitResult
from ._fit_targets import LOSSES, check_loss, target_source
from ._progress import Progress
from ._run_guard import check_fit_memory

OPTIMIZERS = tuple(STEPPERS)
"""Names of the fit's optimizers: `"adam"`, `"lbfgs"` (the default, as README.md recommends)."""

DEFAULT_OPTIMIZER = "lbfgs"


def fit(
    scene_or_builder,
    target,
    params: Sequence[str] | str = ("bend_stiffness",),
    *,
    loss: str = "positions",
    optimizer: str = DEFAULT_OPTIMIZER,
    learning_rate: float | None = None,
    max_iterations: int = 100,
    tolerance: float = 1e-6,
    adjoint: str = "recursive_checkpoint",
    progress: bool = True,
    check_memory: bool = True,
) -> FitResult:
    r"""Fit elastic parameters (and the magnitude of the loads) so that the simulated motion matches `target`.

    **Losses** (dimensionless; $a$ = bead radius (length); positions and $R$ in length, the curvature $\kappa$ of
    the interior beads in 1/length; the mean runs over every saved time and, for positions, every bead and
    component):

    | `loss` | compares | loss |
    |---|---|---|
    | `"positions"` | bead positions `(n_save, N, 3)` | $\langle \lvert x - \hat x\rvert^2\rangle / a^2$ per component |
    | `"final_shape"` | the last saved positions `(N, 3)`, centroid removed (rotation kept) | same, last save |
    | `"end_to_end"` | $R = \lvert x_N - x_1\rvert$ `(n_save,)` | $\langle (R - \hat R)^2\rangle / a^2$ |
    | `"curvature"` | mean Menger curvature $\kappa$ `(n_save,)` | $\langle (\kappa - \hat\kappa)^2\rangle a^2$ |

    A target with independent noise of standard deviation $\sigma$ (length) per coordinate therefore ends a good
    positions fit at a loss of about $(\sigma/a)^2$, not at zero: `FitResult.final_loss` reports what was reached.

    **Compilation.** The objective (loss and gradient with respect to the log-stiffness of every elastic term
    present, and the log load scale when the model has loads) is one compiled program shared by every fit of the
    same model structure, loss, target shape and integrator settings, whatever parameters are fitted; so is each
    optimizer step (`jaxfiber.apps._fit_objective`).
    `FitResult.n_traces` counts their traces during the fit.

    Args:
        scene_or_builder: a `Scene`, a `jaxfiber.integrate.Problem` (as `jaxfiber.scene.build` returns), or a
            callable returning either. The parameters' initial values are the model's.
        target: what to match: an HDF5 file of `jaxfiber run` (datasets `time`, `positions`), a dict (`"positions"`
            or the measure, optional `"time"` in time units), or an array (positions `(n_save, N, 3)`, a final
            shape `(N, 3)`, or a measure series `(n_save,)`). Its save times must be the simulation's.
        params: names of `jaxfiber.dynamics._parameters.PARAMETERS` (aliases `k_s`, `k_b`, `k_t`, `E`, `G`,
            `s_F`; or "k_b,k_t"). The moduli set the stiffnesses through the PSM relations (`youngs_modulus` sets
            $k_s$ and $k_b$). `load_scale` (dimensionless, starting at 1) multiplies every force and torque of the
            loads on chosen beads (`[loads]`); the fitted scene holds the scaled `loads.force` and `loads.torque`.
        loss: one of `LOSSES` (table above).
        optimizer: `"lbfgs"` (default, as README.md recommends: the `optax.lbfgs` direction with a weak Wolfe line
            search whose trials call the compiled objective; `learning_rate` is its first trial step, None: 1) or
            `"adam"` (`optax.adam`, default learning rate 0.1 per unit log-parameter; one objective evaluation per
            update).
        learning_rate: step size per unit log-parameter (dimensionless; L-BFGS: the line search's first trial);
            `None`: the optimizer's default.
        max_iterations: most optimizer updates.
        tolerance: the fit has converged when the gradient norm with respect to the log-parameters
            (dimensionless) is at most `tolerance`, or when an update lowered the loss by less than `tolerance`
            relative to it.
        adjoint: `"recursive_checkpoint"` (default), `"direct"` or `"backsolve"`; see `benchmarks/bench_gradient.py`.
        progress: a progress bar on stderr (`jaxfiber.apps._progress.Progress`): iteration, loss, gradient norm,
            values.
        check_memory: refuse, before the problem is built or anything compiles, a fit of a `Scene` or a
            `Problem` whose estimated memory exceeds what the machine has available
            (`jaxfiber.apps._run_guard.check_fit_memory`); False overrides (CLI `--ignore-memory-limit`).

    Returns:
        `FitResult`. A simulation that fails during the fit (non-finite loss) stops it with `converged=False`
        and the last good parameters; so does an L-BFGS line search that finds no lower loss (its `status` says
        which).

    Raises:
        ValueError: unknown parameter / loss / optimizer / adjoint, a parameter whose term (or loads) is absent, a bad
            target (shape, non-finite values, save times), or a simulation that fails at the initial parameters.
        TypeError: `scene_or_builder` is none of the accepted kinds.
        MemoryError: the estimated memory exceeds the machine's (with `check_memory`).
    """
    started = time.perf_counter()
    names = canonical_parameters(params)
    _check_options(loss, optimizer, adjoint, max_iterations, tolerance, learning_rate)
    if check_memory:  # the memory guard (_run_guard), before anything is built
        check_fit_memory(scene_or_builder, adjoint=adjoint)
    setup = _set_up(scene_or_builder, target, names, loss, adjoint)
    lr = learning_rate if learning_rate is not None else default_learning_rate(optimizer)
    traces_before = trace_count()
    bar = Progress(label="fit", total=int(max_iterations), enabled=progress)
    bar.note("compiling the loss and its gradient through the solve…")
    history = _iterate(setup, optimizer, lr, int(max_iterations), tolerance, bar, started)
    if not history.losses:
        bar.close()
        raise ValueError(
            f"The simulation fails at the initial parameters ({_fmt_values(names, setup.initial.values())}): "
            "the loss is not finite. Check the scene runs (`jaxfiber run`) before fitting it."
        )
    settings = {"loss": loss, "optimizer": optimizer, "learning_rate": lr, "tolerance": float(tolerance)}
    result = _package(setup, history, settings, adjoint, trace_count() - traces_before, started)
    bar.close(
        f"{'converged' if result.converged else 'stopped'}: {result.status}; "
        f"{_fmt_values(names, result.values.values())}, final loss {result.final_loss:.4g}"
    )
    return result


def _check_options(loss: str, optimizer: str, adjoint: str, max_iterations: int, tolerance: float, learning_rate):
    """Raise `ValueError` (with a suggestion for a misspelt name) for a bad setting of `fit`."""
    if optimizer not in OPTIMIZERS:
        raise ValueError(
            f"Unknown optimizer {optimizer!r}; choose one of {', '.join(OPTIMIZERS)}.{nearest(optimizer, OPTIMIZERS)}"
        )
    check_loss(loss)
    if adjoint not in ADJOINTS:
        raise ValueError(
            f"Unknown adjoint {adjoint!r}; choose one of {', '.join(ADJOINTS)}.{nearest(adjoint, ADJOINTS)}"
        )
    if int(max_iterations) < 0:
        raise ValueError(f"`max_iterations` must be ≥ 0, got {max_iterations}.")
    if not (tolerance >= 0 and math.isfinite(tolerance)):
        raise ValueError(f"`tolerance` must be a finite number ≥ 0, got {tolerance!r}.")
    if learning_rate is not None and not (math.isfinite(learning_rate) and learning_rate > 0):
        raise ValueError(
            f"`learning_rate` (CLI --learning-rate) must be a finite number > 0 (step per unit log-parameter), "
            f"got {learning_rate!r}; leave it out for the optimizer's default."
        )


@dataclasses.dataclass(frozen=True)
class _Setup:
    """What a fit works on: the objective, the scene (or None), the parameters and their map to the model's
    log-parameters."""

    names: tuple
    objective: FitObjective
    scene: object
    term_index: dict
    initial: dict
    matrix: np.ndarray
    offset: np.ndarray
    source: str | None


def _set_up(scene_or_builder, target, names, loss: str, adjoint: str) -> _Setup:
    """Build the problem, check the target against it and map the parameters (all before anything compiles)."""
    problem, scene = resolve_problem(scene_or_builder)
    fit_objective = FitObjective.create(problem, target, loss=loss, adjoint=adjoint)
    term_index = elastic_terms(problem.model)
    check_scalar_stiffness(problem.model, term_index)
    initial, matrix, offset = parameter_map(names, problem.model, scene, term_index)
    return _Setup(names, fit_objective, scene, term_index, initial, matrix, offset, target_source(target))


@dataclasses.dataclass
class _History:
    """The iterates of a fit: loss, gradient norm, log-parameters `(p,)`, and why it stopped."""

    losses: list = dataclasses.field(default_factory=list)
    grad_norms: list = dataclasses.field(default_factory=list)
    thetas: list = dataclasses.field(default_factory=list)
    converged: bool = False
    status: str = ""
    first_iteration_time: float = 0.0


def _iterate(setup: _Setup, optimizer, lr, max_iterations: int, tolerance: float, bar, started) -> _History:
    """Run the optimizer from the initial values until converged, stopped, or the simulation fails."""
    names, p = setup.names, len(setup.names)
    dtype = setup.objective.y0.positions.dtype
    theta = jnp.asarray(np.pad(np.log([setup.initial[n] for n in names]), (0, N_SLOTS - p)), dtype=dtype)
    stepper = make_stepper(optimizer, setup.objective, setup.matrix, setup.offset, lr, theta)
    value, grad = stepper.evaluate(theta)
    history = _History(first_iteration_time=time.perf_counter() - started)
    k = 0
    while True:
        v, gn = float(value), float(jnp.linalg.norm(grad))
        if not (math.isfinite(v) and math.isfinite(gn)):
            history.status = (
                "the simulation failed (non-finite loss or gradient) at "
                f"{_fmt_values(names, np.exp(np.asarray(theta)[:p]))}; stopped at the previous iterate "
                "(check the scene's max_steps / tolerances at those values)"
            )
            return history
        history.losses.append(v)
        history.grad_norms.append(gn)
        history.thetas.append(np.asarray(theta)[:p])
        bar.update(k, _progress_detail(k, max_iterations, v, gn, names, np.exp(history.thetas[-1])))
        stop = _stop_reason(history.losses, gn, k, tolerance, max_iterations)
        if stop is not None:
            history.converged, history.status = stop
            return history
        theta, value, grad = stepper.step(theta, value, grad)
        if stepper.stalled:
            history.status = (
                f"the line search found no lower loss along the L-BFGS direction at iterate {k} (gradient norm "
                f"{gn:.3g} > tolerance {tolerance:g}): the loss is flat to round-off there, or the simulation "
                "is not accurate enough for this tolerance; loosen `tolerance` or tighten the scene's rtol/atol"
            )
            return history
        k += 1


def _stop_reason(losses, grad_norm, k, tolerance, max_iterations) -> tuple[bool, str] | None:
    """`(converged, status)` when the fit should stop after iterate `k`, else `None`."""
    v = losses[-1]
    if grad_norm <= tolerance:
        return True, f"gradient norm {grad_norm:.3g} ≤ tolerance {tolerance:g}"
    if k >= 1 and losses[-2] >= v and losses[-2] - v <= tolerance * max(abs(v), 1e-300):
        return True, f"relative loss decrease {(losses[-2] - v) / max(v, 1e-300):.3g} ≤ tolerance {tolerance:g}"
    if k >= max_iterations:
        return False, f"reached max_iterations = {max_iterations}"
    return None


def _progress_detail(k, total, loss, grad_norm, names, values) -> str:
    """`k/total  loss …  |grad| …  k_b=…` for the progress bar (values in physical units)."""
    vals = " ".join(f"{PARAMETERS[n][1]}={v:.5g}" for n, v in zip(names, values, strict=True))
    return f"{k:>4d}/{total}  loss {loss:.4e}  |grad| {grad_norm:.3e}  {vals}"


def _package(setup: _Setup, history: _History, settings: dict, adjoint: str, n_traces: int, started) -> FitResult:
    """The `FitResult` of a finished fit: fitted values, model and scene, histories, settings, timings."""
    model = setup.objective.model
    theta = history.thetas[-1]
    values = fitted_values(setup.names, theta)
    stiffness = fitted_stiffness(theta, setup.matrix, setup.offset, model, setup.term_index)
    load_scale = fitted_load_scale(theta, setup.matrix, setup.offset, model)
    a = float(model.bead_radius)
    final_loss = history.losses[-1]
    return FitResult(
        parameters=setup.names,
        values=values,
        initial_values=setup.initial,
        final_loss=final_loss,
        final_rms=math.sqrt(final_loss) * (a if settings["loss"] != "curvature" else 1 / a),
        loss_history=np.asarray(history.losses),
        grad_norm_history=np.asarray(history.grad_norms),
        parameter_history=np.exp(np.stack(history.thetas)),
        converged=history.converged,
        status=history.status,
        iterations=len(history.losses) - 1,
        scene=fitted_scene(setup.scene, values, stiffness, load_scale) if setup.scene is not None else None,
        model=with_load_scale(with_stiffness(model, setup.term_index, stiffness), load_scale),
        adjoint=adjoint,
        n_traces=n_traces,
        wall_time=time.perf_counter() - started,
        first_iteration_time=history.first_iteration_time,
        target_source=setup.source,
        **settings,
    )


def _fmt_values(names, values) -> str:
    return ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, values, strict=True))


def trajectory_loss(
    scene_or_builder,
    target,
    log_stiffness=None,
    *,
    loss: str = "positions",
    adjoint: str = "recursive_checkpoint",
):
    """The fit's objective, for checks and custom optimizers: the loss and its gradient with respect to the
    log-stiffness of every elastic term present, in the order stretch, bend, twist, then (if the model has loads on
    chosen beads) the log of the factor on the loads.

    Args:
        scene_or_builder: as for `fit`.
        target: as for `fit`.
        log_stiffness: `(n_terms,)` log of the stiffnesses (force/length, force·length), then the log load scale
            (0: the loads as given); default: the model's.
        loss: as for `fit`.
        adjoint: as for `fit`.

    Returns:
        `(loss, grad, names)`: the dimensionless loss, its gradient `(n_terms,)` (per unit log-parameter), and the
        term names (`"loads"` last for the load scale).
    """
    problem = FitObjective.create(scene_or_builder, target, loss=loss, adjoint=adjoint)
    if log_stiffness is None:
        log_stiffness = problem.log_stiffness()
    value, grad = objective(jnp.asarray(log_stiffness, problem.y0.positions.dtype), problem)
    return value, grad, problem.terms


__all__ = ["DEFAULT_OPTIMIZER", "LOSSES", "OPTIMIZERS", "FitResult", "fit", "trajectory_loss"]
