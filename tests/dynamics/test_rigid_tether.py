"""Rigid fibers with a pivot (tethered) and loads on chosen beads."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.dynamics import hold_ends, rigid_fiber
from jaxfiber.energy import bead_loads
from jaxfiber.geometry import RigidState
from jaxfiber.geometry._shapes import straight_positions

A, ETA, BOND = 1.0, 1.0, 2.0


def test_tethered_rigid_fiber_swings_to_hang_along_the_force():
    """Pivot at bead 0, force g per bead along -y, started along +x (free drain): the angle θ from the force obeys
    ζ θ̇ = -g S sin θ with S = Σ s_i, ζ = Σ 6πηa s_i² + N 8πηa³ (s_i = i b, the distance from the pivot), so
    tan(θ/2) = tan(θ_0/2) exp(-g S t/ζ) (1e-6); the pivot stays put and the reaction holds the weight.

    The pivot is not a state variable of a rigid body (x_c + R(q) b_p), so its drift is the integrator's local
    error, pulled back at the relaxation rate: ~1e-9 at rtol 1e-10 (measured 8e-10)."""
    n, g = 5, 0.05
    model, state = rigid_fiber(
        straight_positions(n, BOND), bead_radius=A, viscosity=ETA, hydrodynamics="free_drain", body_force=[0, -g, 0]
    )
    model = hold_ends(model, state, first="tethered")
    s = BOND * np.arange(n)
    zeta = 6 * np.pi * ETA * A * np.sum(s**2) + n * 8 * np.pi * ETA * A**3
    tau = zeta / (g * np.sum(s))
    ts = np.linspace(0.0, 6 * tau, 13)
    sol = jf.simulate(model, state, ts, rtol=1e-10, atol=1e-12)
    x = np.asarray(jax.vmap(model.bead_positions)(sol.ys))
    axis = x[:, -1] - x[:, 0]
    theta = np.arccos(-axis[:, 1] / np.linalg.norm(axis, axis=1))
    np.testing.assert_allclose(np.tan(theta / 2), np.tan(np.pi / 4) * np.exp(-ts / tau), rtol=1e-6)
    np.testing.assert_allclose(x[:, 0], np.broadcast_to(x[0, 0], x[:, 0].shape), atol=1e-8)
    d = jax.vmap(model.diagnostics)(sol.ys)
    total = d["forces/ends"].sum(1) + np.asarray([0, -n * g, 0]) + d["hydrodynamic_forces"].sum(1)
    np.testing.assert_allclose(total, 0.0, atol=1e-12)
    np.testing.assert_allclose(d["forces/ends"][-1, 0], [0, n * g, 0], atol=1e-2 * n * g)  # θ ≈ 5e-3: hanging


@pytest.mark.parametrize("level", ["free_drain", "fts"])
def test_loads_on_chosen_beads_move_the_body_like_a_total_force_and_torque(level):
    """A force on the last bead and a torque on bead 1 (lab frame) move a free rigid fiber exactly as the total
    force and the torque about the bead mean do (body-frame path against the direct mobility solve, 1e-11)."""
    n = 4
    force, torque = np.array([0.0, 0.3, 0.1]), np.array([0.2, 0.0, -0.1])
    loads = bead_loads([-1, 1], n, force=[force, [0, 0, 0]], torque=[[0, 0, 0], torque])
    model, state = rigid_fiber(
        straight_positions(n, BOND), bead_radius=A, viscosity=ETA, hydrodynamics=level, loads=loads
    )
    turned = RigidState(
        jnp.asarray([1.0, 2.0, 0.0]), jnp.asarray([0.9, 0.1, 0.3, 0.2]) / np.linalg.norm([0.9, 0.1, 0.3, 0.2])
    )
    r = model.response(turned)
    x = model.bead_positions(turned)
    xc = x.mean(0)
    ref = model.hydrodynamics.rigid_body(
        x, jf.quiescent(), A, ETA, jnp.asarray(force), jnp.cross(x[-1] - xc, force) + torque
    )
    np.testing.assert_allclose(r.velocity, ref.velocity, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(r.angular_velocity, ref.angular_velocity, rtol=1e-11, atol=1e-14)
    assert float(jnp.linalg.norm(r.angular_velocity)) > 1e-3
    d = model.diagnostics(turned)
    np.testing.assert_allclose(d["forces/loads"][-1], force)
    np.testing.assert_allclose(d["torques/loads"][1], torque)


def test_tethered_rigid_fiber_in_shear_keeps_its_pivot_at_every_level():
    """A rigid fiber tethered at its first bead in simple shear turns about it (FTS, body-frame and direct paths
    agree to 1e-11); the pivot stays put to the integration error (1e-7 at rtol 1e-8 over 10 time units)."""
    n = 4
    model, state = rigid_fiber(straight_positions(n, BOND), bead_radius=A, viscosity=ETA, flow=jf.simple_shear(1.0))
    turned = RigidState(state.center, jnp.asarray([np.cos(0.3), 0, 0, np.sin(0.3)]))
    model = hold_ends(model, turned, last="tethered")
    np.testing.assert_allclose(model.response(turned).velocity, model.direct_response(turned).velocity, rtol=1e-11)
    sol = jf.simulate(model, turned, np.linspace(0.0, 10.0, 3), rtol=1e-8, atol=1e-10)
    pivot = np.asarray(jax.vmap(model.bead_positions)(sol.ys))[:, -1]
    np.testing.assert_allclose(pivot, np.broadcast_to(pivot[0], pivot.shape), atol=1e-7)
    assert np.linalg.norm(np.asarray(sol.ys.center[-1] - sol.ys.center[0])) > 0.1  # it turned about the pivot


def test_rigid_fiber_takes_one_tether():
    model, state = rigid_fiber(straight_positions(3, BOND), bead_radius=A, viscosity=ETA)
    with pytest.raises(ValueError, match="one tethered end"):
        hold_ends(model, state, first="tethered", last="tethered")
    with pytest.raises(ValueError, match="one tethered end"):
        hold_ends(model, state, first="clamped")
