r"""Fit targets: the losses' shape measures, reading a target and checking it against the simulation.

A target is what a fit matches: a `jaxfiber run` HDF5 file, a dict (`"positions"`, or the measure by name, and
optionally `"time"`), or an array. `prepare_target` turns it into the measure the loss compares (same formula as the
prediction, `shape_measure`) after checking its shape, its values and its save times against the simulation's.
Host-side NumPy, apart from the measures (pure JAX, applied to the prediction inside the compiled objective).
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import jax.numpy as jnp
import numpy as np

from .._misc import nearest
from ..analysis import end_to_end_distance, mean_curvature
from ..io import read_output

LOSSES = ("positions", "final_shape", "end_to_end", "curvature")
"""Names of the fit's losses (see the table of `jaxfiber.apps._fit`)."""


def check_loss(loss: str) -> None:
    """Raise `ValueError` (with a suggestion) unless `loss` is one of `LOSSES`."""
    if loss not in LOSSES:
        raise ValueError(f"Unknown loss {loss!r}; choose one of {', '.join(LOSSES)}.{nearest(loss, LOSSES)}")


def shape_measure(loss: str, positions):
    r"""What loss `loss` compares, from bead positions `(n_save, N, 3)` (length).

    `positions`: the positions themselves (length); `final_shape`: the last save with its centroid removed `(N, 3)`
    (length); `end_to_end`: $\lvert x_N - x_1\rvert$ per save `(n_save,)` (length); `curvature`: the mean Menger
    curvature of the interior beads per save `(n_save,)` (1/length).
    """
    if loss == "positions":
        return positions
    if loss == "final_shape":
        last = positions[-1]
        return last - jnp.mean(last, axis=0)
    if loss == "end_to_end":
        return end_to_end_distance(positions)
    if loss == "curvature":
        return mean_curvature(positions)
    check_loss(loss)


def loss_scale(loss: str, bead_radius):
    """Factor that makes a mean squared residual dimensionless: $a^2$ for curvature (1/length²), else $1/a^2$."""
    return bead_radius**2 if loss == "curvature" else 1 / bead_radius**2


def load_target(path) -> dict:
    """Read a target from an HDF5 file written by `jaxfiber run`.

    Returns:
        `{"time": (n,) (time units), "positions": (n, N, 3) (length), "source": path}`.

    Raises:
        ValueError: the file has no `positions` dataset.
    """
    data = read_output(path)
    if "positions" not in data:
        raise ValueError(f"Target file {os.fspath(path)!r} has no `positions` dataset (is it a `jaxfiber run` file?).")
    return {"time": data.get("time"), "positions": data["positions"], "source": os.fspath(path)}


def target_source(target) -> str | None:
    """The file a target comes from (a path, or a dict's `"source"`), else `None`."""
    if isinstance(target, Mapping):
        return target.get("source")
    if isinstance(target, str | os.PathLike):
        return os.fspath(target)
    return None


def _as_target_dict(target) -> dict:
    if isinstance(target, str | os.PathLike):
        return load_target(target)
    if isinstance(target, Mapping):
        return dict(target)
    return {"data": target}


def prepare_target(target, loss: str, save_times, n_beads: int) -> np.ndarray:
    """The target measure `loss` compares against, validated against the simulation's save times and beads.

    Args:
        target: an HDF5 path (`jaxfiber run` output), a dict with `"positions"` (or `"data"`, or the measure's
            name, e.g. `"end_to_end"`) and optionally `"time"` (time units), or an array: positions
            `(n_save, N, 3)` (length), a final shape `(N, 3)` (length), or a measure series `(n_save,)` (length,
            or 1/length for curvature).
        loss: one of `LOSSES`.
        save_times: `(n_save,)` the simulation's save times (time units).
        n_beads: N.

    Raises:
        ValueError: wrong shape, non-finite values, or save times that differ from the simulation's.
    """
    check_loss(loss)
    d = _as_target_dict(target)
    where = f" (from {d['source']!r})" if d.get("source") else ""
    keys = [k for k in ("positions", "data", loss) if d.get(k) is not None]
    if not keys:
        raise ValueError(f"The target dict needs `positions` (or `{loss}`), got keys {sorted(d)}.")
    data = np.asarray(d[keys[0]], dtype=float)
    times = None if d.get("time") is None else np.asarray(d["time"], dtype=float)
    save_times = np.asarray(save_times, dtype=float)
    _check_finite(data, where)
    if data.ndim == 3 and data.shape[1:] != (n_beads, 3):
        raise ValueError(
            f"Target positions{where} have shape {data.shape}: {data.shape[1]} beads, but the model has "
            f"{n_beads} (expected (n_save, {n_beads}, 3))."
        )
    if times is not None:
        _check_times(times, data, save_times, loss, where)
    if loss == "positions":
        return _positions_target(data, save_times, n_beads, where)
    if loss == "final_shape":
        return _final_shape_target(data, n_beads, where)
    return _series_target(data, loss, save_times, n_beads, where)


def _check_finite(data: np.ndarray, where: str) -> None:
    bad = ~np.isfinite(data)
    if bad.any():
        first = np.unravel_index(np.argmax(bad), data.shape)
        raise ValueError(
            f"The target{where} holds {int(bad.sum())} non-finite values (first at index {tuple(map(int, first))}); "
            "a failed run stores non-finite states after the failure: fit to its finite part or rerun it."
        )


def _check_times(times: np.ndarray, data: np.ndarray, save_times: np.ndarray, loss: str, where: str) -> None:
    """The target's times (time units) must be the simulation's save times (only the last, for `final_shape`)."""
    if times.ndim != 1 or (data.ndim != 2 and times.shape[0] != data.shape[0]):
        raise ValueError(f"Target `time`{where} has shape {times.shape}, its data {data.shape}.")

    def close(a, b):
        return a.shape == b.shape and np.allclose(a, b, rtol=1e-9, atol=1e-12 * max(1.0, abs(b[-1])))

    if loss == "final_shape":
        ok = times.size >= 1 and close(times[-1:], save_times[-1:])
    else:
        ok = close(times, save_times)
    if not ok:
        raise ValueError(
            f"The target's save times{where} ({_times_text(times)}) differ from the simulation's "
            f"({_times_text(save_times)}); set time.duration and time.save_interval to match the target."
        )


def _positions_target(data: np.ndarray, save_times: np.ndarray, n_beads: int, where: str) -> np.ndarray:
    n_save = save_times.shape[0]
    if data.ndim != 3:
        hint = " — a single shape: use loss='final_shape'" if data.shape == (n_beads, 3) else ""
        raise ValueError(
            f"loss='positions' needs a trajectory of shape ({n_save}, {n_beads}, 3), got {data.shape}{where}{hint}."
        )
    if data.shape[0] != n_save:
        raise ValueError(
            f"The target trajectory{where} has {data.shape[0]} saved states, the simulation saves {n_save} "
            f"({_times_text(save_times)}); set time.duration and time.save_interval to match."
        )
    return data


def _final_shape_target(data: np.ndarray, n_beads: int, where: str) -> np.ndarray:
    if data.ndim == 3:
        data = data[-1]
    if data.shape != (n_beads, 3):
        raise ValueError(f"loss='final_shape' needs a shape ({n_beads}, 3) or a trajectory, got {data.shape}{where}.")
    return np.asarray(shape_measure("final_shape", jnp.asarray(data[None])))


def _series_target(data: np.ndarray, loss: str, save_times: np.ndarray, n_beads: int, where: str) -> np.ndarray:
    """A measure series `(n_save,)` for `end_to_end` / `curvature`, given as the series or as a trajectory."""
    n_save = save_times.shape[0]
    if loss == "curvature" and n_beads < 3:
        raise ValueError(f"loss='curvature' needs at least 3 beads, the model has {n_beads}.")
    if loss == "end_to_end" and n_beads < 2:
        raise ValueError("loss='end_to_end' needs at least 2 beads.")
    if data.ndim == 3:
        if data.shape[0] != n_save:
            raise ValueError(
                f"The target trajectory{where} has {data.shape[0]} saved states, the simulation saves {n_save} "
                f"({_times_text(save_times)})."
            )
        return np.asarray(shape_measure(loss, jnp.asarray(data)))
    if data.ndim != 1 or data.shape[0] != n_save:
        raise ValueError(
            f"loss={loss!r} needs a series of shape ({n_save},) (one value per save time) or a trajectory "
            f"({n_save}, {n_beads}, 3), got {data.shape}{where}."
        )
    return data


def _times_text(t) -> str:
    t = np.asarray(t)
    if t.size == 0:
        return "no times"
    step = f", every {t[1] - t[0]:g}" if t.size > 1 else ""
    return f"{t.size} times {t[0]:g} … {t[-1]:g}{step}"
