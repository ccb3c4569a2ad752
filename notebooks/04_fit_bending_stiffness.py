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
# # Fitting the bending stiffness of a fiber to an observed shape in shear
#
# A fiber starts as a gentle arc at an angle to the flow in simple shear. While it tumbles, its bending stiffness
# $k_b$ pulls it back towards straight: how far it has relaxed at a later time, relative to how far the flow has
# turned it, is set by the elastoviscous ratio $k_b / (\eta\dot\gamma a^3)$. We "observe" its shape once, at
# $t = 6/\dot\gamma$, with some measurement noise, and recover $k_b$ by gradient descent **through the whole
# simulation**: `jf.apps.fit` differentiates the loss with respect to $\log k_b$ through the diffrax solve.
#
# Runs on a CPU in about a minute and a half, most of it compiling the gradient of the solve once.

# %%
# float64 first: the solver tolerances (1e-8) and the gradient through the solve need more than float32's
# 7 digits. The library never changes JAX's configuration itself; this is the user's switch.
import jax

jax.config.update("jax_enable_x64", True)

import os  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxfiber as jf  # noqa: E402

jf.configure_cpu()  # one BLAS thread for the small dense solves: no stall on shared cores

# %% [markdown]
# ## The scene and the observation
#
# Six touching beads (radius $a = 1$), free-drain hydrodynamics to keep the compile short (set `LEVEL = "ft"` or
# `"fts"` for interacting beads; everything else stays the same), started as an arc of curvature $0.15/a$ at
# 0.4 rad from the flow direction. The true stiffness is $k_b = 20\,\eta\dot\gamma a^3$.

# %%
LEVEL = "free_drain"
TRUE_KB = 20.0
NOISE = 0.02  # standard deviation of the measured bead coordinates, in bead radii


def scene(bend_stiffness):
    return jf.scene.scene_from_dict(
        {
            "name": "arc_in_shear",
            "fiber": {
                "n_beads": 6,
                "stretch_stiffness": 500.0,  # force/length: nearly inextensible
                "bend_stiffness": bend_stiffness,  # force·length
                "twist_stiffness": 10.0,
                "initial": {"direction": [np.cos(0.4), np.sin(0.4), 0.0], "bend_curvature": 0.15},
            },
            "flow": {"type": "simple_shear", "rate": 1.0},
            "hydrodynamics": {"level": LEVEL},
            "time": {"duration": 6.0, "save_interval": 1.0},
            "integrator": {"rtol": 1e-8, "atol": 1e-10, "max_steps": 20_000},
        }
    )


true_scene = scene(TRUE_KB)
problem = jf.scene.build(true_scene)  # a jf.integrate.Problem: model, y0, save_times, options
save_times = problem.save_times
solution = problem.simulate()
rng = np.random.default_rng(0)
observed = np.asarray(solution.ys.positions[-1]) + NOISE * rng.standard_normal((6, 3))
print("observed at t =", save_times[-1], "; solver steps:", int(solution.num_steps))

# %% [markdown]
# ## The fit
#
# We start three times too stiff, $k_b = 60$, and fit with L-BFGS (`optax.lbfgs` and a line search) in log
# space. `loss="final_shape"` compares the last saved bead positions with the observation after removing both
# centroids, as a mean squared residual in units of $a^2$. The progress bar on stderr shows the loss, the gradient
# norm and $k_b$ as the iterations go (L-BFGS is also the default optimizer; it is named here for the reader).

# %%
start = scene(3 * TRUE_KB)
result = jf.apps.fit(start, observed, ("bend_stiffness",), loss="final_shape", optimizer="lbfgs", max_iterations=30)
print(result.summary())

# %% [markdown]
# The final loss is not zero: it is the noise. With independent noise $\sigma$ per coordinate the best possible
# mean squared residual of the centroid-removed shape is about $\sigma^2 (1 - 1/N)$, less the sliver one fitted
# parameter absorbs; with only $6 \times 3$ numbers observed it scatters by about ±35 % around that. The fair
# comparison is with the noise actually drawn:

# %%
noise = observed - np.asarray(solution.ys.positions[-1])
drawn = np.mean((noise - noise.mean(axis=0)) ** 2)
print(
    f"final loss {result.final_loss:.3e}  vs  mean square of the drawn noise {drawn:.3e}  "
    f"(sigma^2 (1 - 1/N) = {NOISE**2 * 5 / 6:.3e})"
)
print(f"fitted k_b = {result.values['bend_stiffness']:.3f}   (true {TRUE_KB}, start {3 * TRUE_KB})")

# %% [markdown]
# ## The loss landscape, by a sweep
#
# To see what the optimizer walked down, run 24 stiffnesses at once with `jf.apps.sweep`: one vmapped program, compiled
# once, every member with its own solver status.

# %%
k_values = np.geomspace(5.0, 80.0, 24)
landscape = jf.apps.sweep(start, {"fiber.bend_stiffness": list(k_values)}, progress=False)
final = landscape.positions[:, -1]  # (24, 6, 3)
shape = final - final.mean(axis=1, keepdims=True)
target = observed - observed.mean(axis=0)
losses = np.mean((shape - target) ** 2, axis=(1, 2))
print(landscape.summary())

# %%
fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(13, 3.6))
ax1.loglog(k_values, losses, "-", color="0.6", label="sweep")
ax1.loglog(result.parameter_history[:, 0], result.loss_history, "o-", ms=4, label="L-BFGS iterates")
ax1.axvline(TRUE_KB, color="k", ls=":", label="true $k_b$")
ax1.axhline(drawn, color="C3", ls="--", lw=1, label="noise drawn")
ax1.set(xlabel=r"$k_b$ [$\eta\dot\gamma a^3$]", ylabel="loss [$a^2$]", title="final-shape loss")
ax1.set_xticks([5, 10, 20, 40, 80], labels=["5", "10", "20", "40", "80"], minor=False)
ax1.xaxis.set_minor_locator(plt.NullLocator())
ax1.legend(fontsize=8)

ax2.semilogy(result.loss_history, "o-", ms=4, label="loss")
ax2.semilogy(result.grad_norm_history, "s-", ms=4, label=r"$|\nabla_{\log k_b}|$")
ax2.set(xlabel="iteration", title="convergence")
ax2.legend(fontsize=8)


def final_shape(s):
    # same structure as the true scene: the compiled solve is reused
    return np.asarray(jf.scene.build(s).simulate().ys.positions[-1])


fitted, first_guess = final_shape(result.scene), final_shape(start)
for x, style, label in ((first_guess, "s--", "start ($k_b$ = 60)"), (fitted, "o-", "fitted")):
    c = x - x.mean(axis=0)
    ax3.plot(c[:, 0], c[:, 1], style, ms=5, label=label)
ax3.plot(target[:, 0], target[:, 1], "kx", ms=8, label="observed")
ax3.set(xlabel="x [a]", ylabel="y [a]", title="shape at t = 6 (centroid removed)")
ax3.set_aspect("equal", adjustable="datalim")
ax3.legend(fontsize=8, loc="upper center")
fig.tight_layout()
# where the figure is written (the notebook tests point it at a temporary folder)
OUT = os.environ.get("JAXFIBER_STUDY_OUT", "study_output")
os.makedirs(OUT, exist_ok=True)
fig.savefig(os.path.join(OUT, "fit_bending_stiffness.png"), dpi=100)

# %% [markdown]
# The fitted scene carries the fitted value, ready to run or save (`jaxfiber run`); `result.save("fit.h5")`
# writes the history with this scene as a TOML attribute. From the shell the same fit is
# `jaxfiber fit SCENE.toml --target OBSERVED.h5 --params k_b --loss final_shape --optimizer lbfgs -o fit.h5`.

# %%
print("\n".join(line for line in result.scene.to_toml().splitlines() if "stiffness" in line))
