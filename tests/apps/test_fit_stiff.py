"""Fitting through the stiff path: `jaxfiber.fit` recovers the bending stiffness of a stiff fiber (issue 12).

A 6-bead chain at $E^* = E/(\\eta\\dot\\gamma) = 10^5$ (PSM springs, ν = 0.3) starts bent into an arc and
straightens in shear within a few hundredths of a time unit (its slowest bending mode relaxes at ~100/time, its
bonds at ~3e4/time, so the scene's `solver = "auto"` picks the stiff path). The target is the trajectory at the
true $k_b$; the fit starts 3× too stiff and must land within 1 %, by L-BFGS on the gradient taken in reverse mode
through `diffeqsolve` (default checkpointed adjoint) with the stiff solver.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.scene import build, scene_from_dict

E_STAR = 1e5
N_BEADS = 6


def _scene(bend_stiffness=None):
    """The chain with PSM springs of E = E* (a = 1, η = γ̇ = 1), `bend_stiffness` overriding k_b."""
    k_s, k_b, k_t = math.pi * E_STAR / 2, math.pi * E_STAR / 8, math.pi * E_STAR / 2.6 / 4
    fiber = {
        "n_beads": N_BEADS,
        "stretch_stiffness": k_s,
        "bend_stiffness": k_b if bend_stiffness is None else bend_stiffness,
        "twist_stiffness": k_t,
        "initial": {"direction": [0.8, 0.6, 0.0], "bend_curvature": 0.08},
    }
    return scene_from_dict(
        {
            "fiber": fiber,
            "flow": {"type": "simple_shear", "rate": 1.0},
            "time": {"duration": 0.02, "save_interval": 0.004},
            "integrator": {"rtol": 1e-10, "atol": 1e-12, "max_steps": 2000},
        }
    )


def test_fit_recovers_the_bend_stiffness_of_a_stiff_fiber_from_three_times_off():
    true_kb = math.pi * E_STAR / 8
    problem = build(_scene())
    assert problem.options.solver == "stiff", problem.options  # auto → stiff (ratio ~3e4)
    sol = problem.simulate()
    x = np.asarray(sol.ys.positions)
    # the fiber straightens a lot over the window: k_b sets the trajectory, the fit is not empty
    assert np.abs(x[-1] - x[0]).max() > 0.05
    target = {"time": np.asarray(problem.save_times), "positions": x}
    result = jf.apps.fit(
        _scene(3 * true_kb), target, ("k_b",), optimizer="lbfgs", tolerance=1e-10, max_iterations=30, progress=False
    )
    assert result.converged, result.status
    assert result.values["bend_stiffness"] == pytest.approx(true_kb, rel=1e-2)
    assert result.loss_history[-1] < 1e-6 * result.loss_history[0]
