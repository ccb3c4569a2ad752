"""The layout of trajectory files: dataset units and dimensions, the file attributes, and laying a file out.

`lay_out` writes a crash-consistent file in full before a run's first segment (see `jaxfiber.io._commit`): every
dataset at its final size, contiguous, allocated at once and filled with NaN, its `unit` and dimension scales, the
attributes, and the first commit record (0 rows).
"""

from __future__ import annotations

import datetime
import json

import h5py
import numpy as np
from h5py import h5d, h5p

from ._commit import RECORD, SLOT_BYTES, encode_slot
from ._common import package_versions

JSON_ATTRS = ("versions", "units")

UNITS = {
    "time": "time",
    "positions": "length",
    "center": "length",
    "orientations": "1 (unit quaternion w, x, y, z; body → lab)",
    "orientation": "1 (unit quaternion w, x, y, z; body → lab)",
    "velocities": "length/time",
    "velocity": "length/time",
    "angular_velocities": "rad/time",
    "angular_velocity": "rad/time",
    "forces": "force",
    "torques": "force·length",
    "hydrodynamic_forces": "force",
    "hydrodynamic_torques": "force·length",
    "stresslets": "force·length",
    "stresslet": "force·length",
    "particle_stresslet": "force·length",
    "intrinsic_viscosity": "1 ([η] = S_xy/(η γ̇ V_p), V_p = N·4/3·π a³)",
    "n1": "1 ([N1] = (S_xx − S_yy)/(η γ̇ V_p))",
    "n2": "1 ([N2] = (S_yy − S_zz)/(η γ̇ V_p))",
    "angle": "rad (in-plane angle of x_N − x_1 from the flow axis, unwrapped)",
}
"""Unit of each dataset (`forces/<term>` and `torques/<term>` under their group's name)."""

_BEAD_VECTOR = ("time", "bead", "xyz")
DIMENSIONS = {
    "time": ("time",),
    "positions": _BEAD_VECTOR,
    "orientations": ("time", "bead", "quaternion"),
    "velocities": _BEAD_VECTOR,
    "angular_velocities": _BEAD_VECTOR,
    "forces": _BEAD_VECTOR,
    "torques": _BEAD_VECTOR,
    "hydrodynamic_forces": _BEAD_VECTOR,
    "hydrodynamic_torques": _BEAD_VECTOR,
    "stresslets": ("time", "bead", "row", "col"),
    "center": ("time", "xyz"),
    "orientation": ("time", "quaternion"),
    "velocity": ("time", "xyz"),
    "angular_velocity": ("time", "xyz"),
    "stresslet": ("time", "row", "col"),
    "particle_stresslet": ("time", "row", "col"),
    "angle": ("time",),
    "intrinsic_viscosity": ("time",),
    "n1": ("time",),
    "n2": ("time",),
}
"""Dimension names of each dataset's axes (keyed like `UNITS`); the first is always `time`."""

_LABELS = {"xyz": ("x", "y", "z"), "quaternion": ("w", "x", "y", "z"), "row": ("x", "y", "z"), "col": ("x", "y", "z")}
_LABEL_UNITS = {"bead": "1 (bead index, from 0)", "xyz": "component", "quaternion": "component"}
SUMMARY_ATTRS = ("effective_aspect_ratio", "orbit_constant", "orbit_class", "max_angle_step")


def unit_of(name: str) -> str:
    """Unit of a trajectory dataset (`"positions"`, `"forces/bend"`, …)."""
    return UNITS[name.split("/")[0]]


def trajectory_attrs(
    *,
    scene: str,
    scene_name: str,
    scene_source: str,
    dtype: str,
    model: str,
    n_beads: int,
    hydrodynamics: str,
    segment_saves: int,
    solver: str = "",
    solver_choice: str = "",
) -> dict:
    """The attributes of a new trajectory file: the given scene description (`scene` the resolved TOML text,
    `dtype` e.g. `"float64"`, `model` `"flexible"` or `"rigid"`, `segment_saves` saves per output segment, `solver`
    the solver run and `solver_choice` why `"auto"` picked it), the
    package versions, status `"running"` and zero counters (`wall_time` in s)."""
    return dict(
        scene=scene,
        scene_name=scene_name,
        scene_source=scene_source,
        versions=package_versions(),
        units={},
        dtype=dtype,
        model=model,
        n_beads=n_beads,
        hydrodynamics=hydrodynamics,
        segment_saves=segment_saves,
        solver=solver,
        solver_choice=solver_choice,
        status="running",
        wall_time=0.0,
        steps=0,
        accepted_steps=0,
        rejected_steps=0,
    )


RUN_STATE = ("status", "wall_time", "steps", "accepted_steps", "rejected_steps")
"""Attributes that change while a run goes on: in a file with a commit record they live in the record."""


def lay_out(f: h5py.File, attrs: dict, layout: dict, rows: int) -> None:
    """Write a laid-out trajectory file: attributes, every dataset at its full size (contiguous, allocated and
    filled with NaN now), the dimension scales and the first commit (0 rows, the run-state attributes)."""
    attrs = dict(attrs)
    state = {k: attrs.pop(k) for k in RUN_STATE if k in attrs}
    attrs["units"] = {name: unit_of(name) for name in layout}
    attrs["created"] = datetime.datetime.now().isoformat(timespec="seconds")
    for k, v in attrs.items():
        f.attrs[k] = json.dumps(v) if isinstance(v, dict) else v
    for name in sorted(layout, key=lambda s: s != "time"):  # `time` first: the scale of every first axis
        shape, dtype = layout[name]
        dtype = np.dtype(dtype)
        fill = np.nan if dtype.kind in "fc" else 0
        dress(f, _allocated(f, name, (rows, *shape), dtype, fill), name, None)
    record = _allocated(f, RECORD, (2, SLOT_BYTES), np.dtype(np.uint8), 0)
    record[0] = encode_slot({**state, "committed_rows": 0, "seq": 0})
    record.attrs["about"] = (
        "commit record (jaxfiber.io._commit): rows beyond committed_rows are not part of the run; "
        "status, wall_time and the step counters live here"
    )


def _allocated(f: h5py.File, name: str, shape, dtype, fill):
    """A contiguous dataset whose storage is allocated and filled now (so that writing it later touches only its
    bytes: no HDF5 metadata, no new disk blocks)."""
    plist = h5p.create(h5p.DATASET_CREATE)
    plist.set_alloc_time(h5d.ALLOC_TIME_EARLY)
    return f.create_dataset(name, shape=shape, dtype=dtype, fillvalue=fill, fill_time="alloc", dcpl=plist)


def dress(f: h5py.File, ds, name: str, unit: str | None) -> None:
    """A new dataset's `unit` attribute and dimension scales."""
    root = name.split("/")[0]
    unit = unit if unit is not None else UNITS.get(root)
    if unit is not None:
        ds.attrs["unit"] = unit
    if name == "time":
        ds.make_scale("time")
        return
    for axis, dim in enumerate(DIMENSIONS.get(root, ("time",))[: ds.ndim]):
        scale = _scale(f, dim, ds.shape[axis])
        if scale is not None:
            ds.dims[axis].attach_scale(scale)


def _scale(f: h5py.File, dim: str, size: int):
    """The dimension scale `dim` (created on first use), or None if it exists with another size."""
    if dim == "time":
        return f["time"] if "time" in f else None
    if dim not in f:
        labels = _LABELS.get(dim)
        if labels is None:
            scale = f.create_dataset(dim, data=np.arange(size))
        else:
            scale = f.create_dataset(dim, data=np.asarray(labels, dtype=object), dtype=h5py.string_dtype())
        scale.attrs["unit"] = _LABEL_UNITS.get(dim, "component")
        scale.make_scale(dim)
    scale = f[dim]
    return scale if scale.shape == (size,) and scale.is_scale else None
