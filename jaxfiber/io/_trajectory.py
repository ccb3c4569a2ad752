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

Crash consistency (`jaxfiber run`): the file is laid out in full before the first segment (`_layout.lay_out`:
every dataset at its final length, contiguous, NaN until written; built under a temporary name and renamed into
place), each segment's rows are written in place, flushed and fsynced, and only then committed in the commit
record `commit/record` (`_commit`: two checksummed slots, the newer intact one counts). A segment write changes no
HDF5 metadata, so a kill or a failed write at any instant leaves a file whose committed rows are exactly the rows
written before; `read_output`, `TrajectoryFile` and `--resume` read only those, and the record also carries the
run's changing attributes (`status`, `wall_time`, the step counters, the rheology summary). Files written without a
layout (`append` on a new `TrajectoryFile`, e.g. fit targets; files of earlier versions) grow instead: chunked by
segment, compressed, `time` written last so that its length counts the complete saved states.

Dimension scales (HDF5, as netCDF-4 reads them): `time` is the scale of every dataset's first axis, so
`xarray.open_dataset(path, engine="h5netcdf")` gives `time` as a coordinate (`group="forces"` or `"torques"`
for the per-term datasets). The other axes are attached to fixed-size label scales: `bead` (0 … N − 1),
`xyz` (`"x"`, `"y"`, `"z"`: vector components), `quaternion` (`"w"`, `"x"`, `"y"`, `"z"`), and `row`, `col`
(`"x"`, `"y"`, `"z"`: the two indices of a 3 × 3 tensor). The label scales are not trajectory data:
`read_output`, `TrajectoryFile.dataset_names` and the `units` attribute leave them out.

File attributes (those that change during a run from the commit record, merged in by `read_output` and
`TrajectoryFile.attrs`, with `committed_rows`): `scene` (resolved TOML text), `scene_name`, `scene_source`,
`versions` and `units` (JSON), `dtype`, `model`, `n_beads`, `hydrodynamics`, `segment_saves`, `status`
(`"running"`, `"successful"`, `"incomplete: …"`, `"interrupted …"` or `"failed: …"`), `wall_time`
(s, summed over resumed runs), `steps`, `accepted_steps`, `rejected_steps`, `created`; with shear also
`rotation_period` (time of the first full revolution, NaN if none), `n_periods` (whole periods saved),
`mean_intrinsic_viscosity`, `mean_n1`, `mean_n2` (averages over those periods, NaN without one; 1), and where
measured `effective_aspect_ratio` (1), `orbit_constant` (1), `orbit_class` and `max_angle_step` (rad: the
largest angle change between saves; above 0.5 the flip is coarsely sampled and the averages may be off by more
than 1e-4).
"""

from __future__ import annotations

import json
import os
import re

import h5py
import numpy as np
from h5py import h5f, h5p

from ._commit import RECORD, encode_slot, latest
from ._common import check_new_output, create_or_refuse, decode_attrs, open_h5
from ._faults import checkpoint
from ._layout import (
    DIMENSIONS as DIMENSIONS,
    JSON_ATTRS,
    SUMMARY_ATTRS,
    UNITS as UNITS,
    dress,
    lay_out,
    trajectory_attrs as trajectory_attrs,
    unit_of,
)


class WriteError(OSError):
    """A trajectory file could not be written (disk full, I/O error, ...); the message names the file and the
    cause. What was committed before it stays readable."""


def _cause(e: BaseException) -> str:
    """The cause of an OS or HDF5 error in a few words (HDF5's `error message = '…'` when it gives one)."""
    text = str(e)
    match = re.search(r"error message = '([^']*)'", text)
    if match:
        return match.group(1)
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    return text.splitlines()[0] if text.strip() else type(e).__name__


def _is_label_scale(name: str, obj) -> bool:
    return name != "time" and isinstance(obj, h5py.Dataset) and obj.is_scale


def _is_trajectory(name: str, obj) -> bool:
    return isinstance(obj, h5py.Dataset) and name != RECORD and not _is_label_scale(name, obj)


def _committed(f: h5py.File) -> tuple[int, dict | None, int]:
    """`(committed rows, record state or None, slot of that state)` of an open file; files without a commit record
    (written before it existed, or by `append` without a layout) commit what `time` holds."""
    if RECORD in f:
        found = latest(f[RECORD][()])
        if found is None:
            return 0, {"status": "unknown: the commit record is unreadable", "seq": -1}, 1
        slot, state = found
        return int(state.get("committed_rows", 0)), state, slot
    return (int(f["time"].shape[0]) if "time" in f else 0), None, 0


def _merged_attrs(f: h5py.File) -> dict:
    attrs = decode_attrs(f.attrs, JSON_ATTRS)
    n, state, _ = _committed(f)
    if state is not None:
        attrs.update({k: v for k, v in state.items() if k != "seq"})
        attrs["committed_rows"] = n
    return attrs


def _laid_out_image(attrs: dict, layout: dict, rows: int) -> bytes:
    """The bytes of a laid-out trajectory file (`_layout.lay_out`), built in memory: writing them is then a plain
    write whose failure (a full disk, a size limit) is an ordinary `OSError`, never an HDF5 error half-way."""
    with h5py.File(f"jaxfiber-layout-{os.getpid()}.h5", "w", driver="core", backing_store=False) as f:
        lay_out(f, attrs, layout, rows)
        f.flush()
        return f.id.get_file_image()


def _remove_stale_partials(folder: str, base: str) -> None:
    """Remove what killed runs left of laying out `base` (`.base.partial-<pid>`, that process gone)."""
    prefix = f".{base}.partial-"
    for name in os.listdir(folder):
        pid = name[len(prefix) :]
        if not (name.startswith(prefix) and pid.isdigit()):
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            os.remove(os.path.join(folder, name))
        except OSError:
            pass


class TrajectoryFile:
    """An open trajectory file: append segments, update attributes. Use as a context manager.

    Create with `TrajectoryFile.create(path, attrs, chunk=..., layout=..., rows=...)`, reopen with
    `TrajectoryFile.open(path, chunk=...)`.

    With a `layout` (what `jaxfiber run` does) the file is crash-consistent: it is built in full under a temporary
    name and renamed into place, every dataset holds `rows` rows from the start (contiguous, NaN until written),
    and each `append` writes its rows, flushes and fsyncs them, then commits them in the commit record
    (`jaxfiber.io._commit`), so a kill or a failed write at any instant leaves the rows of the last commit. Without
    a layout, datasets are created on the first `append` and grow (chunks of `chunk` rows, compressed): for files
    written in one go, such as fit targets.
    """

    def __init__(self, handle: h5py.File, chunk: int):
        self._f = handle
        self._chunk = max(int(chunk), 1)
        self.path = os.fspath(handle.filename)
        self._n, self._state, self._slot = _committed(handle)

    @classmethod
    def create(
        cls, path, attrs: dict, *, chunk: int, force: bool = False, layout: dict | None = None, rows: int = 0
    ) -> TrajectoryFile:
        """New file at `path` with `attrs`; refuses to overwrite an existing file unless `force`
        (`check_new_output`).

        Args:
            layout: dataset path → `(row shape, dtype)` of every dataset the run appends to (`time` included); with
                it the file is crash-consistent (see the class) and holds `rows` rows.
            rows: the number of rows of a laid-out file (the run's saved states).

        Raises:
            WriteError: the file could not be written (e.g. the disk is full); nothing is left at `path`.
        """
        if layout is None:
            out = cls(create_or_refuse(path, force=force, resumable=True), chunk)
            out.set_attrs(**attrs)
            return out
        path = check_new_output(path, force=force, resumable=True)
        folder, base = os.path.split(os.path.abspath(path))
        _remove_stale_partials(folder, base)
        partial = os.path.join(folder, f".{base}.partial-{os.getpid()}")
        try:
            image = _laid_out_image(attrs, layout, int(rows))
            fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            try:
                with memoryview(image) as view:
                    written = 0
                    while written < len(view):
                        written += os.write(fd, view[written:])
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(partial, path)  # atomic: `path` is the old file or the complete new one
        except OSError as e:
            if os.path.exists(partial):
                os.remove(partial)
            raise WriteError(f"could not create {path!r}: {_cause(e)}") from None
        return cls.open(path, chunk=chunk)

    @classmethod
    def open(cls, path, *, chunk: int) -> TrajectoryFile:
        """Reopen an existing file for appending (resume)."""
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FileNotFoundError(f"Cannot resume: output file {path!r} does not exist (run without --resume).")
        handle = open_h5(path, "r+", what="trajectory file")
        if RECORD not in handle:
            return cls(handle, chunk)
        handle.close()  # a laid-out file: reopen without HDF5's sieve buffer, so every write reaches the OS at once
        fapl = h5p.create(h5p.FILE_ACCESS)
        fapl.set_sieve_buf_size(0)
        fapl.set_fclose_degree(h5f.CLOSE_STRONG)
        return cls(h5py.File(h5f.open(os.fsencode(path), h5f.ACC_RDWR, fapl=fapl)), chunk)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Flush and close. A laid-out file has flushed every commit already, so a failing flush here (the disk
        that failed a write) loses nothing and is not raised."""
        if not self._f.id.valid:
            return
        try:
            self._f.flush()
        except (OSError, RuntimeError):
            if not self.committed:
                raise
        finally:
            self._f.close()

    @property
    def committed(self) -> bool:
        """Whether this file has a commit record (a laid-out, crash-consistent file)."""
        return self._state is not None

    @property
    def capacity(self) -> int | None:
        """Rows a laid-out file can hold (None: it grows)."""
        return int(self._f["time"].shape[0]) if self.committed and "time" in self._f else None

    @property
    def attrs(self) -> dict:
        """The file attributes, with the state of the last commit (`status`, `wall_time`, ..., `committed_rows`)."""
        return _merged_attrs(self._f)

    def _guard(self, label: str, write):
        """Run one write step (`checkpoint` first); any OS or HDF5 error becomes a `WriteError` naming the file."""
        try:
            checkpoint(self.path, label)
            return write()
        except WriteError:
            raise
        except (OSError, RuntimeError) as e:
            raise WriteError(f"could not write {self.path!r}: {_cause(e)}") from None

    def set_attrs(self, **attrs):
        """Set file attributes (dicts are stored as JSON) and flush; in a file with a commit record they are
        committed in it instead (one commit)."""
        if self.committed:
            self._commit(attrs)
            return
        for k, v in attrs.items():
            self._f.attrs[k] = json.dumps(v) if isinstance(v, dict) else v
        self._f.flush()

    def _commit(self, changes: dict) -> None:
        state = {**self._state, **changes, "seq": self._state["seq"] + 1}
        slot = 1 - self._slot
        record = self._f[RECORD]
        self._guard("commit", lambda: record.write_direct(encode_slot(state)[None], dest_sel=np.s_[slot : slot + 1]))
        self._guard("commit flush", self._f.flush)
        self._state, self._slot = state, slot
        self._n = int(state.get("committed_rows", self._n))

    def finish(self, *, status: str, wall_time: float, steps: int, rejected_steps: int, rheology: dict | None):
        """The closing attributes of a run: `status`, `wall_time` (s), the step counters, `units` of every
        dataset and, with a shear flow, the rheology summary (`rotation_period`, `n_periods`, `mean_*`, ...)."""
        attrs = {}
        if rheology is not None:
            attrs.update(rotation_period=rheology["period"], n_periods=rheology["n_periods"])
            attrs.update({k: rheology[k] for k in rheology if k.startswith("mean_") or k in SUMMARY_ATTRS})
        attrs.update(
            status=status,
            wall_time=wall_time,
            steps=steps,
            rejected_steps=rejected_steps,
            accepted_steps=steps - rejected_steps,
        )
        if not self.committed:
            attrs["units"] = {name: unit_of(name) for name in self.dataset_names()}
        self.set_attrs(**attrs)

    def __contains__(self, name: str) -> bool:
        """Whether the file has the dataset `name` (e.g. `"angle"`, `"forces/bend"`)."""
        return name in self._f

    def __len__(self) -> int:
        """Number of committed saved states."""
        if self.committed:
            return self._n
        return int(self._f["time"].shape[0]) if "time" in self._f else 0

    def row(self, name: str, index: int) -> np.ndarray:
        """Committed row `index` of a dataset."""
        if not 0 <= index < len(self):
            raise IndexError(f"{self.path!r} has {len(self)} committed rows, not a row {index}.")
        return np.asarray(self._f[name][index])

    def column(self, name: str, n: int | None = None) -> np.ndarray:
        """The first `n` rows of a dataset (default: all committed saved states)."""
        return np.asarray(self._f[name][: len(self) if n is None else min(n, len(self))])

    def dataset_names(self) -> list[str]:
        """Paths of the trajectory datasets (`time` included; the label scales and the commit record left out)."""
        names = []
        self._f.visititems(lambda n, obj: names.append(n) if _is_trajectory(n, obj) else None)
        return names

    def truncate(self, n: int):
        """Keep only the first `n` saved states (a laid-out file commits `n` rows; the later ones are overwritten
        by the next `append`)."""
        if self.committed:
            self._commit({"committed_rows": min(int(n), len(self))})
            return
        for name in self.dataset_names():
            self._f[name].resize(min(n, self._f[name].shape[0]), axis=0)
        self._f.flush()

    def append(self, arrays: dict, units: dict | None = None, **state):
        """Append rows (`{dataset path: (k, ...) array}`, all with the same k) to every dataset, flush, and commit
        them together with `state` (e.g. `steps=...`, `wall_time=...`).

        A laid-out file takes exactly its layout's datasets, writes the rows in place, flushes and fsyncs them,
        then commits (`committed_rows` + k and `state`, one commit record write). Otherwise datasets are created
        on first use, with the unit `units[name]` (default: `UNITS`) and their dimension scales, and `time` is
        written last.

        Raises:
            WriteError: a write failed (the commit before it stays). ValueError: rows of the wrong shape or count.
        """
        ks = {np.shape(a)[0] for a in arrays.values()}
        if len(ks) != 1:
            raise ValueError(f"All appended arrays need the same number of rows, got {sorted(ks)}.")
        (k,) = ks
        if k == 0:
            if state:
                self.set_attrs(**state)
            return
        if not self.committed:
            self._grow(arrays, units, k)
            if state:
                self.set_attrs(**state)
            return
        n = len(self)
        expected = set(self.dataset_names())
        if set(arrays) != expected:
            raise ValueError(f"{self.path!r} is laid out for the datasets {sorted(expected)}, got {sorted(arrays)}.")
        if n + k > self.capacity:
            raise ValueError(f"{self.path!r} holds {self.capacity} rows; {n} are committed, {k} more do not fit.")
        for name in sorted(arrays, key=lambda s: s == "time"):
            a = np.asarray(arrays[name])
            ds = self._f[name]
            if ds.shape[1:] != a.shape[1:]:
                raise ValueError(f"Dataset {name!r} has rows of shape {ds.shape[1:]}, got {a.shape[1:]}.")
            self._guard(
                f"data {name}",
                lambda ds=ds, a=a: ds.write_direct(np.ascontiguousarray(a, ds.dtype), dest_sel=np.s_[n : n + k]),
            )
        self._guard("flush", self._f.flush)
        self._guard("fsync", lambda: os.fsync(self._f.id.get_vfd_handle()))
        self._commit({"committed_rows": n + k, **state})

    def _grow(self, arrays: dict, units: dict | None, k: int) -> None:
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
        dress(self._f, ds, name, unit)


def read_output(path) -> dict:
    """Read a trajectory file into NumPy arrays: its committed rows only.

    Returns:
        A dict mirroring the file: `"time"`, `"positions"`, ... arrays (the committed saved states: a file cut
            short by a kill or a failed write gives the rows of its last commit), `"forces"` and `"torques"` dicts
            of term → array, and `"attrs"` (units and versions decoded from JSON, the run state of the last commit
            and `committed_rows`). The label dimension scales (`bead`, `xyz`, ...) are left out.

    Raises:
        FileNotFoundError: no file at `path`. ValueError: `path` is not a readable HDF5 file.
    """
    if not os.path.exists(os.fspath(path)):
        raise FileNotFoundError(f"No output file {os.fspath(path)!r}.")
    with open_h5(path, what="trajectory file") as f:
        n, _, _ = _committed(f)
        out: dict = {"attrs": _merged_attrs(f)}

        def visit(name, obj):
            if _is_trajectory(name, obj):
                node = out
                *groups, last = name.split("/")
                for g in groups:
                    node = node.setdefault(g, {})
                node[last] = np.asarray(obj[:n])

        f.visititems(visit)
    out.setdefault("forces", {})
    out.setdefault("torques", {})
    return out
