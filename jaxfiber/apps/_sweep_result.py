"""What a sweep computed (`SweepResult`): the members' trajectories and statuses, on their grid, and its file."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..scene import Scene


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """What a sweep computed. Member i of an outer grid sits at `np.unravel_index(i, shape)`.

    Attributes:
        scene: the base scene. keys: the varied keys, in grid order. grid: `"outer"` or `"zip"`.
        shape: grid shape (`(M,)` for zip).
        values: key → `(M,)` (or `(M, 3)`) value of every member (the coordinates, in the key's unit).
        grid_values: key → the listed values.
        scenes: the M member scenes.
        time: `(n_save,)` save times (time units, shared).
        states: every saved field by name: `positions` `(M, n_save, N, 3)` (length), `orientations`
            `(M, n_save, N, 4)` (unit quaternions, flexible) or `center` (length) and `orientation` (rigid).
        status: per member `"successful"` or `"failed: …"`; ok: `(M,)` bool; n_saved: `(M,)` leading finite
            saved states; num_steps, num_rejected_steps: `(M,)` solver statistics.
        chunk_size: members per compiled call (after rounding to the device count); n_chunks; n_devices;
            backend: `"local"` or `"dask"`.
        n_traces: traces of the batched program during this call (local backend; `None` for dask).
        wall_time: seconds (compilation included). first_chunk_time: seconds to the end of the first chunk
            (mostly compilation). path: the HDF5 file written, if any.
    """

    scene: Scene
    keys: tuple
    grid: str
    shape: tuple
    values: dict
    grid_values: dict
    scenes: tuple
    time: np.ndarray
    states: dict
    status: tuple
    ok: np.ndarray
    n_saved: np.ndarray
    num_steps: np.ndarray
    num_rejected_steps: np.ndarray
    chunk_size: int
    n_chunks: int
    n_devices: int
    backend: str
    n_traces: int | None
    wall_time: float
    first_chunk_time: float
    path: str | None = None

    @property
    def positions(self) -> np.ndarray:
        """`(M, n_save, N, 3)` bead positions (length)."""
        return self.states["positions"]

    @property
    def orientations(self) -> np.ndarray | None:
        """`(M, n_save, N, 4)` bead quaternions of flexible fibers (`None` for rigid ones)."""
        return self.states.get("orientations")

    @property
    def n_members(self) -> int:
        return len(self.scenes)

    def grid_view(self, name: str = "positions") -> np.ndarray:
        """A per-member array reshaped to the grid: `(*shape, ...)`."""
        a = self.states[name] if name in self.states else getattr(self, name)
        a = np.asarray(a)
        return a.reshape(*self.shape, *a.shape[1:])

    def summary(self) -> str:
        """A few lines: members, grid, chunks, wall time, solver steps, and the first failed members."""
        n_failed = int((~self.ok).sum())
        keys = ", ".join(f"{k} ({len(v)} values)" for k, v in self.grid_values.items())
        lines = [
            f"jaxfiber sweep: {self.n_members} members ({self.grid} grid over {keys}), {self.n_chunks} chunks of "
            f"{self.chunk_size} on {self.n_devices} device(s), backend {self.backend}",
            f"  wall time {self.wall_time:.1f} s (first chunk {self.first_chunk_time:.1f} s), "
            f"solver steps {int(self.num_steps.sum())}",
            f"  {self.n_members - n_failed} successful, {n_failed} failed",
        ]
        for i in np.nonzero(~self.ok)[0][:5]:
            shown = ", ".join(f"{k} = {_fmt(self.values[k][i])}" for k in self.keys)
            lines.append(f"    member {i} ({shown}): {self.status[i]}")
        if self.path:
            lines.append(f"  output {self.path}")
        return "\n".join(lines)

    def save(self, path, *, force: bool = False) -> None:
        """Write the sweep to HDF5 (layout: `jaxfiber.io.write_sweep`); refuses an existing file unless `force`."""
        from ..io import write_sweep

        arrays = {
            "time": self.time,
            **self.states,
            "status": np.asarray(self.status, dtype=object),
            "ok": self.ok,
            "n_saved": self.n_saved,
            "num_steps": self.num_steps,
            "num_rejected_steps": self.num_rejected_steps,
        }
        attrs = dict(
            scene=self.scene.to_toml(),
            keys=list(self.keys),
            grid=self.grid,
            shape=list(self.shape),
            n_members=self.n_members,
            chunk_size=self.chunk_size,
            n_chunks=self.n_chunks,
            n_devices=self.n_devices,
            backend=self.backend,
            wall_time=self.wall_time,
            n_failed=int((~self.ok).sum()),
        )
        write_sweep(
            path,
            arrays,
            self.values,
            self.grid_values,
            [s.to_toml() for s in self.scenes],
            attrs,
            force=force,
        )


def _fmt(v):
    v = np.asarray(v)
    return f"{v.item():g}" if v.ndim == 0 and v.dtype.kind in "fi" else str(v.tolist())
