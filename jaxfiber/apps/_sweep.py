r"""Parameter sweeps: scenes that differ only in parameter values, run as one jit-compiled vmapped program.

`sweep(scene, vary={"fiber.bend_stiffness": [1, 10, 100], "flow.rate": [0.5, 1.0]})` makes one member scene per
combination of values (an outer-product grid by default, C order with the first key slowest; `zip=True` pairs the
i-th values instead), builds each member's `Problem`, checks that all share one tree structure and static
configuration (else a `ValueError` names the key that changes the structure: a sweep varies values, not which
effects exist; `jaxfiber.apps._sweep_members`) and integrates them together with the batch engine
(`jaxfiber.apps._batch`: `simulate` under `jax.vmap`).

* **One compilation.** Members are run in chunks of `chunk_size` (default: all at once); the last chunk is padded
  with copies of its last member so every chunk has the same shape and the program compiles once.
* **Failures stay per member.** Each member gets its own status (`"successful"` or `"failed: …"`, e.g.
  `max_steps` reached by a stiff member or a non-finite state), and the others are unaffected.
* **Devices.** With several devices (default: all devices of the default backend) each chunk is sharded along the
  member axis (`NamedSharding` of a 1-d mesh); the chunk is padded to a multiple of the device count.
* **Dask.** `sweep(..., cluster=client)` or `sweep_dask(scene, vary, client)` sends each chunk (one vmapped
  program) to a `dask.distributed` client as a task; each worker compiles once and runs its chunks.

Besides scene keys, `vary` accepts `fiber.initial.angle` (rad): the fiber axis at that angle from $e_x$ in the
x–y (shear) plane, i.e. `fiber.initial.direction = (cos φ, sin φ, 0)`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Mapping

import jax
import numpy as np

from ..io import check_new_output
from ..scene import Scene, build, scene_from_dict
from ._batch import BatchRun, chunk_length, resolve_devices, run_chunk, run_problems
from ._progress import Progress
from ._run_guard import check_sweep_memory
from ._sweep_members import grid_values, sweep_members
from ._sweep_result import SweepResult

_OVERRIDE = "--ignore-memory-limit (check_memory=False)"


def sweep(
    scene: Scene,
    vary: Mapping,
    *,
    zip: bool = False,
    chunk_size: int | None = None,
    devices=None,
    output=None,
    force: bool = False,
    cluster=None,
    progress: bool = True,
    check_memory: bool = True,
) -> SweepResult:
    """Run the members of a parameter sweep as one compiled, vmapped program (chunked, optionally sharded).

    Args:
        scene: the base `Scene`.
        vary: scene key (or `SWEEP_ALIASES` key) → list of values (in the key's unit); every key must vary only
            values, never the model's structure.
        zip: pair the i-th values of all keys (all lists the same length) instead of the outer product.
        chunk_size: members per compiled call (default: all); bounds memory. The last chunk is padded.
        devices: devices to shard each chunk across: `None` (all devices of the default backend), a count, or a
            list. Chunks are rounded up to a multiple of the device count.
        output: HDF5 path to write (layout: `jaxfiber.io.write_sweep`); refused before any work if it exists,
            unless `force`.
        cluster: a `dask.distributed.Client`: send the chunks to its workers (see `sweep_dask`).
        progress: a progress bar on stderr and the summary on stdout.
        check_memory: refuse, before any member is made, a sweep whose estimated memory (all members kept, one
            chunk solved) exceeds what the machine has available; False overrides (CLI `--ignore-memory-limit`).

    Returns:
        `SweepResult`. Failed members do not raise: their `status` says why.

    Raises:
        ValueError: an unknown key, a member scene that is invalid (the member is named), or a key that changes
            the compiled program (named). FileExistsError: `output` exists and `force` is not set.
            MemoryError: the estimate exceeds the machine's memory (with `check_memory`).
    """
    if check_memory and isinstance(scene, Scene) and isinstance(vary, Mapping):
        check_sweep_memory(scene, vary, zip=zip, chunk_size=chunk_size, flag=_OVERRIDE)
    if cluster is not None:
        return sweep_dask(
            scene,
            vary,
            cluster,
            chunk_size=chunk_size,
            zip=zip,
            output=output,
            force=force,
            progress=progress,
        )
    started = time.perf_counter()
    _refuse_existing(output, force)
    keys, shape, values, scenes, problems = sweep_members(scene, vary, zip=zip)
    devs = resolve_devices(devices)
    k = chunk_length(chunk_size, len(problems), len(devs))
    bar = _ChunkProgress(progress, len(problems), math.ceil(len(problems) / k), started)
    run = run_problems(problems, chunk_size=k, devices=devs, on_chunk=bar.chunk_done)
    result = _result(scene, keys, zip, shape, values, vary, scenes, problems, run, "local", started, bar.first)
    return _finish(result, output, force, progress, bar)


def sweep_dask(
    scene: Scene,
    vary: Mapping,
    client,
    *,
    chunk_size: int | None = None,
    zip: bool = False,
    output=None,
    force: bool = False,
    progress: bool = True,
) -> SweepResult:
    """`sweep` with each chunk (one vmapped program) sent as a task to a `dask.distributed.Client`.

    Members are validated and checked for a common structure here; each worker rebuilds its chunk from the member
    scenes, compiles the batched program once (per worker process) and runs it on its first device, in the
    precision of this process (float64 when `jax_enable_x64` is on here). Results equal `sweep(...,
    chunk_size=chunk_size)` run in one process on the same kind of machine. Needs the `distributed` extra
    (`pip install "jaxfiber[distributed]"`).
    """
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ImportError(
            'sweep_dask needs dask.distributed: pip install "jaxfiber[distributed]" (or dask[distributed]).'
        ) from None
    from distributed import as_completed

    started = time.perf_counter()
    _refuse_existing(output, force)
    keys, shape, values, scenes, problems = sweep_members(scene, vary, zip=zip)
    m = len(scenes)
    k = chunk_length(chunk_size, m, 1)
    x64 = bool(jax.config.jax_enable_x64)
    givens = [dict(s.given) for s in scenes]
    futures = [client.submit(_chunk_task, givens[i : i + k], scene.source, k, x64, pure=False) for i in range(0, m, k)]
    bar = _ChunkProgress(progress, m, len(futures), started)
    parts, seconds = {}, []
    index = {f.key: j for j, f in enumerate(futures)}  # futures' keys are unique per submission
    done = 0
    for future in as_completed(futures):
        part = future.result()
        parts[index[future.key]] = part
        seconds.append(time.perf_counter() - started - sum(seconds))
        done += len(part["ok"])
        bar.chunk_done(done, part)
    run = BatchRun.from_parts(
        [parts[j] for j in range(len(futures))],
        chunk_size=k,
        n_devices=1,
        chunk_seconds=seconds,
        n_traces=None,
    )
    result = _result(scene, keys, zip, shape, values, vary, scenes, problems, run, "dask", started, bar.first)
    return _finish(result, output, force, progress, bar)


def _chunk_task(givens: list, source, pad_to: int, x64: bool) -> dict:
    """A dask task: rebuild the chunk's member scenes from their given keys and run them (one vmapped program)."""
    with jax.enable_x64(x64):
        problems = [build(scene_from_dict(dict(g), source=source)) for g in givens]
        return run_chunk(problems, [jax.devices()[0]], pad_to)


# ----------------------------------------------------------------------------------------------------------
# Pieces shared by both drivers


def _refuse_existing(output, force: bool) -> None:
    """Refuse an output that exists (without `force`) or whose folder is missing, before any work."""
    if output is not None:
        check_new_output(output, force=force)


class _ChunkProgress:
    """The sweep's progress bar (members done, chunks, failures) and the time to the end of the first chunk."""

    def __init__(self, enabled: bool, n_members: int, n_chunks: int, started: float):
        self.n_members, self.n_chunks, self.started = n_members, n_chunks, started
        self.chunks = self.failed = 0
        self.first = None
        self.bar = Progress("sweep", total=n_members, enabled=enabled)
        self.bar.note(f"{n_members} members in {n_chunks} chunks; compiling the batched solve…")

    def chunk_done(self, members_done: int, part: dict) -> None:
        if self.first is None:
            self.first = time.perf_counter() - self.started
        self.chunks += 1
        self.failed += int((~part["ok"]).sum())
        self.bar.update(
            members_done,
            f"chunk {self.chunks}/{self.n_chunks}  {members_done}/{self.n_members} members  {self.failed} failed",
        )


def _result(scene, keys, zip, shape, values, vary, scenes, problems, run: BatchRun, backend, started, first):
    return SweepResult(
        scene=scene,
        keys=keys,
        grid="zip" if zip else "outer",
        shape=shape,
        values=values,
        grid_values=grid_values(keys, vary),
        scenes=tuple(scenes),
        time=np.asarray(problems[0].save_times),
        states=run.states,
        status=run.status,
        ok=run.ok,
        n_saved=run.n_saved,
        num_steps=run.num_steps,
        num_rejected_steps=run.num_rejected_steps,
        chunk_size=run.chunk_size,
        n_chunks=run.n_chunks,
        n_devices=run.n_devices,
        backend=backend,
        n_traces=run.n_traces,
        wall_time=time.perf_counter() - started,
        first_chunk_time=first or 0.0,
    )


def _finish(result: SweepResult, output, force, progress, bar: _ChunkProgress) -> SweepResult:
    if output is not None:
        result.save(output, force=force)
        result = dataclasses.replace(result, path=os.fspath(output))
    bar.bar.close()
    if progress:
        print(result.summary(), flush=True)
    return result


__all__ = ["SweepResult", "sweep", "sweep_dask"]
