"""The outcome of a run on the host: success, or a message that says what went wrong and what to try.

The library's one failure policy: a solve never raises on a numerical failure (diffrax `throw=False`); the `Solution`
carries diffrax's result code, and `result_message` turns it (and any non-finite saved state) into words.
Bad input raises `ValueError` before anything is compiled (or `eqx.error_if` under tracing).
"""

from __future__ import annotations

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np

from ._simulate import Solution

NON_FINITE = (
    "the state became non-finite (NaN or inf); the time step or the stiffness is likely too large for the solver"
)
"""The message of a run whose solver succeeded but whose saved states are not finite."""

_MESSAGES = (
    (
        dfx.RESULTS.max_steps_reached,
        "the solver reached max_steps before the end time; raise `max_steps` or loosen rtol/atol "
        "(or use an implicit solver for a stiff fiber)",
    ),
    (dfx.RESULTS.singular, "a linear solve inside the implicit solver was singular"),
    (dfx.RESULTS.breakdown, "the step size fell to zero or the state became non-finite"),
    (dfx.RESULTS.dt_min_reached, "the step size fell below its minimum"),
    (dfx.RESULTS.nonlinear_max_steps_reached, "the implicit solver's Newton iteration did not converge"),
    (dfx.RESULTS.nonlinear_divergence, "the implicit solver's Newton iteration diverged"),
)


def solver_message(result) -> str | None:
    """`None` for a successful diffrax result, else what went wrong in words."""
    if bool(result == dfx.RESULTS.successful):
        return None
    for code, message in _MESSAGES:
        if bool(result == code):
            return message
    return str(result)


def result_message(solution: Solution) -> tuple[bool, str]:
    """(ok, message) on the host for a finished `Solution` (also flags non-finite saved states)."""
    message = solver_message(solution.result)
    if message is not None:
        return False, message
    finite = all(bool(jnp.all(jnp.isfinite(leaf[-1]))) for leaf in jax.tree_util.tree_leaves(solution.ys))
    return (True, "successful") if finite else (False, NON_FINITE)


def last_finite_index(solution: Solution) -> int:
    """Index of the last saved state that is finite everywhere (−1 if none)."""
    ok = None
    for leaf in jax.tree_util.tree_leaves(solution.ys):
        leaf_ok = np.all(np.isfinite(np.asarray(leaf)).reshape(leaf.shape[0], -1), axis=1)
        ok = leaf_ok if ok is None else ok & leaf_ok
    idx = np.nonzero(ok)[0]
    return int(idx[-1]) if idx.size else -1
