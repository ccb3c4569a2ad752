"""HDF5 trajectory files (the only module that imports h5py; host side only, never under jit).

Layout (n = saved states, N = beads):

    time (n,)   positions (n, N, 3)   orientations (n, N, 4)
    velocities, angular_velocities (n, N, 3)                                    [flexible]
    center (n, 3), orientation (n, 4), velocity, angular_velocity (n, 3),
        stresslet (n, 3, 3)                                                     [rigid]
    forces/<term>, torques/<term> (n, N, 3): per energy term (stretch, bend, twist,
        excluded_volume, body_force) and non_slip (the constraint forces)
    hydrodynamic_forces, hydrodynamic_torques (n, N, 3), stresslets (n, N, 3, 3)

Every dataset is resizable along its first axis, chunked by output segment and compressed; a run
appends one segment at a time and flushes, so an interrupted run keeps what it computed. `time` is
written last in each append, so its length is the number of complete saved states.

File attributes: `scene` (resolved TOML text), `scene_name`, `scene_source`, `versions` and
`units` (JSON), `dtype`, `model`, `n_beads`, `hydrodynamics`, `segment_saves`, `status`
(`"running"`, `"successful"`, `"incomplete: …"`, `"interrupted …"` or `"failed: …"`), `wall_time`
(s, summed over resumed runs), `steps`, `accepted_steps`, `rejected_steps`, `created`.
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
            raise FileNotFoundError(
                f"Cannot resume: output file {path!r} does not exist (run without --resume)."
            )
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

    def dataset_names(self) -> list[str]:
        names = []
        self._f.visititems(
            lambda n, obj: names.append(n) if isinstance(obj, h5py.Dataset) else None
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
                raise ValueError(
                    f"Dataset {name!r} has rows of shape {ds.shape[1:]}, got {a.shape[1:]}."
                )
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
