# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Rigid fibers in simple shear: Jeffery period and intrinsic viscosity
#
# A straight rigid chain of $N$ touching beads (radius $a$, aspect ratio $r_p = N$) tumbles in the shear plane of
# $u = \dot\gamma y e_x$. Its angular velocity depends only on its angle $\varphi$, so the period and every orbit
# average follow by quadrature over $\varphi$: $T = \oint d\varphi/|\dot\varphi|$,
# $\langle f\rangle = T^{-1}\oint f\,d\varphi/|\dot\varphi|$ (`jf.analysis.rigid_in_plane_orbit`).
# We compare the three levels of hydrodynamics (free drain, FT, FTS) with Jeffery's period for the exact
# free-drain $r_e = \sqrt{(N^2+1)/2}$ and for Cox's slender-body $r_e \approx 1.24 r_p/\sqrt{\ln r_p}$.

# %%
# float64 first: the quadrature and the hydrodynamic solves are checked against closed forms at 1e-8..1e-12,
# beyond float32's ~7 digits. The library never changes JAX's configuration itself, so the notebook does.
import jax

jax.config.update("jax_enable_x64", True)

# %%
import os

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, display

import jaxfiber as jf

jf.configure_cpu()  # one BLAS thread for the small dense solves: no stall on shared cores

rh = jf.analysis

FULL = False  # True: N = 2, 3, 5, 8, 10, 15, 20, 30 (a few minutes on a laptop CPU); False: N = 2, 5
OUT = os.environ.get("JAXFIBER_STUDY_OUT", "study_output")

# %% [markdown]
# ## The study: one compiled program per (N, level), the orientations batched with `vmap`

# %%
rows = jf.apps.study.study_rigid(OUT, quick=not FULL)
print(f"{'N':>3} {'level':>10} {'γ̇T':>9} {'r_e':>7} {'<[η]>':>8} {'<[N1]>':>9} {'<[N2]>':>9}")
for r in rows:
    print(
        f"{r['n_beads']:3d} {r['hydrodynamics']:>10} {r['period_strain']:9.4f} {r['effective_aspect_ratio']:7.4f} "
        f"{r['intrinsic_viscosity']:8.4f} {r['n1']:9.1e} {r['n2']:9.1e}"
    )
display(Image(os.path.join(OUT, "rigid.png")))

# %% [markdown]
# ## Along one orbit: $\dot\varphi(\varphi)$ and $[\eta](\varphi)$, $[N_1](\varphi)$
#
# The fiber lingers near the flow axis ($\varphi \approx 0, \pi$) where $|\dot\varphi|$ is smallest; $[N_1]$ changes
# sign between the extensional and compressional quadrants, so its orbit average vanishes for a rigid body.

# %%
n = 5 if not FULL else 10
fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
for level in ("free_drain", "ft", "fts"):
    o = rh.rigid_in_plane_orbit(
        jf.straight_positions(n, 2.0),
        bead_radius=1.0,
        viscosity=1.0,
        hydrodynamics=level,
        n_angles=128,
    )
    phi = np.asarray(o["phi"])
    ax[0].plot(phi, -np.asarray(o["phi_dot"]), label=level)
    ax[1].plot(phi, o["intrinsic_viscosity"], label=level)
    ax[2].plot(phi, o["n1"], label=level)
    print(
        f"{level:10s} γ̇T = {float(o['period_strain']):.6f}, B = {float(o['jeffery_b']):.6f}, "
        f"<[η]> = {float(o['mean_intrinsic_viscosity']):.6f}, <[N1]> = {float(o['mean_n1']):.1e}"
    )
for a, lab in zip(ax, (r"$-\dot\varphi/\dot\gamma$", r"$[\eta](\varphi)$", r"$[N_1](\varphi)$"), strict=True):
    a.set_xlabel(r"$\varphi$ (rad from the flow axis)")
    a.set_ylabel(lab)
    a.legend(fontsize=8)
fig.suptitle(f"Rigid chain of N = {n} beads")
fig.tight_layout()
plt.show()

# %% [markdown]
# ## Check: the free-drain numbers are closed forms (docs/physics.md §1.3, §3.6)

# %%
for r in rows:
    if r["hydrodynamics"] == "free_drain":
        n = r["n_beads"]
        print(
            n,
            r["period_strain"] - float(rh.jeffery_period(rh.free_drain_aspect_ratio(n))),
            r["intrinsic_viscosity"] - float(rh.free_drain_tumbling_viscosity(n)),
        )
