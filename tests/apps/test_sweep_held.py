"""Sweeps compose with loads and held ends (issue 15): a cantilever swept over its Young's modulus runs as one
vmapped program whose members equal their individual runs, hold their clamp and bend less when stiffer."""

from __future__ import annotations

import numpy as np

import jaxfiber as jf
from jaxfiber.scene import build, load_scene


def test_a_cantilever_sweep_equals_its_members_and_holds_the_clamp():
    changes = {"fiber.n_beads": 6, "time.duration": 40.0, "time.save_interval": 10.0}
    base = load_scene("cantilever").replace(**changes)
    moduli = [100.0, 200.0, 400.0]
    result = jf.apps.sweep(base, {"fiber.youngs_modulus": moduli}, progress=False)
    assert result.ok.all(), result.status
    for i in range(len(moduli)):
        sol = build(result.scenes[i]).simulate()
        np.testing.assert_allclose(result.positions[i], np.asarray(sol.ys.positions), rtol=1e-9, atol=1e-11)
    x = np.asarray(result.positions)  # (member, save, bead, 3)
    np.testing.assert_allclose(x[:, :, 0], np.broadcast_to(x[:, :1, 0], x[:, :, 0].shape), atol=1e-10)  # clamp holds
    tip = x[:, -1, -1, 1]  # transverse deflection of the loaded end at the last save
    assert tip[0] > tip[1] > tip[2] > 0, tip
