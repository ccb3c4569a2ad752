"""Time integration with diffrax: one jit-compiled program per model structure, differentiable end to end."""

from __future__ import annotations

import warnings

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array

SOLVERS = {
    "tsit5": (dfx.Tsit5, "adaptive"),
    "dopri5": (dfx.Dopri5, "adaptive"),
    "dopri8": (dfx.Dopri8, "adaptive"),
    "kvaerno3": (dfx.Kvaerno3, "adaptive"),
    "kvaerno5": (dfx.Kvaerno5, "adaptive"),
    "euler": (dfx.Euler, "fixed"),
    "heun": (dfx.Heun, "fixed"),
    "midpoint": (dfx.Midpoint, "fixed"),
    "tsit5_fixed": (dfx.Tsit5, "fixed"),
}
"""Solver names: explicit adaptive (tsit5 default, dopri5, dopri8), implicit adaptive for stiff fibers
(kvaerno3, kvaerno5), fixed step (euler, heun, midpoint, tsit5_fixed = Tsit5 at constant step)."""

ADJOINTS = {
    "recursive_checkpoint": dfx.RecursiveCheckpointAdjoint,
    "direct": dfx.DirectAdjoint,
    "backsolve": dfx.BacksolveAdjoint,
}

MESSAGES = {
    "successful": "",
    "max_steps_reached": "the solver reached max_steps before the end time; raise `max_steps` or loosen rtol/atol "
    "(or use an implicit solver for a stiff fiber)",
    "singular": "a linear solve inside the implicit solver was singular",
    "breakdown": "the step size fell to zero or the state became non-finite",
    "dt_min_reached": "the step size fell below its minimum",
    "nonlinear_max_steps_reached": "the implicit solver's Newton iteration did not converge",
    "nonlinear_divergence": "the implicit solver's Newton iteration diverged",
    "non_finite_state": "the state became non-finite (NaN or inf); the time step or the stiffness is likely too "
    "large for the solver",
}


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


def make_solver(name: str, rtol: float = 1e-6, atol: float = 1e-8):
    """Solver instance and 'adaptive' / 'fixed' for a name of `SOLVERS`.

    Implicit solvers use a full Newton iteration (Jacobian refreshed each iteration) at the step-size
    controller's tolerances: on stiff fibers diffrax's default chord iteration kept failing and halved the step
    (measured: 1639 steps, 882 rejected, vs 35 steps, 5 rejected, for k_s a²/k_b = 1e4 over 2 time units). Its
    linear solves are `_hydro._linalg.LoopBatchedLU` (LU that loops over a vmapped batch on CPU, see there).
    """
    from .._misc import nearest
    from ..hydro._linalg import LoopBatchedLU

    if name not in SOLVERS:
        raise ValueError(f"Unknown solver {name!r}; choose one of {sorted(SOLVERS)}.{nearest(name, SOLVERS)}")
    cls, kind = SOLVERS[name]
    if issubclass(cls, dfx.AbstractImplicitSolver):
        # LU without batched LAPACK calls on CPU: a vmap over implicit runs (a sweep) cannot hang jaxlib's pool.
        return cls(root_finder=optx.Newton(rtol=rtol, atol=atol, linear_solver=LoopBatchedLU())), kind
    return cls(), kind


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
    solver: str = "tsit5",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    dt0: float | None = None,
    max_steps: int = 100_000,
    adjoint: str = "recursive_checkpoint",
) -> Solution:
    """Integrate `model` (a `FlexibleFiber` or `RigidFiber`) from state `y0`.

    Args:
        model: the model tree; its parameter values can change without recompiling.
        y0: initial `FiberState` / `RigidState`.
        save_times: `(n_save,)` increasing times (time units) at which the state is saved; the run ends at the last.
        t0: start time (default: the first save time).
        solver: a name of `SOLVERS`.
        rtol, atol: tolerances of the adaptive step-size controller (ignored by fixed-step solvers).
        dt0: initial (adaptive) or constant (fixed) step, time units; `None` lets diffrax choose (adaptive only).
        max_steps: the most steps the solver may take.
        adjoint: how gradients flow through the solve: `"recursive_checkpoint"` (default), `"direct"`,
            `"backsolve"`.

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
    solver_obj, kind = make_solver(solver, rtol, atol)
    if kind == "fixed":
        if dt0 is None:
            raise ValueError(f"Fixed-step solver {solver!r} needs `dt0` (the constant step, time units).")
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
        step_ts = save_times if issubclass(SOLVERS[solver][0], dfx.AbstractImplicitSolver) else None
        controller = dfx.PIDController(rtol=rtol, atol=atol, step_ts=step_ts)
    if dt0 is not None:
        dt0 = jnp.asarray(dt0, dtype=dtype)
    if adjoint not in ADJOINTS:
        raise ValueError(f"Unknown adjoint {adjoint!r}; choose one of {sorted(ADJOINTS)}.")
    return _solve(model, y0, t0, t1, dt0, save_times, solver_obj, controller, int(max_steps), ADJOINTS[adjoint]())


def result_message(solution: Solution) -> tuple[bool, str]:
    """(ok, message) on the host for a finished `Solution` (also flags non-finite saved states)."""
    res = solution.result
    ok = bool(res == dfx.RESULTS.successful)
    finite = all(bool(jnp.all(jnp.isfinite(leaf[-1]))) for leaf in jax.tree_util.tree_leaves(solution.ys))
    if ok and finite:
        return True, "successful"
    if ok and not finite:
        return False, MESSAGES["non_finite_state"]
    for name, msg in MESSAGES.items():
        if name != "successful" and hasattr(dfx.RESULTS, name) and bool(res == getattr(dfx.RESULTS, name)):
            return False, msg
    return False, str(res)


def last_finite_index(solution: Solution) -> int:
    """Index of the last saved state that is finite everywhere (−1 if none)."""
    ok = None
    for leaf in jax.tree_util.tree_leaves(solution.ys):
        leaf_ok = np.all(np.isfinite(np.asarray(leaf)).reshape(leaf.shape[0], -1), axis=1)
        ok = leaf_ok if ok is None else ok & leaf_ok
    idx = np.nonzero(ok)[0]
    return int(idx[-1]) if idx.size else -1
