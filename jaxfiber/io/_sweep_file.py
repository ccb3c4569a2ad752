"""Sweep files (`jaxfiber sweep ... -o SWEEP.h5`), written once at the end of a sweep.

Layout (M members, n saved states, N beads):

    time (n,)                                    save times (time), shared by every member
    positions (M, n, N, 3)                       bead positions (length; rigid fibers too)
    orientations (M, n, N, 4)                    [flexible] bead quaternions (1)
    center (M, n, 3), orientation (M, n, 4)      [rigid] (length; 1)
    ok (M,) bool, status (M,) str, num_steps (M,), num_rejected_steps (M,)
    vary/<key> (M,) or (M, 3)                    each varied scene key's value per member (the coordinates)
    grid/<key> (n_k,) or (n_k, 3)                the values listed for each key
    scenes (M,) str                              each member's full scene as TOML

Attributes: `scene` (the base scene, TOML), `keys` (JSON list, in grid order), `grid` (`"outer"`: members in C
order over the keys, the first key slowest, so `positions` reshapes to `(*shape, n, N, 3)`; `"zip"`: member i
takes the i-th value of every key), `shape` (JSON), `n_members`, `chunk_size`, `n_chunks`, `n_devices`,
`backend` (`"local"` or `"dask"`), `wall_time` (s), `n_failed`, `dtype`, `versions` (JSON), `created`. Entries of
a failed member after its failure are not finite.
"""

from __future__ import annotations

import json

import h5py
import numpy as np

from ._common import create_or_refuse, decode_attrs, open_h5, stamp_provenance


def write_sweep(path, arrays: dict, vary: dict, grid: dict, scenes, attrs: dict, *, force: bool = False) -> None:
    """Write a sweep: member arrays (`{"time", "positions", ...}`), per-member coordinates `vary`, the listed
    values `grid`, member scene TOML texts `scenes` and file attributes (dicts/lists stored as JSON)."""
    with create_or_refuse(path, force=force) as f:
        stamp_provenance(f, str(np.asarray(arrays["positions"]).dtype))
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
    with open_h5(path, what="sweep file") as f:
        out["attrs"] = decode_attrs(f.attrs, ("keys", "shape", "versions"))
        for name, obj in f.items():
            if isinstance(obj, h5py.Group):
                out[name] = {k: (obj[k].asstr()[()] if obj[k].dtype.kind == "O" else obj[k][()]) for k in obj}
            elif obj.dtype.kind == "O":
                out[name] = [s.decode() if isinstance(s, bytes) else s for s in obj[()]]
            else:
                out[name] = obj[()]
    return out
