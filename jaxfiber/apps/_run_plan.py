"""Planning a run: its output segments, where a resumed run starts again, and opening its output file.

A run integrates *output segments*: segment j starts at save index j·P (P = `time.segment_saves`) and covers the
next P save intervals. Every segment has P + 1 save times (the last one padded by repeating the final time), so
the integrator compiles once per scene structure. A resumed run goes back to the last segment boundary in the
file, so it integrates the same segments as an uninterrupted run and gives the same states bit for bit (on the
same machine and software).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..io import TrajectoryFile, check_new_output, trajectory_attrs
from ..scene import Scene, scene_from_toml


@dataclasses.dataclass(frozen=True)
class SegmentPlan:
    """The output segments of a run: `save_times` (time, ascending) in segments of `per` save intervals."""

    save_times: np.ndarray
    per: int

    @property
    def last(self) -> int:
        """Index of the final save time."""
        return len(self.save_times) - 1

    @property
    def n_segments(self) -> int:
        return math.ceil(self.last / self.per)

    @property
    def duration(self) -> float:
        """The final save time (time)."""
        return float(self.save_times[-1])

    def times(self, j: int) -> np.ndarray:
        """The `per + 1` save times of segment `j` (time); the last segment repeats the final time."""
        return self.save_times[np.minimum(j * self.per + np.arange(self.per + 1), self.last)]

    def n_new(self, j: int) -> int:
        """Save intervals of segment `j` that are not padding."""
        return min(self.per, self.last - j * self.per)

    def start_time(self, j: int) -> float:
        """Time at which segment `j` starts (the final time for `j = n_segments`)."""
        return float(self.save_times[min(j * self.per, self.last)])

    def end_time(self, j: int) -> float:
        """Time of the last state segment `j` saves."""
        return float(self.save_times[j * self.per + self.n_new(j)])

    def saved_time(self, n_saved: int, empty: float = float("nan")) -> float:
        """Time of the last of `n_saved` saved states (time); `empty` when none is saved."""
        return float(self.save_times[n_saved - 1]) if n_saved else empty

    def resume_point(self, n_saved: int) -> tuple[int, int]:
        """`(saved states to keep, first segment to integrate)` for a file holding `n_saved` states: all of them
        when the run is complete, else back to the last segment boundary."""
        if n_saved == self.last + 1:
            return n_saved, self.n_segments
        keep = ((n_saved - 1) // self.per) * self.per + 1 if n_saved else 0
        return keep, (keep - 1) // self.per if keep else 0


@dataclasses.dataclass(frozen=True)
class Start:
    """Where this call's run starts: segment `segment` from state `y`, with the counters of earlier runs of the
    file (`steps`, `rejected_steps`; `wall_time` in s)."""

    segment: int
    y: object
    steps: int = 0
    rejected_steps: int = 0
    wall_time: float = 0.0


def check_resumable(attrs: dict, scene: Scene, path: str, dtype) -> None:
    """Refuse to resume the file `path` (attributes `attrs`) with `scene` computed in `dtype`: a scene whose
    physics differs, a failed run, or another precision.

    Raises:
        ValueError: with what differs and what to do instead.
    """
    stored = scene_from_toml(attrs["scene"], source=attrs.get("scene_source") or None)
    diff = stored.physics_differences(scene)
    if diff:
        shown = "; ".join(f"{k}: file {stored[k]!r}, given {scene[k]!r}" for k in diff[:4])
        raise ValueError(
            f"Cannot resume {path!r}: its scene differs from the given one ({shown}). "
            "Run with the scene stored in the file, or start over with --force."
        )
    status = str(attrs.get("status", ""))
    if status.startswith("failed"):
        raise ValueError(f"Cannot resume {path!r}: that run {status}. Fix the scene and start over with --force.")
    if attrs.get("dtype") != jnp.dtype(dtype).name:
        raise ValueError(
            f"Cannot resume {path!r}: it was computed in {attrs.get('dtype')}, this session "
            f"computes in {jnp.dtype(dtype).name} (enable jax_enable_x64 for float64)."
        )


def state_at(f: TrajectoryFile, index: int, like):
    """Saved state `index` of the file as a state of the same type and dtypes as `like` (the datasets are named
    after the state's fields: `positions`, `orientations` or `center`, `orientation`)."""
    fields = {field.name: getattr(like, field.name) for field in dataclasses.fields(like)}
    return type(like)(**{name: jnp.asarray(f.row(name, index), v.dtype) for name, v in fields.items()})


def _dtype(y0):
    return jax.tree_util.tree_leaves(y0)[0].dtype


def _new_file(
    scene: Scene, path: str, plan: SegmentPlan, y0, force: bool, layout, solver: tuple[str, str]
) -> tuple[TrajectoryFile, Start]:
    attrs = trajectory_attrs(
        scene=scene.to_toml(),
        scene_name=scene.name,
        scene_source=scene.source or "",
        dtype=jnp.dtype(_dtype(y0)).name,
        model=scene["fiber.model"],
        n_beads=scene["fiber.n_beads"],
        hydrodynamics=scene["hydrodynamics.level"],
        segment_saves=plan.per,
        solver=solver[0],
        solver_choice=solver[1],
    )
    check_new_output(path, force=force, resumable=True)  # before the layout's compilation
    rows = layout()
    f = TrajectoryFile.create(path, attrs, chunk=plan.per, force=force, layout=rows, rows=plan.last + 1)
    return f, Start(0, y0)


def _reopened_file(scene: Scene, path: str, plan: SegmentPlan, y0) -> tuple[TrajectoryFile, Start]:
    f = TrajectoryFile.open(path, chunk=plan.per)
    try:
        attrs = f.attrs
        check_resumable(attrs, scene, path, _dtype(y0))
        keep, j0 = plan.resume_point(len(f))
        f.truncate(keep)
        y = state_at(f, keep - 1, y0) if keep else y0
    except BaseException:
        f.close()
        raise
    steps, rejected = int(attrs.get("steps", 0)), int(attrs.get("rejected_steps", 0))
    return f, Start(j0, y, steps, rejected, float(attrs.get("wall_time", 0.0)))


def open_output(scene: Scene, path: str, plan: SegmentPlan, y0, *, resume: bool, force: bool, layout, solver=("", "")):
    """The output file and where the run starts: a new file laid out by `layout()` (dataset → `(row shape, dtype)`;
    crash-consistent, `jaxfiber.io.TrajectoryFile`; refused if it exists, unless `force`), or with `resume` the
    existing one cut back to its last committed segment boundary (`check_resumable` first). `solver`:
    `(solver run, why it was picked)` for a new file's attributes (`integrate.IntegratorOptions.choice`).

    Returns:
        `(TrajectoryFile, Start)`.
    """
    if resume:
        return _reopened_file(scene, path, plan, y0)
    return _new_file(scene, path, plan, y0, force, layout, solver)
