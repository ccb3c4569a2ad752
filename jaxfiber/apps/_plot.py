"""Quick-look figure of a trajectory file (matplotlib's Agg canvas: no pyplot, no global state)."""

from __future__ import annotations

import os

import numpy as np

from ..io import read_output
from ..scene import scene_from_toml

N_SNAPSHOTS = 8


def end_to_end(positions: np.ndarray) -> np.ndarray:
    """End-to-end vectors `(n, 3)` (length; last bead minus first) of a trajectory `(n, N, 3)` (length)."""
    return positions[:, -1] - positions[:, 0]


def plot_output(path, out_png, *, snapshots: int = N_SNAPSHOTS, dpi: int = 130) -> str:
    """Write a two-panel PNG of the trajectory in `path`.

    Left: about `snapshots` evenly spaced saved shapes projected on the x–y (shear) plane (length), beads drawn
    as circles of radius a, coloured by strain γ̇t (1; time for flows without a rate), and the most bent state.
    Right: orientation angle φ of the end-to-end vector in the x–y plane (unwrapped, in units of π) against
    strain, and the end-to-end distance over the rest contour length (N − 1)(2a + gap) (1) on a twin axis.

    Args:
        path: trajectory file (`jaxfiber run`).
        out_png: PNG to write.
        snapshots: number of evenly spaced shapes drawn.
        dpi: resolution (dots per inch).

    Returns:
        `out_png`.
    """
    from matplotlib import cm, colors
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PatchCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    data = read_output(path)
    attrs = data["attrs"]
    if "scene" not in attrs:
        raise ValueError(f"{os.fspath(path)!r} is not a jaxfiber trajectory file (it has no `scene` attribute).")
    scene = scene_from_toml(attrs["scene"])
    t, x = data.get("time"), data.get("positions")
    if t is None or len(t) == 0:
        raise ValueError(f"{os.fspath(path)!r} holds no saved states to plot (status: {attrs.get('status')}).")
    a = scene["fiber.bead_radius"]
    n_beads = x.shape[1]
    rate = scene["flow.rate"]
    if rate:
        strain, xlabel, clabel = abs(rate) * t, "strain  γ̇t", "strain  γ̇t"
    else:
        strain, xlabel, clabel = t, "time  t", "time  t"

    fig = Figure(figsize=(12, 5.2), layout="constrained")
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2, width_ratios=[1, 1.25])
    norm = colors.Normalize(vmin=strain[0], vmax=max(strain[-1], strain[0] + 1e-300))
    cmap = cm.viridis
    picks = np.unique(np.linspace(0, len(t) - 1, min(snapshots, len(t))).round().astype(int))
    contour = (n_beads - 1) * (2 * a + scene["fiber.gap"])
    ratio = np.linalg.norm(end_to_end(x), axis=1) / contour if n_beads >= 2 else np.ones(len(t))
    bent = int(np.argmin(ratio))  # the most bent state, often between two evenly spaced saves
    show_bent = n_beads >= 3 and ratio[bent] < 0.98 * ratio[0]
    shown = np.union1d(picks, [bent]) if show_bent else picks
    for i in shown:
        c = cmap(norm(strain[i]))
        beads = [Circle((px, py), a) for px, py in x[i, :, :2]]
        thick = show_bent and i == bent
        edge = dict(edgecolor="crimson", linewidth=1.4) if thick else dict(edgecolor="black", linewidth=0.4)
        left.add_collection(PatchCollection(beads, facecolor=c, alpha=0.75, **edge))
        left.plot(x[i, :, 0], x[i, :, 1], color="black", linewidth=0.5, alpha=0.6)
    if show_bent:
        left.plot(
            [],
            [],
            color="crimson",
            linewidth=1.4,
            label=f"most bent ({clabel.split()[0]} {strain[bent]:.3g})",
        )
        left.legend(loc="best", fontsize=8, framealpha=0.8)
    lo, hi = x[shown, :, :2].min(axis=(0, 1)) - 2 * a, x[shown, :, :2].max(axis=(0, 1)) + 2 * a
    left.set_xlim(lo[0], hi[0])
    left.set_ylim(lo[1], hi[1])
    left.set_aspect("equal")
    left.set_xlabel("x  (length)")
    left.set_ylabel("y  (length)")
    along = " (flow along x)" if scene["flow.type"] == "simple_shear" else ""
    left.set_title(f"{len(picks)} evenly spaced snapshots, x–y projection{along}", fontsize=11)
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=left, label=clabel, shrink=0.85)

    if n_beads >= 2:
        r = end_to_end(x)
        phi = np.unwrap(np.arctan2(r[:, 1], r[:, 0]))
        mid, span = (phi.max() + phi.min()) / (2 * np.pi), (phi.max() - phi.min()) / np.pi
        if span < 0.1:  # a fiber that does not turn: show ±0.05π, not round-off
            right.set_ylim(mid - 0.06, mid + 0.06)
        right.plot(strain, phi / np.pi, color="tab:blue", linewidth=1.6)
        right.scatter(strain[picks], phi[picks] / np.pi, c=strain[picks], cmap=cmap, norm=norm, zorder=3, s=22)
        right.set_ylabel("orientation  φ / π  of the end-to-end vector in x–y  (solid)", color="tab:blue")
        right.tick_params(axis="y", colors="tab:blue")
        twin = right.twinx()
        twin.plot(strain, ratio, color="tab:red", linewidth=1.2, linestyle="--")
        twin.set_ylabel("end-to-end distance / rest contour length  (dashed)", color="tab:red")
        twin.tick_params(axis="y", colors="tab:red")
        twin.set_ylim(0, max(1.05, 1.02 * ratio.max()))
    else:
        right.text(
            0.5,
            0.5,
            "one bead: no end-to-end vector",
            ha="center",
            va="center",
            transform=right.transAxes,
        )
    right.set_xlabel(xlabel)
    right.grid(alpha=0.3)
    right.set_title("orientation and extension")
    status = attrs.get("status", "")
    fig.suptitle(
        f"{scene.name}: {scene['fiber.model']} fiber, N = {n_beads}, "
        f"{scene['hydrodynamics.level']}, {scene['flow.type']}" + ("" if status == "successful" else f"  [{status}]")
    )
    fig.savefig(out_png, dpi=dpi)
    return out_png
