"""Hard cases stay numerically stable: stiff bonds, folding fibers, compressed beads, long fibers, zero shear,
float32, failures.

Each test asserts a property that a numerical failure would break (bond lengths, distances, periods, norms,
positive definiteness, reported status), not only that the run ends. The long flexible-fiber (N = 100) checks
that need the FT and FTS mobilities over 20 rotation periods are `slow` (minutes to hours on a 2-core CPU, see
each docstring); the default run covers every level with cheaper checks of the same properties. The rigid
N = 100 chain runs its 20 periods at every level in the default run (its body-frame response is solved once).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.dynamics._build import flexible_fiber, rigid_fiber
from jaxfiber.geometry._quaternion import from_rotation_vector, multiply, rotate
from jaxfiber.geometry._shapes import frames_along_bonds, straight_positions
from jaxfiber.geometry._states import FiberState, RigidState
from jaxfiber.integrate import last_finite_index, result_message, simulate

A = 1.0
LEVELS = ("free_drain", "ft", "fts")


def _rotation_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _bond_strains(positions, rest_length=2 * A):
    """`(n_save, N-1)` relative bond-length deviations of a trajectory of positions `(n_save, N, 3)`."""
    x = np.asarray(positions)
    return np.linalg.norm(x[:, 1:] - x[:, :-1], axis=-1) / rest_length - 1


def _min_non_neighbour_distance(positions):
    """Smallest centre distance over saved times and bead pairs with |i − j| ≥ 2 (the excluded-volume pairs)."""
    x = np.asarray(positions)
    n = x.shape[1]
    idx = np.arange(n)
    far = np.abs(idx[:, None] - idx[None, :]) >= 2
    d = np.linalg.norm(x[:, :, None] - x[:, None, :], axis=-1)
    return float(np.where(far, d, np.inf).min())


# ------------------------------------------------------------------------------------------------------------
# Touching and compressed beads


@pytest.mark.parametrize("gap", [0.0, -0.05, -0.2])
@pytest.mark.parametrize("level", LEVELS)
def test_touching_and_compressed_chains_keep_positive_definite_mobility(level, gap):
    """Chains with gap 0 and overlapping beads (gap < 0): SPD mobility, finite solves, finite dynamics."""
    n = 8
    x = straight_positions(n, 2 * A + gap) + np.random.default_rng(0).normal(size=(n, 3)) * 0.01
    hydro = {"free_drain": jf.FreeDrain(), "ft": jf.ForceTorque(), "fts": jf.ForceTorqueStresslet()}[level]
    m = np.asarray(hydro.matrix(jnp.asarray(x), jnp.asarray(A), jnp.asarray(1.0)))
    np.testing.assert_allclose(m, m.T, atol=1e-15 * np.abs(m).max())
    assert np.linalg.eigvalsh(m).min() > 1e-6 * np.abs(m).max()
    res = jf.solve_mobility(
        x,
        np.ones((n, 3)),
        np.ones((n, 3)),
        bead_radius=A,
        viscosity=1.0,
        velocity_gradient=jf.simple_shear(1.0),
        hydrodynamics=level,
    )
    assert all(np.all(np.isfinite(np.asarray(v))) for v in (res.velocities, res.angular_velocities, res.stresslets))
    model, rest = flexible_fiber(
        x,
        bead_radius=A,
        viscosity=1.0,
        stretch_stiffness=100.0,
        bend_stiffness=10.0,
        twist_stiffness=10.0,
        flow=jf.simple_shear(1.0),
        hydrodynamics=level,
    )
    d = model.dynamics(rest)
    assert np.all(np.isfinite(np.asarray(d.velocities))) and np.all(np.isfinite(np.asarray(d.stresslets)))


# ------------------------------------------------------------------------------------------------------------
# Very stiff stretching

STIFF_RATIOS = (1e4, 1e5, 1e6)


def test_very_stiff_stretching_implicit_solver_keeps_bond_lengths():
    """k_s a²/k_b = 1e4, 1e5, 1e6 (k_b = 100 ηγ̇a³, 5 beads in shear, free drain, 10 strain units).

    Implicit `kvaerno5` (rtol 1e-6): every run succeeds in a bounded number of steps (measured 33–46, limit
    200) and the bonds carry only the quasi-static viscous tension: the saved bond strain is ∝ 1/k_s (strain·ratio
    the same within 5%: measured 0.271 at every ratio), hence ≤ 1e-6 at 1e6 (measured 2.7e-7). One compiled
    program serves all three stiffnesses (values only change). The explicit `tsit5` at 1e6 stops at `max_steps`
    with a message that points to the implicit solvers, keeping the states before (here the initial one).

    Tolerances: at rtol 1e-7 and below kvaerno5 reaches max_steps at 1e6 (round-off in the error estimate
    exceeds the tolerance), and k_b = 1000 (k_s = 1e9) does too at rtol 1e-6.
    """
    n, kb = 5, 100.0
    x = straight_positions(n, 2 * A) @ _rotation_z(0.5).T
    ts = jnp.linspace(0, 10.0, 11)
    scaled = []
    for ratio in STIFF_RATIOS:
        model, rest = flexible_fiber(
            x,
            bead_radius=A,
            viscosity=1.0,
            stretch_stiffness=ratio * kb / A**2,
            bend_stiffness=kb,
            twist_stiffness=kb,
            flow=jf.simple_shear(1.0),
            hydrodynamics="free_drain",
        )
        sol = simulate(model, rest, ts, solver="kvaerno5", rtol=1e-6, atol=1e-8, max_steps=2000)
        ok, msg = result_message(sol)
        assert ok, (ratio, msg)
        assert int(sol.num_steps) < 200, (ratio, int(sol.num_steps))
        strain = np.abs(_bond_strains(sol.ys.positions)).max()
        assert strain > 0
        scaled.append(strain * ratio)
    np.testing.assert_allclose(scaled, scaled[0], rtol=0.05)
    assert scaled[-1] / STIFF_RATIOS[-1] < 1e-6
    # the explicit solver at the stiffest setting: a clear report, never a silent NaN
    sol_e = simulate(model, rest, ts, solver="tsit5", rtol=1e-6, atol=1e-8, max_steps=2000)
    ok_e, msg_e = result_message(sol_e)
    if not ok_e:
        assert "max_steps" in msg_e and "implicit solver for a stiff fiber" in msg_e, msg_e
        k = last_finite_index(sol_e)
        assert k >= 0
        np.testing.assert_array_equal(sol_e.ys.positions[0], rest.positions)
    else:
        assert np.all(np.isfinite(np.asarray(sol_e.ys.positions)))


# ------------------------------------------------------------------------------------------------------------
# Highly flexible fibers folding with and without excluded volume


def _folding_run(excluded_volume_stiffness):
    """A highly flexible fiber (16 beads, k_b = 10 ηγ̇a³, k_s = 1000 ηγ̇a, FT) in shear for 50 strain units.

    Started 0.1 rad from the flow axis with a small in-plane wave, it buckles and folds (S shapes and snake
    turns, coiling back over itself) in the shear plane.
    """
    n = 16
    rest = straight_positions(n, 2 * A)
    s = np.linspace(-1, 1, n)
    wave = np.stack([0 * s, 0.05 * np.sin(1.5 * np.pi * s), 0 * s], axis=1)
    x0 = (rest + wave) @ _rotation_z(0.1).T
    model, _ = flexible_fiber(
        rest,
        bead_radius=A,
        viscosity=1.0,
        stretch_stiffness=1000.0,
        bend_stiffness=10.0,
        twist_stiffness=10.0,
        flow=jf.simple_shear(1.0),
        hydrodynamics="ft",
        excluded_volume_stiffness=excluded_volume_stiffness,
    )
    start = FiberState(jnp.asarray(x0), jnp.asarray(frames_along_bonds(x0)))
    sol = simulate(model, start, jnp.linspace(0, 50.0, 201), rtol=1e-6, atol=1e-8)
    ok, msg = result_message(sol)
    assert ok, msg
    return sol


def test_folding_flexible_fiber_with_excluded_volume_does_not_pass_through_itself():
    """Excluded volume on: non-neighbour beads (|i − j| ≥ 2) stay > 0.7·2a apart at every save (measured
    0.80·2a); the same run without it brings beads almost onto each other (< 0.25·2a, measured 0.07·2a), so
    the check can fail. Bonds stay within 10% of 2a in both (measured 5%)."""
    with_ev = _folding_run(100.0)
    without = _folding_run(None)
    d_with = _min_non_neighbour_distance(with_ev.ys.positions)
    d_without = _min_non_neighbour_distance(without.ys.positions)
    assert d_with > 0.7 * 2 * A, d_with
    assert d_without < 0.25 * 2 * A, d_without
    for sol in (with_ev, without):
        assert np.abs(_bond_strains(sol.ys.positions)).max() < 0.1


# ------------------------------------------------------------------------------------------------------------
# Long fibers (N = 100)

N_LONG = 100
PERIODS = 20


def _jeffery_b(level):
    """Jeffery's B of the rigid N = 100 chain at `level`, from (ω − Ω∞)_z = Bγ̇/2 at p = e_x (γ̇ = 1)."""
    x = straight_positions(N_LONG, 2 * A)
    r = jf.rigid_body_response(
        x, bead_radius=A, viscosity=1.0, velocity_gradient=jf.simple_shear(1.0), hydrodynamics=level
    )
    return 2 * (float(r.angular_velocity[2]) + 0.5)


@pytest.mark.parametrize("level", LEVELS)
def test_long_rigid_chain_rotates_by_jefferys_law_at_every_level(level):
    """N = 100 rigid chain: at every level its angular velocity is ω = Ω∞ + B p × (E∞·p) with one B for five
    orientations in and out of the shear plane (1e-9 γ̇), so its orbits are Jeffery orbits of period
    γ̇T = 2π(r_e + 1/r_e), r_e² = (1 + B)/(1 − B). Free drain: B = (N² − 1)/(N² + 3) (1e-12).

    With this, the 20-period run below (every level) tests the integrator
    on the same Jeffery dynamics that every level has, only B differs."""
    model, state = rigid_fiber(
        straight_positions(N_LONG, 2 * A), bead_radius=A, viscosity=1.0, flow=jf.simple_shear(1.0), hydrodynamics=level
    )
    b = _jeffery_b(level)
    assert 0.99 < b < 1
    if level == "free_drain":
        np.testing.assert_allclose(b, (N_LONG**2 - 1) / (N_LONG**2 + 3), rtol=1e-12)
    rotations = jnp.asarray([[0, 0, 0.0], [0, 0, 0.3], [0, 0, -1.2], [0.4, -0.7, 0.2], [1.1, 0.5, -0.3]])
    q = from_rotation_vector(rotations)
    # the direct mobility solve at each orientation (not the body-frame map, which is equivariant by construction)
    omega = eqx.filter_jit(jax.vmap(lambda qq: model.direct_response(RigidState(state.center, qq)).angular_velocity))(q)
    p = np.asarray(rotate(q, jnp.asarray([1.0, 0, 0])))
    e = np.asarray(jf.simple_shear(1.0).strain_rate)
    expected = np.array([0, 0, -0.5]) + b * np.cross(p, p @ e.T)
    np.testing.assert_allclose(np.asarray(omega), expected, atol=1e-9)


def _jeffery_periods(level, periods=PERIODS):
    """Successive full-revolution periods of the rigid N = 100 chain tumbling in the shear plane.

    Periods are read off the Jeffery phase ψ = atan2(−r_e sin φ, cos φ) (unwrapped), which advances
    uniformly, 2π per period: the times where ψ − ψ(0) crosses 2πk, by linear interpolation between saves
    (100 per period). Returns (periods γ̇T_k, expected γ̇T, largest |‖q‖ − 1|, solution).
    """
    b = _jeffery_b(level)
    r_e = np.sqrt((1 + b) / (1 - b))
    expected = 2 * np.pi * (r_e + 1 / r_e)
    model, state = rigid_fiber(
        straight_positions(N_LONG, 2 * A), bead_radius=A, viscosity=1.0, flow=jf.simple_shear(1.0), hydrodynamics=level
    )
    start = RigidState(state.center, from_rotation_vector(jnp.asarray([0.0, 0.0, 0.3])))
    ts = np.linspace(0, (periods + 0.5) * expected, 100 * periods + 51)
    sol = simulate(model, start, jnp.asarray(ts), rtol=1e-8, atol=1e-10, max_steps=200_000)
    ok, msg = result_message(sol)
    assert ok, msg
    q = np.asarray(sol.ys.orientation)
    p = np.asarray(rotate(sol.ys.orientation, jnp.asarray([1.0, 0, 0])))
    phi = np.arctan2(p[:, 1], p[:, 0])
    psi = np.unwrap(np.arctan2(-r_e * np.sin(phi), np.cos(phi)))
    psi = psi - psi[0]
    assert np.all(np.diff(psi) > 0)
    crossings = np.interp(2 * np.pi * np.arange(1, periods + 1), psi, ts)
    measured = np.diff(np.concatenate([[0.0], crossings]))
    return measured, expected, float(np.abs(np.linalg.norm(q, axis=1) - 1).max()), sol


def _assert_no_period_drift(level):
    measured, expected, q_drift, sol = _jeffery_periods(level)
    assert measured.size == PERIODS
    # each period against the Jeffery law and the spread of all of them (first vs last included): no drift
    np.testing.assert_allclose(measured, expected, rtol=1e-6)
    np.testing.assert_allclose(measured, measured[0], rtol=1e-6)
    assert (measured.max() - measured.min()) / expected < 1e-6
    assert q_drift < 1e-6, q_drift
    # the bead chain stays rigid at every save: bonds at 2a (the state is a centre and a quaternion)
    model, _ = rigid_fiber(straight_positions(N_LONG, 2 * A), bead_radius=A, viscosity=1.0, hydrodynamics=level)
    assert np.abs(_bond_strains(jax.vmap(model.bead_positions)(sol.ys))).max() < 1e-12


@pytest.mark.parametrize("level", LEVELS)
def test_long_rigid_chain_keeps_its_jeffery_period_for_20_periods(level):
    """N = 100 rigid chain tumbling in the shear plane for 20 Jeffery periods at every level (γ̇T = 444.4, 405.2,
    428.4 at free drain, FT, FTS; ~8500 strain units; tsit5 rtol 1e-8, ~5700 steps): every period matches
    2π(r_e + 1/r_e) with the r_e of the level's measured B, and the first period, to 1e-6 (measured: within
    9e-8 of the law, spread ≤ 2e-8), the orientation quaternion keeps unit norm to 1e-6 (measured 1.2e-7; at the
    default rtol 1e-6 it drifts ~4e-5, harmless: the models normalise it), and bonds stay at 2a to 1e-12.

    Cheap at FT and FTS too (~9 s each on a 2-core CPU, like free drain): the rigid model solves the mobility
    once in its body frame and turns that response with the body at each right-hand side (`BodyFrameResponse`:
    ~0.1 ms per evaluation instead of a 600² / 1100² assembly and solve)."""
    _assert_no_period_drift(level)


def _soft_chain_in_pure_rotation(level):
    """A soft N = 100 chain (k_b = ηwa³, k_s = 4ηw a, straight) in the pure rotation u = w e_z × x, w = 1."""
    flow = jf.LinearFlow(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    return flexible_fiber(
        straight_positions(N_LONG, 2 * A),
        bead_radius=A,
        viscosity=1.0,
        stretch_stiffness=4.0,
        bend_stiffness=1.0,
        twist_stiffness=1 / 1.3,
        flow=flow,
        hydrodynamics=level,
    )


def _rotating_run(level, periods):
    """A soft N = 100 chain (k_b = ηwa³) centred on the axis of a pure rotation (w = 1, no strain).

    The exact motion is rigid co-rotation with zero elastic and hydrodynamic forces at every level: bond
    lengths, quaternion norms and the rotation period 2π/w are exact, so anything else is numerical drift
    (tsit5 rtol 1e-8; the soft bonds barely resist a drift in length). Returns (solution, model).
    """
    model, rest = _soft_chain_in_pure_rotation(level)
    ts = jnp.linspace(0, periods * 2 * np.pi, 8 * periods + 1)
    sol = simulate(model, rest, ts, rtol=1e-8, atol=1e-10, max_steps=100_000)
    ok, msg = result_message(sol)
    assert ok, msg
    return sol, model


def _assert_rigid_corotation(sol, model, periods):
    x = np.asarray(sol.ys.positions)
    t = np.asarray(sol.ts)
    end_to_end = x[:, -1] - x[:, 0]
    angle = np.unwrap(np.arctan2(end_to_end[:, 1], end_to_end[:, 0]))
    np.testing.assert_allclose(angle, t, atol=1e-7)  # period 2π/w, no phase drift (measured 5e-8 at 20)
    bond_drift = np.abs(_bond_strains(x)).max()
    q_drift = np.abs(np.linalg.norm(np.asarray(sol.ys.orientations), axis=-1) - 1).max()
    # measured ~4e-9 and ~1.6e-9 per period (free drain, FT)
    assert bond_drift < 1e-8 * periods, bond_drift
    assert q_drift < 1e-8 * periods, q_drift
    g = jax.vmap(model.non_slip.residual)(sol.ys.positions, sol.ys.orientations)
    assert float(jnp.abs(g).max()) < 1e-7


@pytest.mark.parametrize("level", LEVELS)
def test_long_flexible_chain_in_pure_rotation_has_no_spurious_motion(level):
    """N = 100 flexible chain rotated 0.7 rad and spun with the fluid: at every level the model's velocities
    are exactly the rigid co-rotation (1e-10 of the fastest bead), with vanishing elastic and constraint
    forces: nothing at N = 100 (not the 1100² FTS solve either) feeds a drift."""
    model, rest = _soft_chain_in_pure_rotation(level)
    turn = from_rotation_vector(jnp.asarray([0.0, 0.0, 0.7]))
    state = FiberState(
        rest.positions @ jnp.asarray(_rotation_z(0.7)).T,
        multiply(jnp.broadcast_to(turn, rest.orientations.shape), rest.orientations),
    )
    d = eqx.filter_jit(lambda m, st: m.dynamics(st))(model, state)
    w = np.array([0.0, 0.0, 1.0])
    v_expected = np.cross(w, np.asarray(state.positions))
    scale = np.abs(v_expected).max()
    np.testing.assert_allclose(d.velocities, v_expected, atol=1e-10 * scale)
    np.testing.assert_allclose(d.angular_velocities, np.broadcast_to(w, (N_LONG, 3)), atol=1e-10)
    for name in d.forces:
        assert float(jnp.abs(d.forces[name]).max()) < 1e-8, name


@pytest.mark.parametrize("level", ["free_drain", "ft", pytest.param("fts", marks=pytest.mark.slow)])
def test_long_flexible_chain_keeps_bonds_norms_and_period_over_20_rotations(level):
    """N = 100 flexible chain co-rotating for 20 periods (~1500 steps, ~9000 vector-field evaluations): end-to-end
    angle = wt (1e-7 rad), bond lengths and quaternion norms within 2e-8, non-slip residual < 1e-7. With the
    structured constraint solve (`solve_constrained`) this took 67 s at free drain, 172 s at FT and 366 s at FTS on
    2 cores at a load of ~5 (before it: ~5 min at free drain, ~1.5 h at FTS). FTS is `slow` (6 min; its
    per-evaluation path at N = 100 is checked by the pure-rotation test above, the long run by FT's)."""
    sol, model = _rotating_run(level, PERIODS)
    _assert_rigid_corotation(sol, model, PERIODS)


# ------------------------------------------------------------------------------------------------------------
# Zero shear, float32, failures


def test_zero_shear_rate_runs_and_keeps_the_rest_state():
    """Simple shear at rate 0: a straight fiber does not move (1e-12) and the solver reports success."""
    model, rest = flexible_fiber(
        straight_positions(5, 2 * A),
        bead_radius=A,
        viscosity=1.0,
        stretch_stiffness=100.0,
        bend_stiffness=10.0,
        twist_stiffness=10.0,
        flow=jf.simple_shear(0.0),
        hydrodynamics="fts",
    )
    sol = simulate(model, rest, jnp.linspace(0, 10.0, 3))
    assert result_message(sol)[0]
    np.testing.assert_allclose(sol.ys.positions[-1], rest.positions, atol=1e-12)
    np.testing.assert_allclose(sol.ys.orientations[-1], rest.orientations, atol=1e-12)


def test_float32_state_runs_with_accuracy_warning():
    """float32 in → float32 out, a warning about tolerances below float32 precision, and a finite trajectory
    that follows the float64 one to float32 accuracy (1e-4 of the fiber size)."""
    x = straight_positions(4, 2 * A) @ _rotation_z(0.3).T

    def run(dtype, rtol):
        model, rest = flexible_fiber(
            x,
            bead_radius=A,
            viscosity=1.0,
            stretch_stiffness=40.0,
            bend_stiffness=10.0,
            twist_stiffness=10.0,
            flow=jf.simple_shear(1.0, dtype=dtype),
            hydrodynamics="ft",
            dtype=dtype,
        )
        assert rest.positions.dtype == dtype
        return simulate(model, rest, jnp.linspace(0, 2.0, 3, dtype=dtype), rtol=rtol, atol=1e-8)

    with pytest.warns(UserWarning, match="float32"):
        sol = run(jnp.float32, 1e-8)
    assert sol.ys.positions.dtype == jnp.float32
    assert result_message(sol)[0]
    reference = run(jnp.float64, 1e-10)
    np.testing.assert_allclose(sol.ys.positions, reference.ys.positions, atol=1e-4 * 6 * A)


def test_absurd_fixed_time_step_fails_with_a_message_and_keeps_earlier_states():
    """Euler with dt far above the stability limit: the state blows up, the run says so, early saves kept."""
    x = straight_positions(5, 2 * A)
    bent = x + np.array([0.0, 0.3, 0.0]) * np.cos(np.linspace(0, np.pi, 5))[:, None]
    model, _ = flexible_fiber(
        x,
        bead_radius=A,
        viscosity=1.0,
        stretch_stiffness=1e4,
        bend_stiffness=1e3,
        twist_stiffness=1e3,
        hydrodynamics="free_drain",
    )
    start = FiberState(jnp.asarray(bent), jnp.asarray(frames_along_bonds(bent)))
    ts = jnp.linspace(0, 200.0, 11)
    sol = simulate(model, start, ts, solver="euler", dt0=1.0, max_steps=1000)
    ok, msg = result_message(sol)
    assert not ok and ("non-finite" in msg or "step" in msg), msg
    k = last_finite_index(sol)
    assert k >= 0
    np.testing.assert_allclose(sol.ys.positions[0], start.positions)


def test_non_finite_input_is_rejected_with_the_bad_entry_named():
    x = straight_positions(4, 2 * A)
    x[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"non-finite.*\[2, 1\]"):
        jf.solve_mobility(x, bead_radius=A, viscosity=1.0, hydrodynamics="ft")
