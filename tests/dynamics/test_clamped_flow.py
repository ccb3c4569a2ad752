r"""A filament clamped at its base in a flow against the linear Euler–Bernoulli beam, and its stability at large load.

The filament stands along $+y$ from its clamped first bead at the origin in simple shear $u = \dot\gamma\,y\,e_x$
(the clamp sits where the flow vanishes, so the drag grows along it; the scene `clamped_flow`). The code has linear
flows only, so this shear takes the place of a uniform stream: what the beam sees is a set of per-bead drag forces
and torques, whatever their profile.

**Statics without time stepping.** At the steady state every bead is at rest, so the fluid's force and torque on
each bead are those of the filament *held still* in the flow, $f^{drag}(x) = M_{eff}^{-1}(u^{bg} + u^\infty)$ at the
level's own effective mobility (`linear_response`; $u^{bg}$ the flow through the stresslets at FTS), and the state
solves $f^{el} + f^{drag} + J^T\lambda = 0$, $g = 0$. `steady_state` solves that by chord iterations on the KKT
matrix of the elastic stiffness and the constraint Jacobian at the straight start, the drag recomputed at every
iterate; the model's own `dynamics` there must be at rest (checked), and the beam is integrated against the
hydrodynamic forces and torques that `dynamics` reports there.

**Beam.** Lengths from the clamped bead's centre: bead $j$ at $s_j = j\,b$ ($b = 2a$, touching beads), $L = (N-1)b$,
$B = k_b b$. The loads are point loads at the bead centres (bead 0's goes into the clamp): a force $F_j$ along $x$
and a couple $C_j$ about $z$, so $B u'' = \sum_{s_j > s}[(s_j - s)F_j - C_j]$ with $u(0) = u'(0) = 0$, i.e.
$u(s) = \sum_j [F_j\,G_F(s, s_j) - C_j\,G_C(s, s_j)]/B$ with the cantilever's Green's functions
$G_F = s^2(3s_j - s)/6$, $G_C = s^2/2$ for $s \le s_j$ and $G_F = s_j^2(3s - s_j)/6$, $G_C = s_j(2s - s_j)/2$ beyond.

**Tolerance.** The discrete chain is not the continuum beam: under one tip force it deflects by exactly
$1 - 1/(4M^2)$ of it ($M = N - 1$ bonds; `tests/dynamics/test_ends.py`), and under these distributed loads by
$1 - c/M^2$ with $c \approx 0.29$ (free drain) and $0.27$ (FTS), measured; so every bead's deflection must match the
beam's within $0.5/M^2$ of the tip deflection, and the error must fall at second order in $N$ (free drain, N = 8 →
16). The load is set so that the tip deflects by $10^{-4} L$: geometric nonlinearity (bond stretching by the
transverse displacement, the drag's dependence on the deflected shape) enters at that relative size.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.dynamics import flexible_fiber, hold_ends
from jaxfiber.geometry import FiberState, conjugate, from_rotation_vector, multiply, to_rotation_vector
from jaxfiber.integrate import result_message

A, ETA, BOND = 1.0, 1.0, 2.0
KS, KB, KT = 80.0, 20.0, 20.0  # the PSM ratio k_s = 4 k_b / a²
SMALL_DEFLECTION = 1e-4  # tip deflection / L of the small-load tests
DISCRETE_COEFFICIENT = 0.5  # bound on (beam - chain) / tip deflection, times M²
REST_RTOL = 1e-6  # bead velocities at the steady state / γ̇L
CLAMP_ATOL = 1e-10  # held centre (length) and orientation (rad)


def clamped_filament(n, shear_rate, level):
    """`n` touching beads standing along +y from the origin, first bead clamped, in simple shear."""
    x = np.zeros((n, 3))
    x[:, 1] = BOND * np.arange(n)
    model, rest = flexible_fiber(
        x,
        bead_radius=A,
        viscosity=ETA,
        stretch_stiffness=KS,
        bend_stiffness=KB,
        twist_stiffness=KT,
        hydrodynamics=level,
        flow=jf.simple_shear(shear_rate),
    )
    return hold_ends(model, rest, first="clamped"), rest


def small_shear_rate(n):
    """The shear rate whose free-drain load q(s) = 6πηa γ̇ s / b bends the tip by SMALL_DEFLECTION · L
    (continuum estimate δ = 11 q' L⁵ / (120 B), q' = 6πηa γ̇ / b)."""
    length, stiffness = (n - 1) * BOND, KB * BOND
    return SMALL_DEFLECTION * length * 120 * stiffness * BOND / (11 * 6 * np.pi * ETA * A * length**5)


def _displaced(state, z):
    n = state.positions.shape[0]
    turn = from_rotation_vector(z[3 * n :].reshape(n, 3))
    return FiberState(state.positions + z[: 3 * n].reshape(n, 3), multiply(turn, state.orientations))


def _rows(model, state):
    rows = model._constraint_rows(state.positions, state.orientations)
    return jnp.concatenate([r[1] for r in rows]), jnp.concatenate([r[2] for r in rows])


def _held_still_drag(model, state):
    """Generalized force `(6N,)` of the fluid on the beads held at rest at `state` (force, force·length)."""
    x = state.positions
    n, dtype = x.shape[0], x.dtype
    flow = model.flow.astype(dtype)
    response = model.hydrodynamics.linear_response(x, flow, model.bead_radius, model.viscosity)
    imposed = jnp.concatenate([flow.velocity(x).reshape(-1), jnp.tile(flow.angular_velocity, n)])
    return jnp.linalg.solve(response.m_eff, response.velocities(jnp.zeros(6 * n, dtype)) + imposed)


@eqx.filter_jit
def steady_state(model, state, iterations=8):
    """The steady state near `state` (module docstring) and the model's `dynamics` there."""
    n = state.positions.shape[0]
    z0 = jnp.zeros(6 * n, state.positions.dtype)
    stiffness = jax.jacfwd(lambda z: model.elastic_forces(_displaced(state, z)))(z0)
    _, jac0 = _rows(model, state)
    m = jac0.shape[0]
    kkt = jnp.block([[stiffness, jac0.T], [jac0, jnp.zeros((m, m), jac0.dtype)]])

    def residual(zl):
        s = _displaced(state, zl[: 6 * n])
        g, jac = _rows(model, s)
        return jnp.concatenate([model.elastic_forces(s) + _held_still_drag(model, s) + jac.T @ zl[6 * n :], g])

    zl = jax.lax.fori_loop(
        0, iterations, lambda _, zl: zl - jnp.linalg.solve(kkt, residual(zl)), jnp.zeros(6 * n + m, z0.dtype)
    )
    final = _displaced(state, zl[: 6 * n])
    return final, model.dynamics(final)


def beam_deflection(s, force, couple, stiffness):
    """Linear cantilever clamped at s = 0: deflection along x at `s` under point forces `force` (along x) and
    couples `couple` (about z) at `s` (module docstring)."""
    u = np.zeros_like(s)
    for sj, f, c in zip(s, force, couple, strict=True):
        g_force = np.where(s <= sj, s**2 * (3 * sj - s) / 6, sj**2 * (3 * s - sj) / 6)
        g_couple = np.where(s <= sj, s**2 / 2, sj * (2 * s - sj) / 2)
        u += (f * g_force - c * g_couple) / stiffness
    return u


def _static_shape_against_beam(n, level):
    """(steady state, its dynamics, relative error per bead of the chain against the beam, shear rate)."""
    rate = small_shear_rate(n)
    model, rest = clamped_filament(n, rate, level)
    state, d = steady_state(model, rest)
    length = (n - 1) * BOND
    # the model's own dynamics is at rest there (to round-off: bead velocities ~1e-14 against γ̇L ~ 1e-6)
    assert float(jnp.max(jnp.abs(d.velocities))) < REST_RTOL * rate * length
    assert float(jnp.max(jnp.abs(d.angular_velocities))) < REST_RTOL * rate
    s = BOND * np.arange(n)
    force, couple = np.asarray(d.hydrodynamic_forces[:, 0]), np.asarray(d.hydrodynamic_torques[:, 2])
    beam = beam_deflection(s, force, couple, KB * BOND)
    chain = np.asarray(state.positions[:, 0])
    np.testing.assert_allclose(beam[-1] / length, SMALL_DEFLECTION, rtol=0.6)  # the load is as small as meant
    return state, d, (chain - beam) / beam[-1], rate


def test_free_drain_static_shape_is_the_beam_under_stokes_drag():
    """Free drain: the fluid's load on the still filament is the Stokes drag of each bead, 6πηa γ̇ s_j along x and
    8πηa³ Ω^∞ = -4πηa³ γ̇ about z; the chain's shape is the beam's under it within 0.5/M² of the tip deflection,
    and the difference falls at second order (N = 8 → 16; measured -0.29/M² at the tip)."""
    tip_errors = []
    for n in (8, 16):
        state, d, error, rate = _static_shape_against_beam(n, "free_drain")
        s = BOND * np.arange(n)
        drag = 6 * np.pi * ETA * A * rate * s
        # the drag where the beads are (deflected by 1e-4 L, so the flow there differs by as much)
        np.testing.assert_allclose(d.hydrodynamic_forces[1:, 0], drag[1:], rtol=1e-3)
        np.testing.assert_allclose(d.hydrodynamic_torques[:, 2], -4 * np.pi * ETA * A**3 * rate, rtol=1e-8)
        assert float(jnp.max(jnp.abs(d.hydrodynamic_forces[:, 1:]))) < 1e-3 * drag[-1]
        m = n - 1
        assert np.max(np.abs(error)) < DISCRETE_COEFFICIENT / m**2, (n, error)
        tip_errors.append(error[-1])
        # the clamp takes the whole load: reaction force and moment balance the drag
        reaction = d.forces["ends"][0]
        np.testing.assert_allclose(reaction[0], -float(jnp.sum(d.hydrodynamic_forces[:, 0])), rtol=1e-8)
        arm = np.asarray(state.positions - state.positions[0])
        moment = np.sum(np.cross(arm, np.asarray(d.hydrodynamic_forces)), axis=0)
        moment += np.asarray(jnp.sum(d.hydrodynamic_torques, axis=0))
        np.testing.assert_allclose(d.torques["ends"][0, 2], -moment[2], rtol=1e-8)
    order = np.log(tip_errors[0] / tip_errors[1]) / np.log(15 / 7)
    assert 1.8 < order < 2.2, (tip_errors, order)


def test_fts_static_shape_is_the_beam_under_the_grand_mobility_drag():
    """FTS: the drag on the still filament is what the grand mobility gives a straight filament held in the flow
    (solved independently with `jf.solve_mobility`: the forces and torques that make every bead's velocity and
    angular velocity zero), smaller in total than free drain's (hydrodynamic shielding); the chain's shape is the
    beam's under the drag that its own dynamics reports, within 0.5/M² of the tip deflection."""
    n = 10
    state, d, error, rate = _static_shape_against_beam(n, "fts")
    assert np.max(np.abs(error)) < DISCRETE_COEFFICIENT / (n - 1) ** 2, error
    x = np.zeros((n, 3))
    x[:, 1] = BOND * np.arange(n)

    def still(ft):
        r = jf.solve_mobility(
            x,
            forces=ft[: 3 * n].reshape(n, 3),
            torques=ft[3 * n :].reshape(n, 3),
            bead_radius=A,
            viscosity=ETA,
            velocity_gradient=jf.simple_shear(rate),
            hydrodynamics="fts",
        )
        return jnp.concatenate([r.velocities.reshape(-1), r.angular_velocities.reshape(-1)])

    zero = jnp.zeros(6 * n)
    held = -jnp.linalg.solve(jax.jacfwd(still)(zero), still(zero))  # what holds each bead still
    drag_force, drag_torque = -held[: 3 * n].reshape(n, 3), -held[3 * n :].reshape(n, 3)
    scale = float(jnp.max(jnp.abs(drag_force)))
    np.testing.assert_allclose(d.hydrodynamic_forces, drag_force, atol=1e-3 * scale)  # deflection 1e-4 L
    np.testing.assert_allclose(d.hydrodynamic_torques, drag_torque, atol=1e-3 * scale * A)
    free_drain_total = 6 * np.pi * ETA * A * rate * BOND * np.sum(np.arange(n))
    assert 0.2 * free_drain_total < float(jnp.sum(drag_force[:, 0])) < 0.8 * free_drain_total


@pytest.mark.parametrize("level", ["free_drain", "fts"])
def test_large_load_bends_far_and_stays_stable(level):
    """2·10⁴ × the small load (the linear beam would put the tip 2 L downstream): from straight, the filament bends over
    downstream to a steady shape within a few relaxation times (τ ≈ 730 at free drain); the solve succeeds, the state
    is finite, bonds stay within 1 % of 2a, the clamp's centre and orientation stay put to 1e-10, and the tip
    settles (its last move is under 1 % of its total)."""
    n = 8
    length = (n - 1) * BOND
    rate = 2e4 * small_shear_rate(n)
    model, rest = clamped_filament(n, rate, level)
    sol = jf.simulate(model, rest, np.linspace(0.0, 3000.0, 7), max_steps=40_000)
    ok, message = result_message(sol)
    assert ok, message
    x = np.asarray(sol.ys.positions)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(np.asarray(sol.ys.orientations)))
    np.testing.assert_allclose(x[:, 0], np.zeros_like(x[:, 0]), atol=CLAMP_ATOL)
    q0 = sol.ys.orientations[:, 0]
    turn = to_rotation_vector(multiply(q0, conjugate(jnp.broadcast_to(rest.orientations[0], q0.shape))))
    assert float(jnp.max(jnp.abs(turn))) < CLAMP_ATOL
    bonds = np.linalg.norm(np.diff(x, axis=1), axis=2)
    assert np.max(np.abs(bonds / BOND - 1)) < 1e-2
    tip = x[:, -1]
    assert tip[-1, 0] > 0.4 * length and tip[-1, 1] < 0.9 * length  # bent far over downstream, not linear
    moves = np.linalg.norm(np.diff(tip, axis=0), axis=1)
    assert moves[-1] < 1e-2 * np.linalg.norm(tip[-1] - tip[0]), moves
