"""HDF5 trajectory files (the only module that imports h5py; host side only, never under jit).

Layout (n = saved states, N = beads):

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

Every dataset is resizable along its first axis, chunked by output segment and compressed; a run
appends one segment at a time and flushes, so an interrupted run keeps what it computed. `time` is
written last in each append, so its length is the number of complete saved states.

File attributes: `scene` (resolved TOML text), `scene_name`, `scene_source`, `versions` and
`units` (JSON), `dtype`, `model`, `n_beads`, `hydrodynamics`, `segment_saves`, `status`
(`"running"`, `"successful"`, `"incomplete: …"`, `"interrupted …"` or `"failed: …"`), `wall_time`
(s, summed over resumed runs), `steps`, `accepted_steps`, `rejected_steps`, `created`; with shear also
`rotation_period` (time of the first full revolution, NaN if none), `n_periods` (whole periods saved),
`mean_intrinsic_viscosity`, `mean_n1`, `mean_n2` (averages over those periods, NaN without one).

**Fit file** (`jaxfiber fit ... -o FIT.h5`; n = iterations + 1 iterates, p = fitted parameters):

    loss (n,)               dimensionless loss at each iterate (initial point first)
    grad_norm (n,)          gradient norm with respect to the log-parameters
    parameters (n, p)       physical values at each iterate (attribute `names`, `units`)

Attributes: `parameter_names`, `fitted`, `initial`, `units` (JSON), `final_loss`, `final_rms`, `converged`,
`status`, `iterations`, `loss_kind`, `optimizer`, `learning_rate` (NaN = line search), `tolerance`, `adjoint`,
`wall_time`, `scene` (TOML of the fitted scene; empty when the fit was not given a scene), `target_source`,
`versions` (JSON), `dtype`, `created`.

**Sweep file** (`jaxfiber sweep ... -o SWEEP.h5`; M members, n saved states, N beads):

    time (n,)                                    save times, shared by every member
    positions (M, n, N, 3)                       bead positions (rigid fibers too)
    orientations (M, n, N, 4)                    [flexible] bead quaternions
    center (M, n, 3), orientation (M, n, 4)      [rigid]
    ok (M,) bool, status (M,) str, num_steps (M,), num_rejected_steps (M,)
    vary/<key> (M,) or (M, 3)                    each varied scene key's value per member (the coordinates)
    grid/<key> (n_k,) or (n_k, 3)                the values listed for each key
    scenes (M,) str                              each member's full scene as TOML

Attributes: `scene` (the base scene, TOML), `keys` (JSON list, in grid order), `grid` (`"outer"`: members in C
order over the keys, the first key slowest, so `positions` reshapes to `(*shape, n, N, 3)`; `"zip"`: member i
takes the i-th value of every key), `shape` (JSON), `n_members`, `chunk_size`, `n_chunks`, `n_devices`,
`backend` (`"local"` or `"dask"`), `wall_time`, `n_failed`, `dtype`, `versions` (JSON), `created`. Entries of a
failed member after its failure are not finite.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform

import h5py
import numpy as np

JSON_ATTRS = ("versions", "units")
_DEPENDENCIES = ("jaxfiber", "jax", "jaxlib", "equinox", "diffrax", "h5py", "numpy")


def package_versions() -> dict:
    """Versions of jaxfiber and the packages whose numerics the results depend on, plus Python's."""
    out = {}
    for name in _DEPENDENCIES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["python"] = platform.python_version()
    return out


class TrajectoryFile:
    """An open trajectory file: append segments, update attributes. Use as a context manager.

    Create with `TrajectoryFile.create(path, attrs, force=...)`, reopen with
    `TrajectoryFile.open(path)`.
    """

    def __init__(self, handle: h5py.File, chunk: int):
        self._f = handle
        self._chunk = max(int(chunk), 1)

    @classmethod
    def create(cls, path, attrs: dict, *, chunk: int, force: bool = False) -> TrajectoryFile:
        """New file at `path` with `attrs`; refuses to overwrite an existing file unless `force`."""
        path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise FileNotFoundError(f"Cannot create {path!r}: no folder {folder!r}.")
        if os.path.exists(path) and not force:
            raise FileExistsError(
                f"Output file {path!r} already exists; pass force=True (CLI: --force) to overwrite "
                "it, or resume=True (CLI: --resume) to continue it."
            )
        handle = h5py.File(path, "w")
        out = cls(handle, chunk)
        out.set_attrs(created=datetime.datetime.now().isoformat(timespec="seconds"), **attrs)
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
        return _decode_attrs(self._f.attrs)

    def set_attrs(self, **attrs):
        """Set file attributes (dicts are stored as JSON) and flush."""
        for k, v in attrs.items():
            self._f.attrs[k] = json.dumps(v) if isinstance(v, dict) else v
        self._f.flush()

    def __len__(self) -> int:
        """Number of complete saved states."""
        return int(self._f["time"].shape[0]) if "time" in self._f else 0

    def row(self, name: str, index: int) -> np.ndarray:
        return np.asarray(self._f[name][index])

    def column(self, name: str, n: int | None = None) -> np.ndarray:
        """The first `n` rows of a dataset (default: all complete saved states)."""
        return np.asarray(self._f[name][: len(self) if n is None else n])

    def dataset_names(self) -> list[str]:
        names = []
        self._f.visititems(lambda n, obj: names.append(n) if isinstance(obj, h5py.Dataset) else None)
        return names

    def truncate(self, n: int):
        """Keep only the first `n` saved states of every dataset."""
        for name in self.dataset_names():
            self._f[name].resize(min(n, self._f[name].shape[0]), axis=0)
        self._f.flush()

    def append(self, arrays: dict, units: dict | None = None):
        """Append rows (`{dataset path: (k, ...) array}`, all with the same k) to every dataset,
        then flush.

        Datasets are created on first use; `time` is written last so a crash mid-append leaves it
        the shortest.
        """
        ks = {np.shape(a)[0] for a in arrays.values()}
        if len(ks) != 1:
            raise ValueError(f"All appended arrays need the same number of rows, got {sorted(ks)}.")
        (k,) = ks
        if k == 0:
            return
        n = len(self)
        for name in sorted(arrays, key=lambda s: s == "time"):
            a = np.asarray(arrays[name])
            if name not in self._f:
                self._f.create_dataset(
                    name,
                    shape=(0, *a.shape[1:]),
                    maxshape=(None, *a.shape[1:]),
                    dtype=a.dtype,
                    chunks=(self._chunk, *a.shape[1:]),
                    compression="gzip",
                    compression_opts=4,
                    shuffle=True,
                )
                if units and name in units:
                    self._f[name].attrs["unit"] = units[name]
            ds = self._f[name]
            if ds.shape[1:] != a.shape[1:]:
                raise ValueError(f"Dataset {name!r} has rows of shape {ds.shape[1:]}, got {a.shape[1:]}.")
            ds.resize(n + k, axis=0)
            ds[n:] = a
        self._f.flush()


def _decode_attrs(attrs) -> dict:
    out = {}
    for k, v in attrs.items():
        if isinstance(v, bytes):
            v = v.decode()
        if isinstance(v, np.generic):
            v = v.item()
        if k in JSON_ATTRS and isinstance(v, str):
            v = json.loads(v)
        out[k] = v
    return out


def read_output(path) -> dict:
    """Read a trajectory file into NumPy arrays.

    Returns:
        A dict mirroring the file: `"time"`, `"positions"`, ... arrays (truncated to the complete
            saved states), `"forces"` and `"torques"` dicts of term → array, and `"attrs"` (units
            and versions decoded from JSON).
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"No output file {path!r}.")
    with h5py.File(path, "r") as f:
        n = int(f["time"].shape[0]) if "time" in f else 0
        out: dict = {"attrs": _decode_attrs(f.attrs)}

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                node = out
                *groups, last = name.split("/")
                for g in groups:
                    node = node.setdefault(g, {})
                node[last] = np.asarray(obj[:n])

        f.visititems(visit)
    out.setdefault("forces", {})
    out.setdefault("torques", {})
    return out


# Fit and sweep files


def _create(path, force: bool) -> h5py.File:
    path = os.fspath(path)
    if os.path.exists(path) and not force:
        raise FileExistsError(f"Output file {path!r} already exists; pass force=True (CLI: --force) to overwrite it.")
    return h5py.File(path, "w")


def _common_attrs(f: h5py.File, dtype: str):
    f.attrs["created"] = datetime.datetime.now().isoformat(timespec="seconds")
    f.attrs["versions"] = json.dumps(package_versions())
    f.attrs["dtype"] = dtype


def write_fit(result, path, *, force: bool = False) -> None:
    """Write a `FitResult` (history, fitted values, fitted scene as TOML) to `path`."""
    from ..apps._fit import PARAMETERS

    with _create(path, force) as f:
        _common_attrs(f, str(np.asarray(result.parameter_history).dtype))
        f.create_dataset("loss", data=np.asarray(result.loss_history, float))
        f.create_dataset("grad_norm", data=np.asarray(result.grad_norm_history, float))
        ds = f.create_dataset("parameters", data=np.asarray(result.parameter_history, float))
        ds.attrs["names"] = json.dumps(list(result.parameters))
        ds.attrs["units"] = json.dumps({p: PARAMETERS[p][0] for p in result.parameters})
        f["loss"].attrs["unit"] = "1 (dimensionless, bead radius as the length unit)"
        f["grad_norm"].attrs["unit"] = "1 (per unit log-parameter)"
        f.attrs["parameter_names"] = json.dumps(list(result.parameters))
        f.attrs["fitted"] = json.dumps(result.values)
        f.attrs["initial"] = json.dumps(result.initial_values)
        f.attrs["units"] = json.dumps({p: PARAMETERS[p][0] for p in result.parameters})
        f.attrs["final_loss"] = result.final_loss
        f.attrs["final_rms"] = result.final_rms
        f.attrs["converged"] = bool(result.converged)
        f.attrs["status"] = result.status
        f.attrs["iterations"] = int(result.iterations)
        f.attrs["loss_kind"] = result.loss
        f.attrs["optimizer"] = result.optimizer
        f.attrs["learning_rate"] = float("nan") if result.learning_rate is None else float(result.learning_rate)
        f.attrs["tolerance"] = float(result.tolerance)
        f.attrs["adjoint"] = result.adjoint
        f.attrs["wall_time"] = float(result.wall_time)
        f.attrs["scene"] = result.scene.to_toml() if result.scene is not None else ""
        f.attrs["target_source"] = result.target_source or ""


def _decode(v):
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, np.generic):
        v = v.item()
    return v


def read_fit(path) -> dict:
    """Read a fit file: `{"loss", "grad_norm", "parameters", "attrs"}` (JSON attributes decoded)."""
    with h5py.File(os.fspath(path), "r") as f:
        attrs = {k: _decode(v) for k, v in f.attrs.items()}
        for k in ("parameter_names", "fitted", "initial", "units", "versions"):
            if k in attrs:
                attrs[k] = json.loads(attrs[k])
        return {
            "loss": f["loss"][:],
            "grad_norm": f["grad_norm"][:],
            "parameters": f["parameters"][:],
            "attrs": attrs,
        }


def write_sweep(path, arrays: dict, vary: dict, grid: dict, scenes, attrs: dict, *, force: bool = False) -> None:
    """Write a sweep: member arrays (`{"time", "positions", ...}`), per-member coordinates `vary`, the listed
    values `grid`, member scene TOML texts `scenes` and file attributes (dicts/lists stored as JSON)."""
    with _create(path, force) as f:
        _common_attrs(f, str(np.asarray(arrays["positions"]).dtype))
        for name, a in arrays.items():
            a = np.asarray(a)
            if a.dtype.kind == "U" or a.dtype == object:
                f.create_dataset(name, data=np.asarray(a, dtype=object), dtype=h5py.string_dtype())
            elif a.ndim >= 3:
                f.create_dataset(
                    name,
                    data=a,
                    compression="gzip",
                    compression_opts=4,
                    shuffle=True,
                    chunks=(1, *a.shape[1:]),
                )
            else:
                f.create_dataset(name, data=a)
        for group, values in (("vary", vary), ("grid", grid)):
            g = f.create_group(group)
            for key, v in values.items():
                v = np.asarray(v)
                if v.dtype.kind in "UO":  # e.g. flow.type: HDF5 variable-length strings
                    g.create_dataset(key, data=v.astype(object), dtype=h5py.string_dtype())
                else:
                    g.create_dataset(key, data=v)
        f.create_dataset(
            "scenes",
            data=np.asarray(list(scenes), dtype=object),
            dtype=h5py.string_dtype(),
            compression="gzip",
        )
        for k, v in attrs.items():
            f.attrs[k] = json.dumps(v) if isinstance(v, dict | list | tuple) else v


def read_sweep(path) -> dict:
    """Read a sweep file into NumPy arrays: datasets, `"vary"` and `"grid"` dicts, `"scenes"` and `"attrs"`."""
    out: dict = {}
    with h5py.File(os.fspath(path), "r") as f:
        attrs = {k: _decode(v) for k, v in f.attrs.items()}
        for k in ("keys", "shape", "versions"):
            if k in attrs:
                attrs[k] = json.loads(attrs[k])
        out["attrs"] = attrs
        for name, obj in f.items():
            if isinstance(obj, h5py.Group):
                out[name] = {k: (obj[k].asstr()[()] if obj[k].dtype.kind == "O" else obj[k][()]) for k in obj}
            elif obj.dtype.kind == "O":
                out[name] = [s.decode() if isinstance(s, bytes) else s for s in obj[()]]
            else:
                out[name] = obj[()]
    return out
