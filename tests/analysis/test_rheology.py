"""Single-fiber rheology: stresslets, intrinsic viscosity, N1/N2, periods, orbit classes, the rigid study.

Reference values: one sphere [η] = 5/2 (docs/physics.md §0 #1), Jeffery period and free-drain closed forms
(§1.3, §3.6), vanishing orbit-averaged N1 and N2 of rigid particles (§3.6).
"""

import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber import analysis as rh
from jaxfiber.analysis._stress import period_summary
from jaxfiber.apps import study as st
from jaxfiber.cli import main
from jaxfiber.dynamics._build import rigid_fiber
from jaxfiber.geometry._shapes import straight_positions
from jaxfiber.geometry._states import RigidState
from jaxfiber.integrate import result_message, simulate

A = 1.0
ETA = 1.0
SHEAR = jf.simple_shear(1.0)


def _orbit(n, level, n_angles=128):
    return rh.rigid_in_plane_orbit(
        straight_positions(n, 2 * A),
        bead_radius=A,
        viscosity=ETA,
        hydrodynamics=level,
        n_angles=n_angles,
    )


@pytest.mark.parametrize("level", ["free_drain", "fts"])
def test_one_bead_intrinsic_viscosity_is_einstein(level):
    """One rigid sphere in simple shear: [η] = 5/2 (1e-10), from the response and from particle_stresslet."""
    x = jnp.zeros((1, 3))
    r = jax.jit(
        lambda x: jf.rigid_body_response(x, bead_radius=A, viscosity=ETA, velocity_gradient=SHEAR, hydrodynamics=level)
    )(x)
    s = rh.particle_stresslet(x, r.bead_forces, r.bead_stresslets)
    np.testing.assert_allclose(s, r.stresslet, atol=1e-14)
    q = rh.intrinsic_quantities(s, ETA, 1.0, 1, A)
    np.testing.assert_allclose(q["intrinsic_viscosity"], 2.5, rtol=1e-10)
    assert abs(q["n1"]) < 1e-12 and abs(q["n2"]) < 1e-12
    o = _orbit(1, level, n_angles=8)
    np.testing.assert_allclose(o["mean_intrinsic_viscosity"], 2.5, rtol=1e-10)
    np.testing.assert_allclose(o["period_strain"], 4 * np.pi, rtol=1e-12)  # a sphere turns at γ̇/2


def test_ft_level_has_no_einstein_term():
    """At FT the beads carry no stresslet: one sphere has [η] = 0 and a chain's stress is the force dipole only."""
    response = jax.jit(
        lambda x: jf.rigid_body_response(x, bead_radius=A, viscosity=ETA, velocity_gradient=SHEAR, hydrodynamics="ft")
    )
    r1 = response(jnp.zeros((1, 3)))
    assert float(jnp.max(jnp.abs(r1.stresslet))) == 0.0
    x = jnp.asarray(straight_positions(5, 2 * A, direction=(1.0, 0.4, 0.0)))
    r = response(x)
    assert float(jnp.max(jnp.abs(r.bead_stresslets))) == 0.0
    dipole_only = rh.particle_stresslet(x, r.bead_forces, jnp.zeros((5, 3, 3)))
    np.testing.assert_allclose(dipole_only, r.stresslet, atol=1e-13)


@pytest.mark.parametrize("level", ["free_drain", "ft", "fts"])
def test_rigid_orbit_averaged_normal_stresses_vanish(level):
    """Tumbling rigid chain: orbit-averaged [N1], [N2] vanish (< 1e-8) although they are O(1) along the orbit."""
    o = _orbit(6, level)
    assert float(jnp.max(jnp.abs(o["n1"]))) > 0.1
    assert abs(float(o["mean_n1"])) < 1e-8 and abs(float(o["mean_n2"])) < 1e-8


@pytest.mark.parametrize("n", [2, 5, 10, 30])
def test_free_drain_rigid_chain_matches_closed_form(n):
    """Free drain: γ̇T = 2π(r_e + 1/r_e), r_e = √((N²+1)/2); ⟨[η]⟩ = closed form of docs/physics.md §3.6 (1e-8)."""
    o = _orbit(n, "free_drain", n_angles=256)
    re = np.sqrt((n**2 + 1) / 2)
    np.testing.assert_allclose(o["period_strain"], 2 * np.pi * (re + 1 / re), rtol=1e-10)
    np.testing.assert_allclose(o["effective_aspect_ratio"], re, rtol=1e-8)
    np.testing.assert_allclose(o["jeffery_b"], (n**2 - 1) / (n**2 + 3), rtol=1e-10)
    np.testing.assert_allclose(o["mean_intrinsic_viscosity"], rh.free_drain_tumbling_viscosity(n), rtol=1e-8)
    # without the Einstein term (what an FT-like model without bead stresslets would give)
    np.testing.assert_allclose(
        o["mean_intrinsic_viscosity"] - 2.5,
        rh.free_drain_tumbling_viscosity(n, einstein=False),
        rtol=1e-8,
    )


def test_quadrature_is_converged():
    """The trapezoid rule over the angle converges exponentially (error ~ exp(−2M Im φ*), φ* the complex pole of
    1/φ̇): N = 10 at FT, 32 → 64 → 128 angles: errors fall from ~1e-4 to below 1e-12."""
    o = [_orbit(10, "ft", m) for m in (32, 64, 128)]
    for k in ("period_strain", "mean_intrinsic_viscosity"):
        e1 = abs(float(o[0][k] / o[2][k]) - 1)
        e2 = abs(float(o[1][k] / o[2][k]) - 1)
        assert e2 < 1e-6 and e2 < e1 / 100, (k, e1, e2)


def test_quadrature_period_equals_simulated_period():
    """A simulated rigid chain (FTS) takes the quadrature period (1e-6) and averages to the same ⟨[η]⟩, ⟨[N1]⟩."""
    n, level = 5, "fts"
    o = _orbit(n, level)
    period = float(o["period"])
    model, state = rigid_fiber(
        straight_positions(n, 2 * A), bead_radius=A, viscosity=ETA, flow=SHEAR, hydrodynamics=level
    )
    phi0 = 0.3
    state = RigidState(state.center, jnp.asarray([np.cos(phi0 / 2), 0.0, 0.0, np.sin(phi0 / 2)]))
    ts = jnp.linspace(0.0, 1.1 * period, 441)
    sol = simulate(model, state, ts, rtol=1e-10, atol=1e-12)
    assert result_message(sol)[0]
    r = rh.trajectory_rheology(model, sol.ts, sol.ys)
    np.testing.assert_allclose(r["angle"][0], phi0, atol=1e-12)
    assert r["angle"][-1] < r["angle"][0] - 2 * np.pi  # clockwise, more than one turn
    np.testing.assert_allclose(r["period"], period, rtol=1e-6)
    np.testing.assert_allclose(r["mean_intrinsic_viscosity"], o["mean_intrinsic_viscosity"], rtol=1e-6)
    assert abs(r["mean_n1"]) < 1e-5 and abs(r["mean_n2"]) < 1e-5
    # instantaneous values along the simulated orbit = quadrature values at the same angle
    phi = np.mod(r["angle"], np.pi)
    eta_q = np.interp(phi, np.asarray(o["phi"]), np.asarray(o["intrinsic_viscosity"]), period=np.pi)
    np.testing.assert_allclose(r["intrinsic_viscosity"], eta_q, atol=1e-2 * float(o["mean_intrinsic_viscosity"]))


def test_flexible_particle_stresslet_approaches_rigid():
    """Stiffening a flexible chain (FTS, E* ×10): its particle stresslet → the rigid one at the same positions."""
    level = "fts"
    rest, _ = st.perturbed_initial_state(5, angle=0.4, amplitude=0.0)
    response = jax.jit(
        lambda x: jf.rigid_body_response(x, bead_radius=A, viscosity=ETA, velocity_gradient=SHEAR, hydrodynamics=level)
    )
    errs = []
    for e in (1e3, 1e4):
        model, rest_state = st.flexible_model(rest, level, e)
        k_b = np.pi / 8 * e
        sol = simulate(model, rest_state, jnp.asarray([0.0, 40 * 8 * np.pi / k_b + 0.3]), rtol=1e-9, atol=1e-11)
        assert result_message(sol)[0]
        last = jax.tree.map(lambda a: a[-1:], sol.ys)
        s_flex, x = rh.stresslet_series(model, last)
        rigid = response(x[0])
        errs.append(float(jnp.max(jnp.abs(s_flex[0] - rigid.stresslet)) / jnp.max(jnp.abs(rigid.stresslet))))
    assert errs[1] < errs[0] / 5 and errs[1] < 5e-3, errs


def test_classification_rigid_vs_flexible_and_vmapped_sweep():
    """A stiff chain rotates rigidly, a very flexible one (same N, free drain) does not; the sweep engine run as one
    vmapped batch gives the trajectories and classes of one member per compiled call."""
    rows, snaps = st.run_flexible_sweep(5, "free_drain", (10.0, 300.0), verbose=False)
    assert rows[1]["orbit_class"] == "rigid_rotation", rows[1]
    assert rows[0]["orbit_class"] != "rigid_rotation", rows[0]
    assert rows[0]["min_end_to_end"] < 0.95 < rows[1]["min_end_to_end"]
    assert abs(rows[1]["period_strain"] / rows[1]["rigid_period_strain"] - 1) < 1e-2
    batched, snaps_b = st.run_flexible_sweep(5, "free_drain", (10.0, 300.0), batched=True, verbose=False)
    for a, b in zip(rows, batched, strict=True):
        assert a["orbit_class"] == b["orbit_class"]
        np.testing.assert_allclose(a["period_strain"], b["period_strain"], rtol=1e-6)
    for a, b in zip(snaps, snaps_b, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_onset_bracket_on_synthetic_classes():
    """The onset bracket: the stiffest change to rigid rotation, whatever the sample order; a rigid orbit below a
    bent one is on the bent side; an onset outside the samples is reported as such."""
    s, b, r = "s_turn", "springy_rotation", "rigid_rotation"
    o = st.onset_bracket([300.0, 10.0, 1000.0, 30.0, 100.0], [r, "complex", r, s, b])
    assert (o.low, o.high, o.low_class, o.status) == (100.0, 300.0, b, "bracketed")
    np.testing.assert_allclose([o.ratio, o.estimate], [3.0, np.sqrt(3e4)], rtol=1e-15)
    o = st.onset_bracket([10.0, 20.0, 40.0, 80.0], [b, r, b, r])  # non-monotonic: the stiffest change counts
    assert (o.low, o.high) == (40.0, 80.0)
    assert st.onset_bracket([1.0, 2.0], [r, r]).status == "below_samples"
    o = st.onset_bracket([1.0, 2.0], [s, b])
    assert o.status == "above_samples" and o.ratio == np.inf and np.isnan(o.estimate)
    with pytest.raises(ValueError, match="3 stiffnesses but 2"):
        st.onset_bracket([1.0, 2.0, 3.0], [r, r])


@pytest.mark.parametrize(("true_onset", "n_rounds"), [(1234.0, 2), (1.5e4, 3), (60.0, 3), (3.0e5, 4)])
def test_find_onset_brackets_a_step_within_the_target(true_onset, n_rounds):
    """Rounds of the full study's lattice (N = 10) around a synthetic class step at `true_onset`: the bracket
    holds it, is within 1.5 (the lattice ratio), and every sample is a lattice value; an onset above or below the
    first round is chased outwards first."""
    ran = []

    def run_round(es):
        ran.append(list(es))
        return ["rigid_rotation" if e >= true_onset else "s_turn" for e in es]

    first = st.coarse_grid(10)
    o, rounds = st.find_onset(run_round, first, target=st.ONSET_RATIO, round_size=2, extend=1.5**3, max_rounds=6)
    assert o.status == "bracketed" and o.low < true_onset <= o.high, (o, ran)
    assert o.ratio <= 1.5 * (1 + 1e-9) and rounds == len(ran)
    j = np.log(np.concatenate(ran) / (0.2 * 10**4)) / np.log(1.5)
    np.testing.assert_allclose(j, np.round(j), atol=1e-9)  # lattice values only
    assert rounds == n_rounds
    # a target already met runs no further round; no target: only the first round
    near = [true_onset / 1.2, true_onset * 1.2]
    assert st.find_onset(run_round, near, target=1.5, round_size=4, extend=2.0, max_rounds=6)[1] == 1
    assert st.find_onset(run_round, [1.0, 1e6], target=None, round_size=4, extend=2.0, max_rounds=6)[1] == 1


def test_flexible_study_refines_the_onset_from_bent_to_rigid(tmp_path):
    """A small study (N = 5, free drain, explicit steps) from a bent (E* = 10) and a rigid (300) orbit: refinement
    rounds narrow the onset to the target, the chain bends below the bracket and rotates rigidly, at the rigid period,
    above it; the onset table written equals the one re-derived from the rows and the figures are drawn."""
    rows, hi = st.study_flexible(
        tmp_path, sweep={5: (10.0, 300.0)}, levels=("free_drain",), onset_ratio=4.0, verbose=False
    )
    assert hi == [] and len(rows) == 4 and {r["round"] for r in rows} == {0, 1}
    assert {r["solver"] for r in rows} == {"tsit5"}  # "auto" at the stiffest member
    (onset,) = st.onset_table(rows)
    assert onset["onset_status"] == "bracketed" and onset["bracket_ratio"] <= 4.0
    np.testing.assert_allclose(onset["bracket_ratio"], 30 ** (1 / 3), rtol=1e-12)
    by = {r["stiffness"]: r for r in rows}
    low, high = by[onset["onset_low"]], by[onset["onset_high"]]
    assert low["orbit_class"] != "rigid_rotation" and low["max_abs_turning"] >= 0.2
    assert high["orbit_class"] == "rigid_rotation" and high["min_end_to_end"] > 0.99
    assert abs(high["period_strain"] / high["rigid_period_strain"] - 1) < 1e-2
    with open(tmp_path / "flexible_onset.csv") as f:
        (written,) = list(csv.DictReader(f))
    for k in ("onset_low", "onset_high", "onset", "forgacs_mason"):
        np.testing.assert_allclose(float(written[k]), onset[k], rtol=1e-12)
    assert (tmp_path / "flexible_onset.png").stat().st_size > 10_000
    assert (tmp_path / "flexible.png").stat().st_size > 10_000


def test_period_average_and_rotation_period_on_analytic_data():
    """Whole-period averages of a periodic signal (off-grid window) and crossing times of a known angle."""
    p = 7.3
    ts = np.linspace(0.0, 40.0, 801)
    f = 1.5 + np.sin(2 * np.pi * ts / p) + 0.3 * np.cos(4 * np.pi * ts / p)
    avg = rh.period_average(jnp.asarray(ts), jnp.asarray(f), 1.234, p)
    np.testing.assert_allclose(avg, 1.5, atol=1e-7)
    assert np.isnan(float(rh.period_average(jnp.asarray(ts), jnp.asarray(f), 35.0, p)))
    # Jeffery angle: tan φ = −tan(ωt)/r_e, unwrapped; its period is 2π/ω = 2π(r_e + 1/r_e)/γ̇
    re = 3.0
    w = re / (re**2 + 1)
    tt = np.linspace(0.0, 50.0, 1001)
    phi = np.unwrap(np.arctan2(-np.sin(w * tt) / re, np.cos(w * tt)))
    np.testing.assert_allclose(rh.rotation_period(tt, phi), 2 * np.pi / w, rtol=1e-7)
    np.testing.assert_allclose(rh.aspect_ratio_from_period(2 * np.pi / w), re, rtol=1e-12)


def test_average_from_a_later_start_ignores_the_saves_before_it():
    """`period_summary(..., t_start=ts[1])` (the run summary's average) of a signal whose t = 0 save is a spike (a
    stiff fiber's start off its slow manifold: elastic stress ∝ E*) equals the average without the spike: the saves
    before `t_start` do not enter, not even through the interpolant's slopes (they did: the slope at ts[1] took the
    spike, moving N = 6, E* = 1e7's ⟨[η]⟩ by −0.6 %). And it is the whole-period average of the signal."""
    p = 7.3
    ts = np.linspace(0.0, 30.0, 301)
    angle = -2 * np.pi * ts / p
    f = 1.5 + np.sin(2 * np.pi * ts / p) + 0.3 * np.cos(4 * np.pi * ts / p)
    spiked = f.copy()
    spiked[0] = 1e7
    a = period_summary(ts, angle, {"f": f}, t_start=float(ts[1]))
    b = period_summary(ts, angle, {"f": spiked}, t_start=float(ts[1]))
    assert b["mean_f"] == pytest.approx(a["mean_f"], rel=1e-14, abs=0.0)
    assert b["mean_f"] == pytest.approx(1.5, abs=1e-5)


@pytest.mark.parametrize("per_period", [100, 200, 300, 400, 1000])
def test_the_largest_angle_step_between_saves_tells_a_coarsely_sampled_flip(per_period):
    """A slender Jeffery body (r_e = 30) flips in a small part of its period, and its stress (∝ sin²2φ) peaks there.
    Sampled uniformly in time, the period average errs by more than 1e-4 exactly when the largest angle change
    between saves exceeds `COARSE_ANGLE_STEP` (0.5 rad): 0.56–0.61 rad err by 3–9e-4, 0.44–0.46 rad by ≤ 4e-5 (three
    phases of the sampling grid each). The run summary then warns and says how much more often to save."""
    from jaxfiber.analysis._kinematics import COARSE_ANGLE_STEP
    from jaxfiber.apps._run_result import format_rheology

    re = 30.0
    w = re / (re**2 + 1)
    period = 2 * np.pi / w

    def phi(t):
        return np.unwrap(np.arctan2(-np.sin(w * t) / re, np.cos(w * t)))

    dense = np.linspace(0.0, period, 400_001)[:-1]
    exact = np.mean(np.sin(2 * phi(dense)) ** 2)  # spectrally accurate (a smooth periodic integrand)
    for shift in (0.0, 0.3, 0.6):
        ts = (np.arange(int(1.3 * per_period) + 1) + shift) * period / per_period
        angle = phi(ts)
        r = period_summary(ts, angle, {"intrinsic_viscosity": np.sin(2 * angle) ** 2}, t_start=float(ts[0]))
        step = r["max_angle_step"]
        np.testing.assert_allclose(step, np.max(np.abs(np.diff(angle))), rtol=1e-14)
        error = abs(r["mean_intrinsic_viscosity"] / exact - 1)
        assert (step > COARSE_ANGLE_STEP) == (error > 1e-4), (per_period, shift, step, error)
        summary = {**r, "mean_n1": 0.0, "mean_n2": 0.0, "shear_rate": 1.0}
        summary.update(effective_aspect_ratio=re, orbit_constant=np.inf)
        assert ("sample the flip coarsely" in format_rheology(summary)) == (step > COARSE_ANGLE_STEP)


def test_orbit_constant_is_conserved_on_jeffery_orbits():
    """C = tanθ (r_e² sin²φ + cos²φ)^½ / r_e is constant along an analytic Jeffery orbit (1e-12)."""
    re, c = 4.0, 0.7
    w = re / (re**2 + 1)
    t = np.linspace(0.0, 30.0, 50)
    phi = np.arctan2(-np.sin(w * t) / re, np.cos(w * t))
    theta = np.arctan(c * re / np.sqrt(re**2 * np.sin(phi) ** 2 + np.cos(phi) ** 2))
    p = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
    np.testing.assert_allclose(rh.orbit_constant(jnp.asarray(p), re), c, rtol=1e-12)
    np.testing.assert_allclose(rh.orbit_constant(jnp.asarray(3.0 * p[:1]), re), c, rtol=1e-12)


def test_study_rigid_quick_writes_table(tmp_path):
    """`jaxfiber study rigid --quick` writes rigid.csv with the required columns and rigid.png."""
    assert main(["study", "rigid", "--out", str(tmp_path), "--quick"]) == 0
    with open(tmp_path / "rigid.csv") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 3 * len(st.RIGID_N_QUICK)
    for col in (
        "n_beads",
        "hydrodynamics",
        "period_strain",
        "intrinsic_viscosity",
        "effective_aspect_ratio",
        "n1",
        "n2",
    ):
        assert col in table[0]
    assert {r["hydrodynamics"] for r in table} == {"free_drain", "ft", "fts"}
    assert max(abs(float(r["n1"])) for r in table) < 1e-8
    assert (tmp_path / "rigid.png").stat().st_size > 10_000


def test_run_writes_rheology_series_and_period_averages(tmp_path):
    """A rigid free-drain run of N = 5 through `run_scene`: the HDF5 series and attributes are physical.

    Independent checks: the host-side particle stresslet equals the rigid-body response's own stresslet (computed
    in the hydrodynamics core), the stored period equals Jeffery's 2π(r_e + 1/r_e) with r_e = √((N²+1)/2), and the
    period-averaged [η] equals the closed form of docs/physics.md §3.6; the run summary prints them. A resume after an
    interruption gives the same continuous angle series.
    """
    n = 5
    re = np.sqrt((n**2 + 1) / 2)
    period = 2 * np.pi * (re + 1 / re)
    scene = jf.scene.scene_from_dict(
        {
            "fiber": {"model": "rigid", "n_beads": n},
            "hydrodynamics": {"level": "free_drain"},
            "integrator": {"rtol": 1e-10, "atol": 1e-10},
            "time": {"duration": 1.3 * period, "save_interval": period / 200, "segment_saves": 40},
        }
    )
    result = jf.apps.run_scene(scene, tmp_path / "r.h5", progress=False)
    assert result.ok
    d = jf.io.read_output(tmp_path / "r.h5")
    np.testing.assert_allclose(d["particle_stresslet"], d["stresslet"], rtol=1e-12, atol=1e-12)
    vp = n * 4 / 3 * np.pi * A**3
    np.testing.assert_allclose(d["intrinsic_viscosity"], d["stresslet"][:, 0, 1] / (ETA * 1.0 * vp), rtol=1e-12)
    a = d["attrs"]
    assert a["n_periods"] == 1
    np.testing.assert_allclose(a["rotation_period"], period, rtol=1e-6)
    np.testing.assert_allclose(a["mean_intrinsic_viscosity"], rh.free_drain_tumbling_viscosity(n), rtol=1e-5)
    assert abs(a["mean_n1"]) < 1e-5 and abs(a["mean_n2"]) < 1e-5
    assert np.all(np.diff(d["angle"]) < 0)  # clockwise, unwrapped through the full turn
    assert d["angle"][0] - d["angle"][-1] > 2 * np.pi
    assert "rotation period T" in result.summary() and "<[η]>" in result.summary()
    np.testing.assert_allclose(a["effective_aspect_ratio"], re, rtol=1e-5)
    assert np.isinf(a["orbit_constant"]) and "orbit_class" not in a  # in-plane tumbling; no class for rigid

    # interrupted after 2 segments, resumed: the same series (the angle continues across segments)
    part = tmp_path / "part.h5"
    assert not jf.apps.run_scene(scene, part, progress=False, max_segments=2).ok
    assert jf.apps.run_scene(scene, part, resume=True, progress=False).ok
    e = jf.io.read_output(part)
    for k in ("angle", "intrinsic_viscosity", "n1", "n2", "particle_stresslet"):
        np.testing.assert_array_equal(e[k], d[k])
    assert e["attrs"]["rotation_period"] == a["rotation_period"]


def test_run_without_shear_has_no_intrinsic_quantities(tmp_path):
    """Planar extension: the particle stresslet is written, [η], N1, N2 (defined for simple shear) are not."""
    scene = jf.scene.scene_from_dict(
        {
            "fiber": {"model": "rigid", "n_beads": 3},
            "flow": {"type": "planar_extension", "rate": 0.1},
            "hydrodynamics": {"level": "free_drain"},
            "time": {"duration": 2.0, "save_interval": 0.5},
        }
    )
    result = jf.apps.run_scene(scene, tmp_path / "e.h5", progress=False)
    d = jf.io.read_output(tmp_path / "e.h5")
    assert "particle_stresslet" in d and "intrinsic_viscosity" not in d and "n1" not in d
    assert result.rheology is None and "L_xy = 0" in result.summary()
