"""Trajectory files (`jaxfiber run`): the layout, and `TrajectoryFile`, which appends one output segment at a time.

Layout (n = saved states, N = beads; units in each dataset's `unit` attribute and the file's `units`):

    time (n,)   positions (n, N, 3)   orientations (n, N, 4)
    velocities, angular_velocities (n, N, 3)                                    [flexible]
    center (n, 3), orientation (n, 4), velocity, angular_velocity (n, 3),
        stresslet (n, 3, 3)                                                     [rigid]
    forces/<term>, torques/<term> (n, N, 3): per energy term (stretch, bend, twist,
        excluded_volume, body_force) and non_slip (the constraint forces)
    hydrodynamic_forces, hydrodynamic_torques (n, N, 3), stresslets (n, N, 3, 3)
    particle_stresslet (n, 3, 3): S_p = Σ_i [S_i + sym0((x_i − x_c) F_i)] (force·length)
    angle (n,): in-plane angle of x_N − x_1 from the flow axis, unwrapped (rad)
    intrinsic_viscosity, n1, n2 (n,): [η], [N1], [N2] per bead volume (only with L_xy ≠ 0)

Units are those of the scene (any consistent set of length, time and force): positions in length,
velocities in length/time, angular velocities in rad/time, forces in force, torques and stresslets in
force·length, quaternions (w, x, y, z; body → lab) and the intrinsic quantities dimensionless (their definitions:
docs/physics.md §4).

Every dataset is resizable along its first axis, chunked by output segment and compressed; a run
appends one segment at a time and flushes, so an interrupted run keeps what it computed. `time` is
written last in each append, so its length is the number of complete saved states.

Dimension scales (HDF5, as netCDF-4 reads them): `time` is the scale of every dataset's first axis, so
`xarray.open_dataset(path, engine="h5netcdf")` gives `time` as a coordinate (`group="forces"` or `"torques"`
for the per-term datasets). The other axes are attached to fixed-size label scales: `bead` (0 … N − 1),
`xyz` (`"x"`, `"y"`, `"z"`: vector components), `quaternion` (`"w"`, `"x"`, `"y"`, `"z"`), and `row`, `col`
(`"x"`, `"y"`, `"z"`: the two indices of a 3 × 3 tensor). The label scales are not trajectory data:
`read_output`, `TrajectoryFile.dataset_names` and the `units` attribute leave them out.

File attributes: `scene` (resolved TOML text), `scene_name`, `scene_source`, `versions` and
`units` (JSON), `dtype`, `model`, `n_beads`, `hydrodynamics`, `segment_saves`, `status`
(`"running"`, `"successful"`, `"incomplete: …"`, `"interrupted …"` or `"failed: …"`), `wall_time`
(s, summed over resumed runs), `steps`, `accepted_steps`, `rejected_steps`, `created`; with shear also
`rotation_period` (time of the first full revolution, NaN if none), `n_periods` (whole periods saved),
`mean_intrinsic_viscosity`, `mean_n1`, `mean_n2` (averages over those periods, NaN without one; 1), and where
measured `effective_aspect_ratio` (1), `orbit_constant` (1) and `orbit_class`.
"""

from __future__ import annotations

import json
import os

import h5py
import numpy as np

from ._common import create_or_refuse, decode_attrs, package_versions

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
_SUMMARY_ATTRS = ("effective_aspect_ratio", "orbit_constant", "orbit_class")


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
) -> dict:
    """The attributes of a new trajectory file: the given scene description (`scene` the resolved TOML text,
    `dtype` e.g. `"float64"`, `model` `"flexible"` or `"rigid"`, `segment_saves` saves per output segment), the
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
        status="running",
        wall_time=0.0,
        steps=0,
        accepted_steps=0,
        rejected_steps=0,
    )


def _is_label_scale(name: str, obj) -> bool:
    return name != "time" and isinstance(obj, h5py.Dataset) and obj.is_scale


class TrajectoryFile:
    """An open trajectory file: append segments, update attributes. Use as a context manager.

    Create with `TrajectoryFile.create(path, attrs, chunk=..., force=...)`, reopen with
    `TrajectoryFile.open(path, chunk=...)`; `chunk` is the number of saved states per HDF5 chunk (one output
    segment).
    """

    def __init__(self, handle: h5py.File, chunk: int):
        self._f = handle
        self._chunk = max(int(chunk), 1)

    @classmethod
    def create(cls, path, attrs: dict, *, chunk: int, force: bool = False) -> TrajectoryFile:
        """New file at `path` with `attrs`; refuses to overwrite an existing file unless `force`
        (`create_or_refuse`)."""
        out = cls(create_or_refuse(path, force=force, resumable=True), chunk)
        out.set_attrs(**attrs)
        return out

    @classmethod
    def open(cls, path, *, chunk: int) -> TrajectoryFile:
        """Reopen an existing file for appending (resume)."""
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FileNotFoundError(f"Cannot resume: output file {path!r} does not exist (run without --resume).")
        return cls(h5py.File(path, "r+"), chunk)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self._f.id.valid:
            self._f.flush()
            self._f.close()

    @property
    def attrs(self) -> dict:
        return decode_attrs(self._f.attrs, JSON_ATTRS)

    def set_attrs(self, **attrs):
        """Set file attributes (dicts are stored as JSON) and flush."""
        for k, v in attrs.items():
            self._f.attrs[k] = json.dumps(v) if isinstance(v, dict) else v
        self._f.flush()

    def finish(self, *, status: str, wall_time: float, steps: int, rejected_steps: int, rheology: dict | None):
        """The closing attributes of a run: `status`, `wall_time` (s), the step counters, `units` of every
        dataset and, with a shear flow, the rheology summary (`rotation_period`, `n_periods`, `mean_*`, ...)."""
        if rheology is not None:
            self.set_attrs(
                rotation_period=rheology["period"],
                n_periods=rheology["n_periods"],
                **{k: rheology[k] for k in rheology if k.startswith("mean_") or k in _SUMMARY_ATTRS},
            )
        self.set_attrs(
            status=status,
            wall_time=wall_time,
            steps=steps,
            rejected_steps=rejected_steps,
            accepted_steps=steps - rejected_steps,
            units={name: unit_of(name) for name in self.dataset_names()},
        )

    def __contains__(self, name: str) -> bool:
        """Whether the file has the dataset `name` (e.g. `"angle"`, `"forces/bend"`)."""
        return name in self._f

    def __len__(self) -> int:
        """Number of complete saved states."""
        return int(self._f["time"].shape[0]) if "time" in self._f else 0

    def row(self, name: str, index: int) -> np.ndarray:
        return np.asarray(self._f[name][index])

    def column(self, name: str, n: int | None = None) -> np.ndarray:
        """The first `n` rows of a dataset (default: all complete saved states)."""
        return np.asarray(self._f[name][: len(self) if n is None else n])

    def dataset_names(self) -> list[str]:
        """Paths of the trajectory datasets (`time` included, the label scales left out)."""
        names = []
        self._f.visititems(
            lambda n, obj: names.append(n) if isinstance(obj, h5py.Dataset) and not _is_label_scale(n, obj) else None
        )
        return names

    def truncate(self, n: int):
        """Keep only the first `n` saved states of every dataset."""
        for name in self.dataset_names():
            self._f[name].resize(min(n, self._f[name].shape[0]), axis=0)
        self._f.flush()

    def append(self, arrays: dict, units: dict | None = None):
        """Append rows (`{dataset path: (k, ...) array}`, all with the same k) to every dataset,
        then flush.

        Datasets are created on first use, with the unit `units[name]` (default: `UNITS`) and their
        dimension scales; `time` is written last so a crash mid-append leaves it the shortest.
        """
        ks = {np.shape(a)[0] for a in arrays.values()}
        if len(ks) != 1:
            raise ValueError(f"All appended arrays need the same number of rows, got {sorted(ks)}.")
        (k,) = ks
        if k == 0:
            return
        n = len(self)
        order = sorted(arrays, key=lambda s: s != "time")  # create `time` (the first axis' scale) first ...
        for name in order:
            if name not in self._f:
                self._create(name, np.asarray(arrays[name]), (units or {}).get(name))
        for name in order[1:] + order[:1]:  # ... and write it last
            a = np.asarray(arrays[name])
            ds = self._f[name]
            if ds.shape[1:] != a.shape[1:]:
                raise ValueError(f"Dataset {name!r} has rows of shape {ds.shape[1:]}, got {a.shape[1:]}.")
            ds.resize(n + k, axis=0)
            ds[n:] = a
        self._f.flush()

    def _create(self, name: str, a: np.ndarray, unit: str | None):
        ds = self._f.create_dataset(
            name,
            shape=(0, *a.shape[1:]),
            maxshape=(None, *a.shape[1:]),
            dtype=a.dtype,
            chunks=(self._chunk, *a.shape[1:]),
            compression="gzip",
            compression_opts=4,
            shuffle=True,
        )
        root = name.split("/")[0]
        unit = unit if unit is not None else UNITS.get(root)
        if unit is not None:
            ds.attrs["unit"] = unit
        if name == "time":
            ds.make_scale("time")
        self._attach_scales(ds, DIMENSIONS.get(root, ("time",)))

    def _attach_scales(self, ds, dims):
        if ds.name == "/time":  # the scale itself
            return
        for axis, dim in enumerate(dims[: ds.ndim]):
            scale = self._scale(dim, ds.shape[axis])
            if scale is not None:
                ds.dims[axis].attach_scale(scale)

    def _scale(self, dim: str, size: int):
        """The dimension scale `dim` (created on first use), or None if it exists with another size."""
        if dim == "time":
            return self._f["time"] if "time" in self._f else None
        if dim not in self._f:
            labels = _LABELS.get(dim)
            if labels is None:
                scale = self._f.create_dataset(dim, data=np.arange(size))
            else:
                scale = self._f.create_dataset(dim, data=np.asarray(labels, dtype=object), dtype=h5py.string_dtype())
            scale.attrs["unit"] = _LABEL_UNITS.get(dim, "component")
            scale.make_scale(dim)
        scale = self._f[dim]
        return scale if scale.shape == (size,) and scale.is_scale else None


def read_output(path) -> dict:
    """Read a trajectory file into NumPy arrays.

    Returns:
        A dict mirroring the file: `"time"`, `"positions"`, ... arrays (truncated to the complete
            saved states), `"forces"` and `"torques"` dicts of term → array, and `"attrs"` (units
            and versions decoded from JSON). The label dimension scales (`bead`, `xyz`, ...) are left out.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"No output file {path!r}.")
    with h5py.File(path, "r") as f:
        n = int(f["time"].shape[0]) if "time" in f else 0
        out: dict = {"attrs": decode_attrs(f.attrs, JSON_ATTRS)}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not _is_label_scale(name, obj):
                node = out
                *groups, last = name.split("/")
                for g in groups:
                    node = node.setdefault(g, {})
                node[last] = np.asarray(obj[:n])

        f.visititems(visit)
    out.setdefault("forces", {})
    out.setdefault("torques", {})
    return out
