"""Running a scene: integrate it segment by segment into an HDF5 trajectory file, resumable, with a report.

The pieces, one job each: `_run_plan` (the output segments, the resume point and opening the file; the file's
layout is `jaxfiber.io`'s), `_run_segments` (the segment loop and the status a stopped run leaves), `_run_result`
(`RunResult`, the summary and the rheology read back from the file) and the progress bar of `_progress`.
"""

from __future__ import annotations

import os
import time

from ..io import WriteError
from ..scene import Scene, build
from ._progress import Progress
from ._run_guard import check_run_memory
from ._run_plan import SegmentPlan, open_output
from ._run_result import RunResult as RunResult, format_rheology as format_rheology, safe_rheology_summary
from ._run_segments import SegmentLoop, progress_detail, row_layout, shear_rate, status_after


def _output_path(scene, output, resume: bool, force: bool) -> str:
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a Scene (see load_scene / default_scene), got {type(scene).__name__}.")
    if resume and force:
        raise ValueError("`resume` and `force` exclude each other: resume continues the file, force replaces it.")
    return os.fspath(output if output is not None else scene["output.path"])


def run_scene(
    scene: Scene,
    output=None,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    max_segments: int | None = None,
    check_memory: bool = True,
) -> RunResult:
    """Simulate a scene and write its trajectory and diagnostics to HDF5, one output segment at a
    time.

    Args:
        scene: the `Scene`.
        output: HDF5 path (default: the scene's `output.path`).
        resume: continue an interrupted run in `output` (its stored scene must equal `scene`, apart
            from name and output path); the result equals an uninterrupted run.
        force: overwrite an existing `output`.
        progress: show a progress bar on stderr (% of the simulated time, t, elapsed wall time, ETA) and
            print a summary on stdout.
        max_segments: stop after this many segments (status `"incomplete"`, resumable), e.g. for job
            time limits.
        check_memory: refuse, before building anything, a run whose estimated memory exceeds what the machine
            has available (`MemoryError` with the estimate and the way out); False overrides (CLI
            `--ignore-memory-limit`).

    Returns:
        `RunResult`. A solver failure does not raise: the run stops, the states up to the failure
            are written and `status` (in the result and the file) says why. Ctrl-C marks the file
            "interrupted" (resumable) and re-raises.

    Raises:
        FileExistsError: `output` exists and neither `force` nor `resume` is set.
        jaxfiber.io.WriteError: the file could not be written (disk full, I/O error); the message names the file
            and the cause, and the file keeps every segment committed before (resumable once fixed).
        ValueError: `resume` with a different scene, a failed run, or both `resume` and `force`.
        MemoryError: the estimated memory exceeds the machine's (with `check_memory`).
    """
    path = _output_path(scene, output, resume, force)
    scene = scene.with_value("output.path", path)
    started = time.perf_counter()
    if check_memory:
        check_run_memory(scene)
    problem = build(scene)
    plan = SegmentPlan(problem.save_times, scene["time.segment_saves"])
    layout = lambda: row_layout(problem.model, problem.y0, plan)
    solver = (problem.options.solver, problem.options.choice)
    f, start = open_output(scene, path, plan, problem.y0, resume=resume, force=force, layout=layout, solver=solver)
    t0 = plan.start_time(start.segment)
    bar = Progress("run", total=plan.duration, done=t0, enabled=progress and start.segment < plan.n_segments)
    bar.update(t0, progress_detail(t0, plan.duration) + "  compiling and integrating the first segment…")
    loop = SegmentLoop(problem, f, plan, start, bar, lambda: start.wall_time + time.perf_counter() - started)
    status, stopped = "running", None
    try:
        f.set_attrs(status=status)
        status = loop.run(max_segments)
    except BaseException as e:
        status, stopped = status_after(e, plan.saved_time(len(f), empty=0.0)) or status, e
        raise
    finally:
        bar.close()
        wall = time.perf_counter() - started
        n_saved = len(f)
        rheology = safe_rheology_summary(f, shear_rate(problem.model))
        try:
            f.finish(
                status=status,
                wall_time=start.wall_time + wall,
                steps=loop.steps,
                rejected_steps=loop.rejected_steps,
                rheology=rheology,
            )
        except WriteError:
            if not isinstance(stopped, WriteError):  # after a write error the last commit stands as it is
                raise
        finally:
            f.close()
    result = RunResult(
        scene=scene,
        path=path,
        ok=status == "successful",
        status=status,
        n_saved=n_saved,
        t_end=plan.saved_time(n_saved, empty=0.0),
        wall_time=wall,
        steps=loop.steps,
        rejected_steps=loop.rejected_steps,
        segments=loop.done,
        rheology=rheology,
        solver=problem.options.solver,
        solver_choice=problem.options.choice,
    )
    if progress:
        print(result.summary(), flush=True)
    return result
