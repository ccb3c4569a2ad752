"""The stiff path (`solver="stiff"`, `jaxfiber.integrate.StiffESDIRK`) and `solver="auto"`.

A PSM chain of touching beads in simple shear (γ̇ = η = a = 1) from the flexible study's perturbed start, at
$E^* = E/(\\eta\\dot\\gamma)$ from 1e3 to 1e7: steps that do not grow with the stiffness, agreement with an
independent explicit reference, saved states on the slow manifold (quasi-static bond strain ∝ 1/E*), gradients
against central finite differences, a vmapped stiffness sweep with a status per member, and the hard case of a
30-bead chain with k_s a²/k_b = 1e6.
"""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.apps.study._chain import flexible_model, perturbed_initial_state, psm_springs
from jaxfiber.integrate import STIFF_RATIO, choose_solver, simulate


def _chain(n, e, level="free_drain"):
    rest, y0 = perturbed_initial_state(n)
    model, _ = flexible_model(rest, level, e)
    return model, y0


def _bond_strain(positions):
    """Largest |bond length / 2a − 1| of each saved state (touching beads, a = 1)."""
    return np.abs(np.linalg.norm(np.diff(np.asarray(positions), axis=-2), axis=-1) / 2 - 1).max(axis=-1)


TS = np.linspace(0.0, 8.0, 9)


def test_steps_do_not_grow_with_stiffness_and_states_stay_quasi_static():
    """6 beads, free drain, 8 strain units: 1e4 → 1e7 in E* costs at most 2× the steps (issue 12's bound; measured
    39 → 61, 1.56×: the perturbed start's initial layer, whose force error the step controls; over a whole
    rotation 1.0–1.2×, `benchmarks/bench_stiff.py`), while an explicit step would need ~1000× more. The saved
    states (interpolated between steps, relaxed onto the slow manifold) carry the quasi-static bond strain, which
    falls as 1/E*: the ratio between E* = 1e5 and 1e7 is 100 within 30 % (an unrelaxed cubic interpolant leaves
    ~20× the quasi-static strain at 1e7)."""
    steps, strain = {}, {}
    for e in (1e4, 1e5, 1e7):
        model, y0 = _chain(6, e)
        sol = simulate(model, y0, TS, solver="stiff")
        assert sol.result == dfx.RESULTS.successful
        steps[e] = int(sol.num_steps)
        strain[e] = _bond_strain(sol.ys.positions)[1:].max()  # t = 0 is the (perturbed) start
    assert steps[1e7] <= 2.0 * steps[1e4], steps
    assert steps[1e7] < 200, steps
    assert 70 < strain[1e5] / strain[1e7] < 130, strain


def test_agrees_with_a_tight_explicit_reference():
    """E* = 1e3 (where the explicit solver is affordable): the stiff path at rtol 1e-8 against tsit5 at rtol 1e-11,
    positions (length ~10 a) within 1e-6 a at every saved time."""
    model, y0 = _chain(6, 1e3)
    stiff = simulate(model, y0, TS, solver="stiff", rtol=1e-8, atol=1e-10)
    ref = simulate(model, y0, TS, solver="tsit5", rtol=1e-11, atol=1e-13, max_steps=200_000)
    assert stiff.result == dfx.RESULTS.successful and ref.result == dfx.RESULTS.successful
    err = np.max(np.abs(np.asarray(stiff.ys.positions) - np.asarray(ref.ys.positions)))
    assert err < 1e-6, err


def test_saved_stress_between_steps_matches_a_tight_run_at_every_save():
    """6 beads, free drain, E* = 1e7 (tension = k_s × a strain ∝ 1/E*, so a saved state's stress is E* times its
    error in the bonds), over 1.3 rigid periods with 341 saves, ~1.5 per step: the particle stresslet S_xy at every
    save within 5e-4 of the largest |S_xy| of a run at rtol 1e-9, and ⟨[η]⟩ within 2e-4. Saves fall inside steps,
    so this is the relaxation of interpolated states (227 steps: fewer than the saves). Measured 5.1e-5 and 8.4e-5
    (227 steps against 925; the reference's tension is now controlled too); before the force control, 3.4e-4 and
    2.1e-5 against a reference without it; one Newton step of the relaxation (the former rule) left 2.0e-2 at one
    save and ⟨[η]⟩ 1.7e-3 off."""
    from jaxfiber.apps.study._common import rigid_orbit

    model, y0 = _chain(6, 1e7)
    period = rigid_orbit(6, "free_drain", n_angles=64)[0]
    ts = np.linspace(0.0, 1.3 * period, 341)
    runs = [simulate(model, y0, ts, solver="stiff", rtol=r, atol=r * 1e-2) for r in (1e-6, 1e-9)]
    assert all(r.result == dfx.RESULTS.successful for r in runs)
    assert int(runs[0].num_steps) < 300, int(runs[0].num_steps)  # saves are mostly between steps
    sxy = [np.asarray(jf.analysis.stresslet_series(model, r.ys)[0][:, 0, 1]) for r in runs]
    err = np.abs(sxy[0] - sxy[1])[1:] / np.abs(sxy[1]).max()
    assert err.max() < 5e-4, (err.max(), int(err.argmax()))
    eta = [
        jf.analysis.trajectory_rheology(model, ts, r.ys, t_start=float(ts[1]))["mean_intrinsic_viscosity"] for r in runs
    ]
    assert abs(eta[0] / eta[1] - 1) < 2e-4, eta


def test_derivative_through_the_stiff_path_matches_central_differences():
    """d/d(log k_b) of a trajectory loss (the end-to-end vector at t = 2) of a chain at E* = 2e3 (5 beads,
    free drain) through the stiff path, in reverse mode (`jax.grad`, diffrax's default checkpointed adjoint) and in
    forward mode (`jax.jvp`, `adjoint="direct"`; the stages differentiated implicitly), against central
    differences of the forward solve (float64, relative step 1e-4), to 1e-5 relative; the two modes agree to 1e-8.
    (At E* = 1e5 the loss hardly depends on k_b, ~1/E*, and the finite differences drown in the Newton
    iteration's remainder: measured 5e-4 apart.)"""
    model, y0 = _chain(5, 2e3)
    ts = jnp.array([0.0, 1.0, 2.0])

    def loss(log_kb, adjoint="recursive_checkpoint"):
        m = eqx.tree_at(lambda m: m.energies[1].stiffness, model, jnp.exp(log_kb))
        sol = simulate(m, y0, ts, solver="stiff", rtol=1e-10, atol=1e-12, adjoint=adjoint)
        r = sol.ys.positions[-1, -1] - sol.ys.positions[-1, 0]
        return jnp.sum(r * jnp.array([0.3, 1.0, 0.0]))

    x0 = jnp.log(model.energies[1].stiffness)
    reverse = float(jax.jit(jax.grad(loss))(x0))
    forward = float(jax.jit(lambda x: jax.jvp(lambda v: loss(v, "direct"), (x,), (jnp.ones_like(x),))[1])(x0))
    f = jax.jit(loss)
    d = 1e-4
    fd = (float(f(x0 + d)) - float(f(x0 - d))) / (2 * d)
    assert abs(reverse) > 1e-6, reverse
    assert reverse == pytest.approx(fd, rel=1e-5), (reverse, fd)
    assert forward == pytest.approx(reverse, rel=1e-8), (forward, reverse)


def test_vmapped_stiffness_sweep_is_one_program_with_a_status_per_member():
    """E* = 1e3, 1e5, 1e7 and a NaN stiffness in one vmapped solve: the three good members equal their single
    runs (1e-9) and succeed; the NaN member fails alone, with its own status."""
    rest, y0 = perturbed_initial_state(5)
    stiffness = jnp.array([1e3, 1e5, 1e7, jnp.nan])

    base, _ = flexible_model(rest, "free_drain", 1e3)

    def run(e):
        springs = psm_springs(e)
        model = eqx.tree_at(lambda m: [t.stiffness for t in m.energies], base, list(springs))
        sol = simulate(model, y0, TS[:4], solver="stiff", max_steps=400)
        return sol.ys.positions, sol.result._value

    positions, status = jax.jit(jax.vmap(run))(stiffness)
    status = np.asarray(status)
    assert np.all(status[:3] == dfx.RESULTS.successful._value) and status[3] != status[0], status
    for i in range(3):
        single, _ = jax.jit(run)(stiffness[i])
        assert np.max(np.abs(np.asarray(positions[i]) - np.asarray(single))) < 1e-9


def test_hard_case_thirty_beads_at_stretch_to_bend_ratio_1e6_finishes_a_rotation_quasi_statically():
    """N = 30 at k_s a²/k_b = 1e6 (k_b = 100 ηγ̇a³, so k_s = 1e8 ηγ̇a), free drain, one rotation of the rigid
    chain (γ̇T from `rigid_orbit`): the stiff path finishes and the saved bond strain is at the quasi-static level:
    10× smaller than at k_s a²/k_b = 1e5 (within 30 %), as a tension balanced by the flow requires. (Measured
    6 min on 2 loaded cores: in the default run, as the hard case issue 12 names.)"""
    from jaxfiber.apps.study._common import rigid_orbit

    rest, y0 = perturbed_initial_state(30)
    period = rigid_orbit(30, "free_drain", n_angles=32)[0]
    ts = np.linspace(0.0, period, 21)
    strain = {}
    for ratio in (1e5, 1e6):
        model, _ = jf.flexible_fiber(
            rest,
            bead_radius=1.0,
            viscosity=1.0,
            stretch_stiffness=100.0 * ratio,
            bend_stiffness=100.0,
            twist_stiffness=100.0 / 1.3,
            flow=jf.simple_shear(1.0),
            hydrodynamics="free_drain",
        )
        sol = simulate(model, y0, ts, solver="stiff")
        assert sol.result == dfx.RESULTS.successful, ratio
        assert np.all(np.isfinite(np.asarray(sol.ys.positions)))
        strain[ratio] = _bond_strain(sol.ys.positions)[1:].max()
    assert 7 < strain[1e5] / strain[1e6] < 13, strain


def test_auto_picks_the_stiff_path_above_the_stiffness_ratio_and_says_why():
    """`choose_solver`: E* = 100 → tsit5 (λ_max = 4k_s/6πηa = 33/time), E* = 1e5 → stiff (3.3e4/time); the
    reason names the ratio. `solver="auto"` inside a traced function is refused with the way out."""
    soft, y0 = _chain(5, 100.0)
    stiff, _ = _chain(5, 1e5)
    a, b = choose_solver(soft, 10.0), choose_solver(stiff, 10.0)
    assert a.solver == "tsit5" and a.ratio == pytest.approx(4 * (np.pi * 100 / 2) / (6 * np.pi), rel=1e-12)
    assert b.solver == "stiff" and b.ratio > STIFF_RATIO and f"{b.ratio:.3g}" in b.reason
    with pytest.raises(ValueError, match="choose_solver"):
        jax.jit(lambda m: simulate(m, y0, TS[:2], solver="auto").ys)(stiff)
