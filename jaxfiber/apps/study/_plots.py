"""The studies' figures (matplotlib, Agg backend): `rigid.png`, `flexible.png`, `stiff_limit.png`.

Each function takes the rows a study returns (or reads back from its CSV table) and a PNG path.
"""

from __future__ import annotations

import numpy as np

from ... import analysis as rh
from ._common import BEAD_RADIUS, forgacs_mason_critical_stiffness

LEVEL_STYLE = {"free_drain": ("C0", "o"), "ft": ("C1", "s"), "fts": ("C2", "^")}
"""Colour and marker of each level of hydrodynamics."""
CLASS_MARK = {"rigid_rotation": "o", "springy_rotation": "s", "s_turn": "^", "complex": "X"}
"""Marker of each Forgacs–Mason orbit class."""


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_rigid(rows, path):
    """Period γ̇T against N with Jeffery's (free drain and Cox r_e), and ⟨[η]⟩ against N, per level."""
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    ns_all = sorted({r["n_beads"] for r in rows})
    nn = np.linspace(min(ns_all), max(ns_all), 200)
    ax[0].plot(
        nn,
        rh.jeffery_period(rh.free_drain_aspect_ratio(nn)),
        "k-",
        lw=1,
        label=r"Jeffery, $r_e=\sqrt{(N^2+1)/2}$ (free drain)",
    )
    ax[0].plot(
        nn,
        rh.jeffery_period(rh.cox_aspect_ratio(nn)),
        "k--",
        lw=1,
        label=r"Jeffery, Cox $r_e=1.24N/\sqrt{\ln N}$",
    )
    for level, (c, mk) in LEVEL_STYLE.items():
        sel = [r for r in rows if r["hydrodynamics"] == level]
        if not sel:
            continue
        n = [r["n_beads"] for r in sel]
        ax[0].plot(n, [r["period_strain"] for r in sel], mk, color=c, label=level)
        ax[1].plot(n, [r["intrinsic_viscosity"] for r in sel], mk + "-", color=c, label=level)
    ax[1].plot(nn, rh.free_drain_tumbling_viscosity(nn), "k:", lw=1, label="free drain closed form")
    ax[0].set_xlabel("N (beads) = aspect ratio $r_p$")
    ax[0].set_ylabel(r"period $\dot\gamma T$ (full revolution)")
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("N (beads)")
    ax[1].set_ylabel(r"orbit-averaged $\langle[\eta]\rangle$ (per bead volume)")
    ax[1].legend(fontsize=8)
    ax[0].set_title("Rigid chains tumbling in the shear plane")
    ax[1].set_title(r"$[\eta] = S_{xy}/(\eta\dot\gamma V_p)$, $V_p = N\frac{4}{3}\pi a^3$")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_flexible(rows, snaps, path):
    """Orbit classes, ⟨[η]⟩ / rigid, ⟨[N1]⟩ against E*, and the most bent shape of each run (`snaps`:
    (N, level, E*) → `(N, 3)` positions or None)."""
    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(12, 8.5))
    keys = sorted({(r["n_beads"], r["hydrodynamics"]) for r in rows})
    ylab = [f"N={n} {lvl}" for n, lvl in keys]
    for j, (n, lvl) in enumerate(keys):
        sel = [r for r in rows if (r["n_beads"], r["hydrodynamics"]) == (n, lvl)]
        c = LEVEL_STYLE[lvl][0]
        for r in sel:
            ax[0, 0].scatter(
                r["stiffness"],
                j,
                marker=CLASS_MARK[r["orbit_class"]],
                s=90,
                color=c,
                edgecolor="k",
            )
        e = [r["stiffness"] for r in sel]
        ls = ("-", "--", ":", "-.")[sorted({k[0] for k in keys}).index(n) % 4]
        mk = LEVEL_STYLE[lvl][1]
        ax[0, 1].plot(
            e,
            [r["intrinsic_viscosity"] / r["rigid_intrinsic_viscosity"] for r in sel],
            ls,
            marker=mk,
            color=c,
            label=f"N={n} {lvl}",
        )
        ax[1, 0].plot(e, [r["n1"] for r in sel], ls, marker=mk, color=c, label=f"N={n} {lvl}")
    for name, mk in CLASS_MARK.items():
        ax[0, 0].scatter([], [], marker=mk, color="w", edgecolor="k", label=name.replace("_", " "))
    ax[0, 0].set_yticks(range(len(keys)), ylab)
    ax[0, 0].set_ylim(-0.7, len(keys) - 0.3)
    for n in sorted({k[0] for k in keys}):
        fc = forgacs_mason_critical_stiffness(n)
        ax[0, 0].axvline(fc, color="0.6", lw=0.8, ls=":")
        ax[0, 0].annotate(f"FM $E^*_c$ N={n}", (fc, len(keys) - 0.5), fontsize=7, rotation=90, va="top")
    ax[0, 0].legend(fontsize=8, loc="lower right")
    ax[0, 0].set_title("Orbit class (Forgacs–Mason)")
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.set_xscale("log")
        a.set_xlabel(r"stiffness $E^* = E/(\eta\dot\gamma)$  [$S_{eff} = (\pi/64)E^*/N^4$]")
    ax[0, 1].axhline(1, color="k", lw=0.8)
    ax[0, 1].set_ylabel(r"$\langle[\eta]\rangle$ / rigid value (same N, level)")
    ax[0, 1].legend(fontsize=8)
    ax[1, 0].axhline(0, color="k", lw=0.8)
    ax[1, 0].set_ylabel(r"$\langle[N_1]\rangle$ over the first revolution")
    ax[1, 0].legend(fontsize=8)
    # most-bent shapes: one row per (N, level), one column per E*
    a = ax[1, 1]
    nmax = max(k[0] for k in keys)
    dx, dy = 2.3 * nmax * BEAD_RADIUS, 1.5 * nmax * BEAD_RADIUS
    cols = sorted({e for (_, _, e) in snaps})
    for j, (n, lvl) in enumerate(keys):
        for (nn, ll, e), x in snaps.items():
            if (nn, ll) != (n, lvl) or x is None:
                continue
            xc = np.asarray(x) - np.asarray(x).mean(0)
            a.plot(xc[:, 0] + cols.index(e) * dx, xc[:, 1] + j * dy, "-o", ms=1.5, lw=1, color=LEVEL_STYLE[lvl][0])
        a.annotate(f"N={n} {lvl}", (-0.6 * dx, j * dy), fontsize=7, ha="right", va="center")
    for c, e in enumerate(cols):
        a.annotate(f"E*={e:g}", (c * dx, (len(keys) - 0.45) * dy), fontsize=7, ha="center")
    a.set_xlim(-1.6 * dx, (len(cols) - 0.4) * dx)
    a.set_ylim(-0.6 * dy, (len(keys) - 0.2) * dy)
    a.set_aspect("equal")
    a.set_title("Most bent shape of each run (min end-to-end distance)")
    a.axis("off")
    for b in (ax[0, 0], ax[0, 1], ax[1, 0]):
        import matplotlib.ticker as mticker

        b.xaxis.set_minor_formatter(mticker.NullFormatter())
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_stiff(rows, path):
    """|flexible / rigid − 1| of the period and ⟨[η]⟩, ⟨[η]⟩ and |⟨[N1]⟩| against E*, per level."""
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    for level, (c, mk) in LEVEL_STYLE.items():
        sel = [r for r in rows if r["hydrodynamics"] == level]
        if not sel:
            continue
        e = np.array([r["stiffness"] for r in sel])
        ax[0].loglog(e, [abs(r["rel_diff_period"]) for r in sel], mk + "-", color=c, label=f"{level}: period")
        ax[0].loglog(
            e,
            [abs(r["rel_diff_viscosity"]) for r in sel],
            mk + "--",
            color=c,
            mfc="none",
            label=f"{level}: ⟨[η]⟩",
        )
        ax[1].semilogx(e, [r["intrinsic_viscosity"] for r in sel], mk + "-", color=c, label=level)
        ax[1].axhline(sel[0]["rigid_intrinsic_viscosity"], color=c, lw=0.8, ls=":")
        ax[2].loglog(e, [abs(r["n1"]) for r in sel], mk + "-", color=c, label=level)
    e = np.array(sorted({r["stiffness"] for r in rows}))
    ref = [r for r in rows if r["stiffness"] == e[0]]
    y0 = max(abs(r["rel_diff_period"]) for r in ref)
    ax[0].loglog(e, 2 * y0 * (e[0] / e) ** 2, "k:", lw=1, label=r"$\propto 1/E^{*2}$")
    ax[0].loglog(e, 2 * y0 * e[0] / e, "k-.", lw=0.8, label=r"$\propto 1/E^*$")
    n0 = max(abs(r["n1"]) for r in ref)
    ax[2].loglog(e, 1.3 * n0 * e[0] / e, "k:", lw=1, label=r"$\propto 1/E^*$")
    ax[0].set_ylabel("|flexible / rigid − 1|")
    ax[1].set_ylabel(r"$\langle[\eta]\rangle$ (dotted: rigid)")
    ax[2].set_ylabel(r"$|\langle[N_1]\rangle|$ (rigid: 0)")
    import matplotlib.ticker as mticker

    for a in ax:
        a.set_xlabel(r"$E^* = E/(\eta\dot\gamma)$")
        a.xaxis.set_minor_formatter(mticker.NullFormatter())
        a.legend(fontsize=7)
    ax[0].set_title(f"Stiff limit, N = {rows[0]['n_beads']}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
