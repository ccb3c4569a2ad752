"""Time integration with diffrax: one jit-compiled program per model structure, differentiable end to end."""

from __future__ import annotations

import warnings

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ._auto import choose_solver
from ._solvers import as_adjoint, solver_entry


class Solution(eqx.Module):
    """A trajectory.

    Attributes:
        ts: `(n_save,)` save times (time units).
        ys: the state with a leading `n_save` axis (`FiberState` or `RigidState`); entries after a failure are
            not finite.
        result: diffrax result (`RESULTS`), `successful` on success.
        num_steps, num_accepted_steps, num_rejected_steps: solver statistics.
    """

    ts: Array
    ys: object
    result: object
    num_steps: Array
    num_accepted_steps: Array
    num_rejected_steps: Array


def _vector_field(t, y, model):
    return model.vector_field(t, y)


@eqx.filter_jit
def _solve(model, y0, t0, t1, dt0, save_times, solver, controller, max_steps, adjoint):
    term = dfx.ODETerm(_vector_field)
    sol = dfx.diffeqsolve(
        term,
        solver,
        t0,
        t1,
        dt0,
        y0,
        args=model,
        saveat=dfx.SaveAt(ts=save_times),
        stepsize_controller=controller,
        max_steps=max_steps,
        adjoint=adjoint,
        throw=False,
    )
    return Solution(
        sol.ts,
        sol.ys,
        sol.result,
        sol.stats["num_steps"],
        sol.stats["num_accepted_steps"],
        sol.stats["num_rejected_steps"],
    )


def simulate(
    model,
    y0,
    save_times,
    *,
    t0=None,
    solver: str | dfx.AbstractSolver = "tsit5",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    dt0: float | None = None,
    max_steps: int = 100_000,
    adjoint: str | dfx.AbstractAdjoint = "recursive_checkpoint",
) -> Solution:
    """Integrate `model` (a `FlexibleFiber` or `RigidFiber`) from state `y0`.

    Args:
        model: the model tree; its parameter values can change without recompiling.
        y0: initial `FiberState` / `RigidState`.
        save_times: `(n_save,)` increasing times (time units) at which the state is saved; the run ends at the last.
        t0: start time (default: the first save time).
        solver: a name of `SOLVERS`, or a diffrax solver instance (adaptive; the caller configures it). `"auto"`
            picks `"stiff"` or `"tsit5"` from the model's stiffness (`choose_solver`; needs concrete parameters).
        rtol, atol: tolerances of the adaptive step-size controller (ignored by fixed-step solvers).
        dt0: initial (adaptive) or constant (fixed) step, time units; `None` lets diffrax choose (adaptive only).
        max_steps: the most steps the solver may take.
        adjoint: how gradients flow through the solve: a name of `ADJOINTS` (`"recursive_checkpoint"`, the
            default, `"direct"`, `"backsolve"`) or a diffrax adjoint instance.

    Returns:
        `Solution`. Failures do not raise: `result` says why, and the states saved before it are kept.
    """
    leaves = jax.tree_util.tree_leaves(y0)
    dtype = leaves[0].dtype
    save_times = jnp.asarray(save_times, dtype=dtype)
    if save_times.ndim != 1 or save_times.shape[0] < 1:
        raise ValueError(f"`save_times` must be a non-empty 1-d array of times, got shape {save_times.shape}.")
    st = np.asarray(save_times) if not isinstance(save_times, jax.core.Tracer) else None
    if st is not None and np.any(np.diff(st) < 0):
        raise ValueError("`save_times` must be non-decreasing.")
    t0 = save_times[0] if t0 is None else jnp.asarray(t0, dtype=dtype)
    t1 = save_times[-1]
    if isinstance(solver, str) and solver == "auto":
        if any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(model)):
            raise ValueError(
                "solver='auto' reads the model's stiffnesses and cannot inside a traced function (jit, grad, vmap): "
                "pick the solver outside, e.g. `jaxfiber.integrate.choose_solver(model, duration).solver`."
            )
        solver = choose_solver(model, float(t1 - t0)).solver
    if isinstance(solver, dfx.AbstractSolver):
        solver_obj, adaptive, implicit, label = solver, True, isinstance(solver, dfx.AbstractImplicitSolver), None
    else:
        entry = solver_entry(solver)
        solver_obj, adaptive, implicit, label = entry.make(rtol, atol), entry.adaptive, entry.implicit, solver
    if not adaptive:
        if dt0 is None:
            raise ValueError(f"Fixed-step solver {label!r} needs `dt0` (the constant step, time units).")
        controller = dfx.ConstantStepSize()
    else:
        if dtype == jnp.float32 and rtol < 1e-6:
            warnings.warn(
                f"float32 state with rtol={rtol:g}: float32 carries ~7 digits, so tolerances below 1e-6 "
                "cannot be met reliably; enable jax_enable_x64 for accurate simulation.",
                stacklevel=2,
            )
        # Implicit solvers interpolate between steps with a third-order Hermite polynomial, which leaves saved
        # states of a stiff fiber off its constraints (measured: saved bond strain 6e-5 at k_s a²/k_b = 1e6, where
        # the solver's own states have the quasi-static 3e-7); stepping to every save time saves those states.
        step_ts = save_times if implicit else None
        controller = dfx.PIDController(rtol=rtol, atol=atol, step_ts=step_ts)
    if dt0 is not None:
        dt0 = jnp.asarray(dt0, dtype=dtype)
    adjoint_obj = as_adjoint(adjoint)
    return _solve(model, y0, t0, t1, dt0, save_times, solver_obj, controller, int(max_steps), adjoint_obj)
