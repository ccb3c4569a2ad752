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
# # Flexible fibers in simple shear: Forgacs–Mason orbit classes, with and without hydrodynamic interactions
#
# A PSM chain of $N$ touching beads with spring constants from the Young's modulus $E$ (`psm_stiffness`,
# $\nu = 0.3$) starts at $\varphi_0 = 0.3$ rad in the shear plane, slightly bent (1 % of a bead radius, a C and
# an S component, so that buckling can start), and is followed for one rotation with the explicit Tsit5 solver.
# The dimensionless stiffness is $E^* = E/(\eta\dot\gamma)$; in Switzer–Klingenberg form
# $S_{eff} = EI/(\eta\dot\gamma L^4) = (\pi/64)E^*/N^4$. Each run is classified as rigid rotation, springy rotation,
# S (snake) turn or complex from its shapes (`jf.analysis.classify_orbit`, thresholds as named constants).

# %%
# float64 first: the adaptive explicit integration of a stiff bead chain at rtol 1e-6 and the stress averages need
# it (float32 carries ~7 digits). The library never changes JAX's configuration itself, so the notebook does.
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
st = jf.apps.study

FULL = False  # True: the full study (N = 10, 20, 30 across the onset, ~1 h on 2 shared cores); False: N = 4
OUT = os.environ.get("JAXFIBER_STUDY_OUT", "study_output")

# %% [markdown]
# ## The sweep
#
# Each (N, level) sweep is one batch of the sweep engine: models that differ only in their spring constants,
# integrated by one compiled, vmapped program with a status per member. At small size the two stiffnesses of each
# level run **as one batch** (`batched=True`). For the full study one member per compiled call (one compilation
# reused) is cheaper: explicit steps scale as $1/E^*$ and a batched adaptive loop runs every member for as many steps
# as the stiffest one.

# %%
sweep = st.FLEXIBLE_SWEEP if FULL else {4: (10.0, 300.0)}
rows, hi = st.study_flexible(OUT, sweep=sweep, batched=not FULL)
display(Image(os.path.join(OUT, "flexible.png")))

# %% [markdown]
# ## Where hydrodynamic interactions matter (free drain vs FTS, same N and $E^*$)

# %%
for h in hi:
    print(
        f"N={h['n_beads']:2d} E*={h['stiffness']:7.0f}: class {h['class_free_drain']:>16s} → {h['class_fts']:<16s}"
        f" γ̇T FTS/FD = {h['period_ratio_fts_over_fd']:.3f}, <[η]> FTS/FD = {h['viscosity_ratio_fts_over_fd']:.3f},"
        f" <[N1]> FD {h['n1_free_drain']:+.3f} FTS {h['n1_fts']:+.3f}"
    )

# %% [markdown]
# ## One trajectory in detail: shapes and the stress along the rotation

# %%
n, level, e = (10, "free_drain", 300.0) if FULL else (4, "free_drain", 10.0)
rest, y0 = st.perturbed_initial_state(n)
model, _ = st.flexible_model(rest, level, e)
rigid = rh.rigid_in_plane_orbit(
    jf.straight_positions(n, 2.0), bead_radius=1.0, viscosity=1.0, hydrodynamics=level, n_angles=64
)
t_rigid = float(rigid["period_strain"])  # γ̇T of the rigid chain; γ̇ = 1
ts = np.linspace(0.0, 1.15 * t_rigid, 461)
sol = jf.integrate.simulate(model, y0, ts)
r = rh.trajectory_rheology(model, sol.ts, sol.ys)
cls, meas = rh.classify_orbit(sol.ys.positions)
print(cls, {k: round(float(v), 3) for k, v in meas.items()}, "period", r["period"])
fig, ax = plt.subplots(1, 2, figsize=(12, 3.8))
x = np.asarray(sol.ys.positions)
for k in range(0, len(ts), 40):
    xc = x[k] - x[k].mean(0)
    ax[0].plot(xc[:, 0] + 2.5 * n * k / 40, xc[:, 1], "-o", ms=2)
ax[0].set_aspect("equal")
ax[0].set_title(f"N={n} {level} E*={e:g}: shapes every 40 saves")
ax[1].plot(ts, r["intrinsic_viscosity"], label=r"$[\eta]$")
ax[1].plot(ts, r["n1"], label=r"$[N_1]$")
ax[1].plot(ts, r["n2"], label=r"$[N_2]$")
ax[1].set_xlabel(r"$\dot\gamma t$")
ax[1].legend()
plt.show()
