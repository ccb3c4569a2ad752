"""HDF5 files of fits and sweeps (host side only, never under jit).

A section meant to join `_io.py` (the one module that imports h5py); kept apart while `_io.py` is being finished.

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
import json
import os

import h5py
import numpy as np

from ._io import package_versions


def _create(path, force: bool) -> h5py.File:
    path = os.fspath(path)
    if os.path.exists(path) and not force:
        raise FileExistsError(
            f"Output file {path!r} already exists; pass force=True (CLI: --force) to overwrite it."
        )
    return h5py.File(path, "w")


def _common_attrs(f: h5py.File, dtype: str):
    f.attrs["created"] = datetime.datetime.now().isoformat(timespec="seconds")
    f.attrs["versions"] = json.dumps(package_versions())
    f.attrs["dtype"] = dtype


def write_fit(result, path, *, force: bool = False) -> None:
    """Write a `FitResult` (history, fitted values, fitted scene as TOML) to `path`."""
    from ._fit import PARAMETERS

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
        f.attrs["learning_rate"] = (
            float("nan") if result.learning_rate is None else float(result.learning_rate)
        )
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


def write_sweep(
    path, arrays: dict, vary: dict, grid: dict, scenes, attrs: dict, *, force: bool = False
) -> None:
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
                out[name] = {
                    k: (obj[k].asstr()[()] if obj[k].dtype.kind == "O" else obj[k][()]) for k in obj
                }
            elif obj.dtype.kind == "O":
                out[name] = [s.decode() if isinstance(s, bytes) else s for s in obj[()]]
            else:
                out[name] = obj[()]
    return out
