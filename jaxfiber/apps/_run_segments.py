"""The segment loop of a run: integrate one output segment, compute what each saved state records, append it.

Each segment is one `simulate` call from the last saved state over the segment's save times (`SegmentPlan`).
Its states go to the host in one transfer; their diagnostics (`model.diagnostics`, vmapped over the segment, with
the same batch size every time so they compile once) and the rheology rows are appended to the file with the
save times. A solver failure keeps the finite states before it and ends the loop with a `"failed: …"` status.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..analysis._stress import continued_angle, saved_rheology_rows
from ..integrate import last_finite_index, result_message, simulate
from ..io import TrajectoryFile, WriteError
from ._progress import Progress
from ._run_plan import SegmentPlan, Start


@eqx.filter_jit
def batch_diagnostics(model, ys, ts) -> dict:
    """`model.diagnostics` (the datasets besides `time`, units as in `jaxfiber.io.UNITS`) of a batch of states
    `ys` (leading axis) at the times `ts` (same length; a time-dependent load needs them)."""
    return jax.vmap(model.diagnostics)(ys, ts)


def shear_rate(model) -> float:
    """$\\dot\\gamma = L_{xy}$ of the model's flow (1/time); 0 without a flow."""
    return 0.0 if model.flow is None else float(model.flow.velocity_gradient[0, 1])


def rheology_rows(model, rows: dict, previous_angle) -> dict:
    """Particle stresslet (force·length), [η], [N1], [N2] (1) and the end-to-end angle (rad), continued from
    `previous_angle`, of the rows about to be appended (host NumPy)."""
    out = saved_rheology_rows(
        rows["positions"],
        rows["hydrodynamic_forces"],
        rows["stresslets"],
        viscosity=model.viscosity,
        bead_radius=model.bead_radius,
        shear_rate=shear_rate(model),
    )
    out["angle"] = continued_angle(rows["positions"], previous_angle)
    return out


def _row(tree, index):
    """State `index` of a batch of host (NumPy) states, as device arrays."""
    return jax.tree.map(lambda a: jnp.asarray(a[index]), tree)


def _first_rows(tree, k):
    """States 0…k of a host batch, the later (possibly non-finite) ones replaced by state 0.

    The batch keeps its size, so the diagnostics never recompile for a failed segment. (Host-side
    NumPy, like `_row`: eager `jax.numpy` ops would each compile once per process.)
    """

    def keep(a):
        mask = (np.arange(a.shape[0]) <= k).reshape(-1, *[1] * (a.ndim - 1))
        return jnp.asarray(np.where(mask, a, a[0]))

    return jax.tree.map(keep, tree)


def segment_rows(model, host, ts, first: int, k: int, previous_angle) -> dict:
    """The rows `first … k` of a segment's host states `host` at the save times `ts`: every dataset of the file
    (diagnostics, rheology rows, `time`)."""
    ys = _first_rows(host, k)
    leaf = jax.tree_util.tree_leaves(ys)[0]
    times = np.asarray(ts, float)
    times = jnp.asarray(np.resize(times, leaf.shape[0]) if times.shape[0] != leaf.shape[0] else times, leaf.dtype)
    rows = {name: np.asarray(a)[first : k + 1] for name, a in batch_diagnostics(model, ys, times).items()}
    rows.update(rheology_rows(model, rows, previous_angle))
    rows["time"] = np.asarray(ts[first : k + 1])
    return rows


def row_layout(model, y0, plan: SegmentPlan) -> dict:
    """Dataset path → `(row shape, dtype)` of everything a run of `model` writes: the rows of a segment of copies
    of `y0` (the diagnostics compile here once, as the segments would; no integration)."""
    host = jax.tree.map(lambda a: np.repeat(np.asarray(a)[None], plan.per + 1, axis=0), y0)
    rows = segment_rows(model, host, plan.times(0), 0, 0, None)
    return {name: (np.shape(a)[1:], np.asarray(a).dtype) for name, a in rows.items()}


def error_message(e: BaseException) -> str:
    """The first line of an error raised inside the integration (or its type's name)."""
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def incomplete_status(done: int, t: float) -> str:
    """Status of a run stopped by `max_segments` after `done` segments at time `t`."""
    return f"incomplete: stopped after {done} segments at t = {t:g}; resume to continue"


def failed_status(message: str, ts, t_saved: float) -> str:
    """Status of a run whose segment over the save times `ts` failed with `message`; `t_saved` is the time of
    the last saved state (NaN when none is)."""
    return f"failed: {message} (in the segment t = {ts[0]:g} … {ts[-1]:g}; states up to t = {t_saved:g} are saved)"


def status_after(exc: BaseException, t_saved: float) -> str | None:
    """Status of a run stopped by the exception `exc` (which propagates) with its last saved state at `t_saved`:
    Ctrl-C and a write error (disk full, ...) are resumable, any other error (a bug) is a failure; None for the
    others (e.g. `SystemExit`), which leave the status as it was."""
    if isinstance(exc, KeyboardInterrupt):
        return f"interrupted at t = {t_saved:g}; resume to continue"
    if isinstance(exc, WriteError):  # the committed states are intact: fix the disk and resume
        return f"interrupted by a write error at t = {t_saved:g} ({exc}); resume to continue"
    if isinstance(exc, Exception):
        return f"failed: {type(exc).__name__}: {exc}"
    return None


def progress_detail(t: float, duration: float) -> str:
    """The progress bar's simulated time, `t = x/y` (time)."""
    return f"t = {t:.4g}/{duration:.4g}"


class SegmentLoop:
    """Integrates the segments of `plan` from `start` and appends each to `f`.

    Its counters (`steps`, `rejected_steps` over all runs of the file, of the committed segments; `done`, segments
    integrated here) stay readable when the loop stops on an exception.
    """

    def __init__(self, problem, f: TrajectoryFile, plan: SegmentPlan, start: Start, bar: Progress, wall_time=None):
        self.model, self.kwargs = problem.model, problem.options.as_kwargs()
        self.f, self.plan, self.bar = f, plan, bar
        self.first, self.y = start.segment, start.y
        self.steps, self.rejected_steps, self.done = start.steps, start.rejected_steps, 0
        self.wall_time = wall_time or (lambda: start.wall_time)

    def run(self, max_segments: int | None = None) -> str:
        """Integrate every remaining segment (at most `max_segments`); the run's status."""
        plan = self.plan
        for j in range(self.first, plan.n_segments):
            if max_segments is not None and self.done >= max_segments:
                return incomplete_status(self.done, plan.start_time(j))
            ok, message = self.segment(j)
            if not ok:
                return failed_status(message, plan.times(j), plan.saved_time(len(self.f)))
            self.done += 1
            t = plan.end_time(j)
            self.bar.update(t, progress_detail(t, plan.duration))
        return "successful"

    def segment(self, j: int) -> tuple[bool, str]:
        """Integrate segment `j` and append its states: `(ok, message)`; a failure keeps the finite states."""
        ts, n_new = self.plan.times(j), self.plan.n_new(j)
        try:
            sol = simulate(self.model, self.y, ts, **self.kwargs)
            ok, message = result_message(sol)
            # the counters include a segment once its rows are committed (an interrupted one is done again)
            steps = self.steps + int(sol.num_steps)
            rejected = self.rejected_steps + int(sol.num_rejected_steps)
            k = n_new if ok else min(last_finite_index(sol), n_new)
            host = jax.tree.map(np.asarray, sol.ys)  # one transfer per segment
            first = 0 if j == 0 else 1  # the start of a later segment is already in the file
            if k >= first:
                self._append(host, ts, first, k, steps, rejected)
            self.steps, self.rejected_steps = steps, rejected
            if ok:
                self.y = _row(host, n_new)
        except (eqx.EquinoxRuntimeError, jax.errors.JaxRuntimeError) as e:
            return False, error_message(e)
        return ok, message

    def _append(self, host, ts, first: int, k: int, steps: int, rejected: int) -> None:
        f = self.f
        previous = f.row("angle", len(f) - 1) if len(f) and "angle" in f else None
        rows = segment_rows(self.model, host, ts, first, k, previous)
        # the rows and the counters up to this segment are committed together (units: `jaxfiber.io.UNITS`)
        f.append(
            rows, steps=steps, rejected_steps=rejected, accepted_steps=steps - rejected, wall_time=self.wall_time()
        )
