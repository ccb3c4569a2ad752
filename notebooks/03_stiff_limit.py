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
# # The stiff limit: a flexible chain becomes the rigid chain
#
# The flexible PSM chain with growing $E^* = E/(\eta\dot\gamma)$ (all three springs from `psm_stiffness`) is compared
# at each level of hydrodynamics with the exact rigid-chain orbit (quadrature over the angle). The chain starts
# straight (it stays straight by symmetry), the averages start after ten bending relaxation times
# $8\pi\eta a^3/k_b = 64/E^*$, and one full revolution gives the period and $\langle[\eta]\rangle$. The differences
# shrink roughly as $1/E^*$; $\langle[N_1]\rangle > 0$ of the flexible chain (a viscoelastic lag of its deformation)
# also vanishes as $1/E^*$.

# %%
# float64 first: the relative differences to the rigid values go down to ~1e-5, which float32 (~7 digits, and
# rtol ≥ 1e-6 in the solver) cannot resolve. The library never changes JAX's configuration itself.
import jax

jax.config.update("jax_enable_x64", True)

# %%
import os

from IPython.display import Image, display

import jaxfiber as jf

jf.configure_cpu()  # one BLAS thread for the small dense solves: no stall on shared cores

FULL = False  # True: N = 5, E* = 1e3 … 3e4 (several minutes); False: N = 3, E* = 300, 1000, free drain and FTS
OUT = os.environ.get("JAXFIBER_STUDY_OUT", "study_output")

# %%
if FULL:
    rows = jf.apps.study.study_stiff_limit(OUT)
else:
    rows = jf.apps.study.study_stiff_limit(OUT, n_beads=3, stiffnesses=(300.0, 1000.0), levels=("free_drain", "fts"))
display(Image(os.path.join(OUT, "stiff_limit.png")))

# %%
print(f"{'level':>10} {'E*':>8} {'γ̇T':>10} {'rigid':>10} {'rel':>9} {'<[η]>':>9} {'rigid':>9} {'rel':>9} {'<[N1]>':>9}")
for r in rows:
    print(
        f"{r['hydrodynamics']:>10} {r['stiffness']:8.0f} {r['period_strain']:10.5f} {r['rigid_period_strain']:10.5f} "
        f"{r['rel_diff_period']:9.1e} {r['intrinsic_viscosity']:9.5f} {r['rigid_intrinsic_viscosity']:9.5f} "
        f"{r['rel_diff_viscosity']:9.1e} {r['n1']:9.1e}"
    )
