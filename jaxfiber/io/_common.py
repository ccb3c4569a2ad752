"""What every jaxfiber output file shares: the refusal to overwrite, the provenance stamp, attribute decoding.

`create_or_refuse` is the one place that decides whether an output file may be written: a new file in an
existing folder, or an existing one only with `force` (CLI `--force`). Trajectory, fit and sweep files are all
created through it; applications that must refuse before a long computation call `check_new_output` first, which
is the same test without opening anything.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform

import h5py
import numpy as np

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


def check_new_output(path, *, force: bool = False, resumable: bool = False) -> str:
    """Refuse an output path that cannot be written: its folder is missing, or it exists and `force` is not set.

    Args:
        path: the output file (str or path-like).
        force: allow overwriting an existing file (CLI `--force`).
        resumable: the file could also be continued; the message then names `resume` (CLI `--resume`).

    Returns:
        `path` as a string.

    Raises:
        FileNotFoundError: the folder of `path` does not exist.
        FileExistsError: `path` exists and `force` is not set.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"Cannot create {path!r}: no folder {folder!r}.")
    if os.path.exists(path) and not force:
        also = ", or resume=True (CLI: --resume) to continue it" if resumable else ""
        raise FileExistsError(
            f"Output file {path!r} already exists; pass force=True (CLI: --force) to overwrite it{also}."
        )
    return path


def open_h5(path, mode: str = "r", *, what: str = "file") -> h5py.File:
    """Open an existing HDF5 file; a missing file, or one that is not HDF5 (or is truncated), is refused with a
    message naming `path` (`what` says what it should be, e.g. `"trajectory file"`).

    Raises:
        FileNotFoundError: `path` does not exist. ValueError: `path` is not a readable HDF5 file.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"No {what} {path!r}.")
    if os.path.isdir(path):
        raise ValueError(f"{path!r} is a folder, not an HDF5 {what}.")
    try:
        return h5py.File(path, mode)
    except OSError as e:
        cause = str(e).splitlines()[0] if str(e).strip() else type(e).__name__
        raise ValueError(
            f"{path!r} is not a readable HDF5 {what} (not HDF5, or truncated: {cause}); "
            f"give a file that jaxfiber wrote."
        ) from None


def create_or_refuse(path, *, force: bool = False, resumable: bool = False) -> h5py.File:
    """A new, empty HDF5 file at `path` open for writing, stamped `created` (ISO time); refused as
    `check_new_output` refuses (missing folder; existing file without `force`)."""
    handle = h5py.File(check_new_output(path, force=force, resumable=resumable), "w")
    handle.attrs["created"] = datetime.datetime.now().isoformat(timespec="seconds")
    return handle


def stamp_provenance(f: h5py.File, dtype: str) -> None:
    """Attributes `versions` (JSON, `package_versions`) and `dtype` (of the computation, e.g. `"float64"`)."""
    f.attrs["versions"] = json.dumps(package_versions())
    f.attrs["dtype"] = dtype


def decode_attr(v):
    """An HDF5 attribute as a Python value: bytes → str, NumPy scalar → Python scalar."""
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, np.generic):
        v = v.item()
    return v


def decode_attrs(attrs, json_keys=()) -> dict:
    """All attributes of an HDF5 object, decoded (`decode_attr`); those named in `json_keys` parsed from JSON."""
    out = {}
    for k, v in attrs.items():
        v = decode_attr(v)
        if k in json_keys and isinstance(v, str):
            v = json.loads(v)
        out[k] = v
    return out
