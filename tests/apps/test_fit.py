"""Fitting: gradients through the solve against finite differences, parameter recovery, honest noisy fits, errors.

One scene structure (a 5-bead helical fiber in shear, free drain) serves every fit here, so the objective and the
L-BFGS step compile once for the whole module (`eqx.debug.get_num_traces` checks it). A helical rest shape makes the
twisting stiffness matter: in shear the helix is bent *and* twisted.
"""

import math

import equinox as eqx
import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.apps import _fit_objective
from jaxfiber.apps._fit_parameters import canonical_parameters
from jaxfiber.apps._fit_targets import prepare_target
from jaxfiber.cli import main
from jaxfiber.io import TrajectoryFile, read_fit
from jaxfiber.scene import build, scene_from_dict, scene_from_toml

FD_RTOL = 1e-5  # gradient vs central differences (float64, tight solver tolerances)
FD_STEP = 1e-4  # in log-stiffness
RECOVERY_RTOL = 1e-2  # fitted vs true parameter
FIT_TOLERANCE = 1e-10  # gradient-norm tolerance of the recovery fits (k_t's gradient is small)

TRUE = {"stretch_stiffness": 100.0, "bend_stiffness": 10.0, "twist_stiffness": 2.0}


def helix_scene(level="free_drain", **elastic):
    """5 beads on a helix (radius 1.2a, pitch 5a) at 37° in simple shear, 2 time units, 5 saves."""
    fiber = {
        "n_beads": 5,
        "rest_shape": "helix",
        "helix_radius": 1.2,
        "helix_pitch": 5.0,
        "initial": {"direction": [0.8, 0.6, 0.0]},
        **(elastic or TRUE),
    }
    return scene_from_dict(
        {
            "fiber": fiber,
            "flow": {"type": "simple_shear", "rate": 1.0},
            "hydrodynamics": {"level": level},
            "time": {"duration": 2.0, "save_interval": 0.5},
            "integrator": {"rtol": 1e-10, "atol": 1e-12, "max_steps": 4000},
        }
    )


def trajectory(scene):
    problem = build(scene)
    return problem.save_times, np.asarray(problem.simulate().ys.positions)


def traces():
    """Traces so far of each compiled program of the fit (`eqx.debug.get_num_traces`)."""
    programs = {"objective": _fit_objective.objective, "adam": _fit_objective.adam_step}
    programs["lbfgs"] = _fit_objective.lbfgs_direction
    return {name: eqx.debug.get_num_traces(f) for name, f in programs.items()}


@pytest.fixture(scope="module")
def target():
    ts, x = trajectory(helix_scene())
    return {"time": ts, "positions": x}


@pytest.fixture(scope="module")
def bend_fit(target):
    """k_b alone from 3× too stiff (L-BFGS), with the trace counts of this first fit."""
    before = traces()
    start = helix_scene(**{**TRUE, "bend_stiffness": 30.0})
    result = jf.apps.fit(
        start,
        target,
        ("k_b",),
        optimizer="lbfgs",
        tolerance=FIT_TOLERANCE,
        max_iterations=40,
        progress=False,
    )
    return result, {k: n - before[k] for k, n in traces().items()}


def _fd_check(level, target_positions):
    scene = helix_scene(level)
    log_k = np.log([TRUE["stretch_stiffness"], TRUE["bend_stiffness"], TRUE["twist_stiffness"]]) + [
        0.3,
        -0.2,
        0.25,
    ]
    value, grad, names = jf.apps.trajectory_loss(scene, target_positions, log_k)
    assert names == ("stretch", "bend", "twist")
    assert float(value) > 0
    for i in range(3):
        e = np.zeros(3)
        e[i] = FD_STEP
        up = float(jf.apps.trajectory_loss(scene, target_positions, log_k + e)[0])
        down = float(jf.apps.trajectory_loss(scene, target_positions, log_k - e)[0])
        fd = (up - down) / (2 * FD_STEP)
        assert abs(float(grad[i])) > 1e-9, f"{names[i]}: gradient vanishes, the check would be empty"
        np.testing.assert_allclose(float(grad[i]), fd, rtol=FD_RTOL, err_msg=f"{level}: d loss / d log k_{names[i]}")


def test_gradient_matches_finite_differences_free_drain(target):
    _fd_check("free_drain", target["positions"])


@pytest.mark.parametrize("level", ["ft", "fts"])
def test_gradient_matches_finite_differences_interacting(level):
    _fd_check(level, trajectory(helix_scene(level))[1])


def test_fit_recovers_bend_stiffness_from_three_times_off(bend_fit):
    result, traces = bend_fit
    assert result.converged, result.status
    assert result.values["bend_stiffness"] == pytest.approx(TRUE["bend_stiffness"], rel=RECOVERY_RTOL)
    assert result.initial_values["bend_stiffness"] == pytest.approx(30.0)
    assert result.final_loss < 1e-12
    assert result.iterations > 2
    # one compilation for the whole fit: each program traced at most once (0 if an earlier test compiled it)
    assert traces["objective"] <= 1 and traces["lbfgs"] <= 1, traces
    n = result.iterations + 1
    assert result.loss_history.shape == (n,) and result.grad_norm_history.shape == (n,)
    assert result.parameter_history.shape == (n, 1)
    assert result.loss_history[-1] < 1e-6 * result.loss_history[0]


def test_fit_recovers_bend_and_twist_from_a_file_without_recompiling(bend_fit, target, tmp_path):
    path = tmp_path / "target.h5"
    with TrajectoryFile.create(path, {"scene": helix_scene().to_toml()}, chunk=5) as f:  # what `jaxfiber run` writes
        f.append({"time": target["time"], "positions": target["positions"]})
    before = traces()
    start = helix_scene(**{**TRUE, "bend_stiffness": 30.0, "twist_stiffness": 6.0})
    result = jf.apps.fit(
        start,
        path,
        "k_b,k_t",
        optimizer="lbfgs",
        tolerance=FIT_TOLERANCE,
        max_iterations=60,
        progress=False,
    )
    assert traces() == before, "a different parameter subset must reuse the compiled programs"
    assert result.n_traces == 0
    assert result.converged, result.status
    assert result.values["bend_stiffness"] == pytest.approx(TRUE["bend_stiffness"], rel=RECOVERY_RTOL)
    assert result.values["twist_stiffness"] == pytest.approx(TRUE["twist_stiffness"], rel=RECOVERY_RTOL)
    assert result.target_source == str(path)
    # the fitted scene reproduces the fitted model
    model = build(result.scene).model
    assert float(model.energies[1].stiffness) == pytest.approx(result.values["bend_stiffness"], rel=1e-12)
    assert float(model.energies[2].stiffness) == pytest.approx(result.values["twist_stiffness"], rel=1e-12)


def test_fit_of_moduli_recovers_youngs_and_shear_modulus():
    a = 1.0
    e_true, g_true = 8 * 10.0 / (math.pi * a**3), 4 * 2.0 / (math.pi * a**3)  # k_b = 10, k_t = 2
    ts, x = trajectory(helix_scene(youngs_modulus=e_true, shear_modulus=g_true))
    start = helix_scene(youngs_modulus=3 * e_true, shear_modulus=g_true / 3)
    result = jf.apps.fit(
        start,
        {"time": ts, "positions": x},
        ("E", "G"),
        optimizer="lbfgs",
        tolerance=FIT_TOLERANCE,
        max_iterations=60,
        progress=False,
    )
    assert result.values["youngs_modulus"] == pytest.approx(e_true, rel=RECOVERY_RTOL)
    assert result.values["shear_modulus"] == pytest.approx(g_true, rel=RECOVERY_RTOL)
    assert result.scene["fiber.youngs_modulus"] == pytest.approx(result.values["youngs_modulus"])
    ks, kb, kt = jf.psm_stiffness(result.values["youngs_modulus"], result.values["shear_modulus"], a)
    assert float(result.model.energies[0].stiffness) == pytest.approx(ks, rel=1e-12)
    assert float(result.model.energies[1].stiffness) == pytest.approx(kb, rel=1e-12)


def test_noisy_fit_converges_and_reports_the_noise_level(target):
    sigma = 5e-3  # length; bead radius 1
    rng = np.random.default_rng(0)
    noisy = {
        "time": target["time"],
        "positions": target["positions"] + sigma * rng.standard_normal(target["positions"].shape),
    }
    start = helix_scene(**{**TRUE, "bend_stiffness": 30.0})
    result = jf.apps.fit(start, noisy, ("bend_stiffness",), optimizer="lbfgs", max_iterations=40, progress=False)
    assert result.converged, result.status
    # the loss is the mean squared residual in units of a²: about σ² at the optimum, not ~0
    assert 0.5 * sigma**2 < result.final_loss < 1.6 * sigma**2
    assert result.final_rms == pytest.approx(math.sqrt(result.final_loss))
    assert result.values["bend_stiffness"] == pytest.approx(TRUE["bend_stiffness"], rel=0.05)


def test_adam_lowers_the_loss_and_saves_its_history(bend_fit, target, tmp_path):
    start = helix_scene(**{**TRUE, "bend_stiffness": 30.0})
    result = jf.apps.fit(
        start,
        target,
        ("k_b",),
        optimizer="adam",
        learning_rate=0.1,
        max_iterations=8,
        progress=False,
    )
    assert result.iterations == 8 and not result.converged
    assert "max_iterations" in result.status
    assert result.loss_history[-1] < 0.5 * result.loss_history[0]
    assert abs(result.values["bend_stiffness"] - 10.0) < abs(30.0 - 10.0)
    path = tmp_path / "fit.h5"
    bend_fit[0].save(path)
    data = read_fit(path)
    np.testing.assert_array_equal(data["loss"], bend_fit[0].loss_history)
    assert data["attrs"]["parameter_names"] == ["bend_stiffness"]
    assert data["attrs"]["converged"] is True or data["attrs"]["converged"] == 1
    fitted = scene_from_toml(data["attrs"]["scene"])
    assert fitted["fiber.bend_stiffness"] == pytest.approx(bend_fit[0].values["bend_stiffness"])
    with pytest.raises(FileExistsError):
        bend_fit[0].save(path)


def test_fit_command_line(bend_fit, target, tmp_path, capsys):
    scene_file = tmp_path / "start.toml"
    scene_file.write_text(helix_scene(**{**TRUE, "bend_stiffness": 20.0}).to_toml())
    target_file = tmp_path / "target.h5"
    with TrajectoryFile.create(target_file, {}, chunk=5) as f:
        f.append({"time": target["time"], "positions": target["positions"]})
    out = tmp_path / "fit.h5"
    status = main(
        [
            "fit",
            str(scene_file),
            "--target",
            str(target_file),
            "--params",
            "k_b",
            "--optimizer",
            "adam",
            "--iterations",
            "3",
            "-o",
            str(out),
        ]
    )
    assert status == 1  # 3 Adam steps do not converge: exit status 1
    captured = capsys.readouterr()
    assert "bend_stiffness" in captured.out
    progress = [line for line in captured.err.splitlines() if line.startswith("fit [")]
    assert len(progress) == 4 and "loss" in progress[-1] and "|grad|" in progress[-1] and "k_b=" in progress[-1]
    assert read_fit(out)["attrs"]["iterations"] == 3


def test_fit_accepts_a_problem(bend_fit, target):
    problem = build(helix_scene(**{**TRUE, "bend_stiffness": 30.0}))
    assert isinstance(problem, jf.integrate.Problem)
    result = jf.apps.fit(problem, target, ("k_b",), optimizer="adam", max_iterations=2, progress=False)
    assert result.scene is None and result.iterations == 2
    assert float(result.model.energies[1].stiffness) == pytest.approx(result.values["bend_stiffness"])


def test_fit_accepts_a_callable_returning_a_scene(bend_fit, target):
    start = helix_scene(**{**TRUE, "bend_stiffness": 30.0})
    result = jf.apps.fit(lambda: start, target, ("k_b",), optimizer="adam", max_iterations=1, progress=False)
    assert result.scene is not None and result.iterations == 1


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda p: (p.model, p.y0, p.save_times), "a Scene, a Problem .* or a callable returning either; got tuple"),
        (lambda p: lambda: (p.model, p.y0, p.save_times), "got function returning tuple"),
    ],
)
def test_fit_refuses_what_is_not_a_scene_or_a_problem(target, make, match):
    bad = make(build(helix_scene()))
    with pytest.raises(TypeError, match=match):
        jf.apps.fit(bad, target, ("k_b",), progress=False)


@pytest.mark.slow
@pytest.mark.parametrize("loss", ["final_shape", "end_to_end", "curvature"])
def test_fit_recovers_bend_stiffness_with_shape_measures(target, loss):
    start = helix_scene(**{**TRUE, "bend_stiffness": 30.0})
    result = jf.apps.fit(
        start,
        target,
        ("k_b",),
        loss=loss,
        optimizer="lbfgs",
        tolerance=FIT_TOLERANCE,
        max_iterations=40,
        progress=False,
    )
    assert result.values["bend_stiffness"] == pytest.approx(TRUE["bend_stiffness"], rel=RECOVERY_RTOL)


# ----------------------------------------------------------------------------------------------------------
# The load magnitude: a 4-bead chain pulled and bent at its end beads (one more model structure, compiled once)

LOAD_FORCE, LOAD_TORQUE = [0.0, 1.5, 0.5], [0.0, 0.0, 0.5]  # force, force·length (lab frame), on each end bead
LOADED_KB = 2.0  # force·length: soft enough that the loads bend the chain visibly


def loaded_scene(scale=1.0, bend_stiffness=LOADED_KB):
    """4 straight beads along x in a quiescent fluid (free drain), the same force and torque (`scale` × the true
    ones) on both end beads: the chain drifts and bends into a U; 2 time units, 5 saves."""
    return scene_from_dict(
        {
            "fiber": {"n_beads": 4, **TRUE, "bend_stiffness": bend_stiffness},
            "flow": {"type": "quiescent"},
            "hydrodynamics": {"level": "free_drain"},
            "loads": {
                "beads": [0, -1],
                "force": [scale * f for f in LOAD_FORCE],
                "torque": [scale * t for t in LOAD_TORQUE],
            },
            "time": {"duration": 2.0, "save_interval": 0.5},
            "integrator": {"rtol": 1e-10, "atol": 1e-12, "max_steps": 4000},
        }
    )


@pytest.fixture(scope="module")
def loaded_target():
    ts, x = trajectory(loaded_scene())
    return {"time": ts, "positions": x}


def test_gradient_wrt_load_scale_matches_finite_differences(loaded_target):
    """The objective of a model with loads has one more row, the log load scale, after the stiffnesses; its
    derivative (and the bending one beside it) agree with central differences (float64)."""
    scene = loaded_scene()
    log_k = np.log([TRUE["stretch_stiffness"], LOADED_KB, TRUE["twist_stiffness"], 1.0])
    log_k = log_k + [0.2, -0.25, 0.1, 0.4]
    value, grad, names = jf.apps.trajectory_loss(scene, loaded_target, log_k)
    assert names == ("stretch", "bend", "twist", "loads")
    assert float(value) > 0
    for i in (1, 3):
        e = np.zeros(4)
        e[i] = FD_STEP
        up = float(jf.apps.trajectory_loss(scene, loaded_target, log_k + e)[0])
        down = float(jf.apps.trajectory_loss(scene, loaded_target, log_k - e)[0])
        assert abs(float(grad[i])) > 1e-3 * float(value), f"{names[i]}: gradient vanishes, the check would be empty"
        np.testing.assert_allclose(float(grad[i]), (up - down) / (2 * FD_STEP), rtol=FD_RTOL, err_msg=names[i])


def test_fit_recovers_load_magnitude_from_three_times_off(loaded_target):
    """Loads 3× too large: the fit finds s_F = 1/3 (1 %), and the fitted scene and model hold the true force and
    torque."""
    result = jf.apps.fit(
        loaded_scene(scale=3.0),
        loaded_target,
        ("load_scale",),
        tolerance=FIT_TOLERANCE,
        max_iterations=40,
        progress=False,
    )
    assert result.converged, result.status
    assert result.initial_values["load_scale"] == 1.0
    assert result.values["load_scale"] == pytest.approx(1 / 3, rel=RECOVERY_RTOL)
    assert result.final_loss < 1e-12
    np.testing.assert_allclose(result.scene["loads.force"], [LOAD_FORCE], rtol=RECOVERY_RTOL, atol=1e-12)
    np.testing.assert_allclose(result.scene["loads.torque"], [LOAD_TORQUE], rtol=RECOVERY_RTOL, atol=1e-12)
    assert result.scene["fiber.bend_stiffness"] == LOADED_KB  # not fitted: unchanged
    np.testing.assert_allclose(result.model.loads.force, build(result.scene).model.loads.force, rtol=1e-12)
    assert "load_scale = 0.33" in result.summary() and "s_F=" in _fit_progress_line(result)


def _fit_progress_line(result):
    from jaxfiber.apps._fit import _progress_detail

    return _progress_detail(0, 1, result.final_loss, 0.0, result.parameters, list(result.values.values()))


def test_fit_of_load_scale_and_bend_stiffness_together_reuses_the_program(loaded_target):
    """Loads and k_b both 3× off, fitted together: both recovered (1 %), with the programs of the load-only fit."""
    before = traces()
    result = jf.apps.fit(
        loaded_scene(scale=3.0, bend_stiffness=3 * LOADED_KB),
        loaded_target,
        "load_scale,k_b",
        tolerance=FIT_TOLERANCE,
        max_iterations=60,
        progress=False,
    )
    assert result.converged, result.status
    assert result.values["load_scale"] == pytest.approx(1 / 3, rel=RECOVERY_RTOL)
    assert result.values["bend_stiffness"] == pytest.approx(LOADED_KB, rel=RECOVERY_RTOL)
    assert result.scene["fiber.bend_stiffness"] == pytest.approx(result.values["bend_stiffness"])
    after = traces()
    assert after["objective"] - before["objective"] <= 1 and after["lbfgs"] - before["lbfgs"] <= 1, (before, after)


def test_load_scale_needs_loads(target):
    with pytest.raises(ValueError, match=r"`load_scale` cannot be fitted: the scene has no \[loads\]"):
        jf.apps.fit(helix_scene(), target, ("load_scale", "k_b"), progress=False)
    with pytest.raises(ValueError, match="Did you mean 'load_scale'"):
        jf.apps.fit(helix_scene(), target, ("load_scal",), progress=False)


# ----------------------------------------------------------------------------------------------------------
# Bad input: clear errors, before anything is compiled


@pytest.mark.parametrize(
    ("params", "match"),
    [
        (("bend_stifness",), "Did you mean 'bend_stiffness'"),
        (("k_b", "bend_stiffness"), "given twice"),
        (("E", "k_b"), "both set bend stiffness"),
        (("G", "k_t"), "both set twist stiffness"),
        ((), "at least one parameter"),
    ],
)
def test_bad_parameter_names(target, params, match):
    with pytest.raises(ValueError, match=match):
        jf.apps.fit(helix_scene(), target, params, progress=False)


@pytest.mark.parametrize("learning_rate", [float("nan"), 0.0, -0.1, float("inf")])
def test_bad_learning_rate_is_refused_before_anything_runs(target, learning_rate):
    with pytest.raises(ValueError, match=r"`learning_rate` \(CLI --learning-rate\) must be a finite number > 0"):
        jf.apps.fit(helix_scene(), target, ("k_b",), learning_rate=learning_rate, progress=False)


def test_parameter_of_an_absent_term_is_named():
    scene = helix_scene().replace(**{"effects.twist": False, "fiber.twist_stiffness": None})
    x = np.zeros((5, 5, 3))
    with pytest.raises(ValueError, match="effects.twist = false"):
        jf.apps.fit(scene, {"time": 0.5 * np.arange(5), "positions": x}, ("k_t",), progress=False)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda t, x: x[:, :4], "4 beads, but the model has 5"),
        (lambda t, x: x[:4], "4 saved states, the simulation saves 5"),
        (lambda t, x: np.where(np.arange(5)[:, None, None] == 3, np.nan, x), "non-finite"),
        (lambda t, x: {"time": 2 * t, "positions": x}, "save times .* differ"),
        (lambda t, x: x[-1], "use loss='final_shape'"),
        (lambda t, x: {"velocities": x}, "needs `positions`"),
    ],
)
def test_bad_targets_get_clear_errors(target, make, match):
    bad = make(target["time"], target["positions"])
    with pytest.raises(ValueError, match=match):
        jf.apps.fit(helix_scene(), bad, ("k_b",), progress=False)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"loss": "postions"}, "Did you mean 'positions'"),
        ({"optimizer": "lbgfs"}, "Did you mean 'lbfgs'"),
        ({"adjoint": "backsolv"}, "Did you mean 'backsolve'"),
    ],
)
def test_bad_options(target, kwargs, match):
    with pytest.raises(ValueError, match=match):
        jf.apps.fit(helix_scene(), target, ("k_b",), progress=False, **kwargs)


def test_rigid_fiber_has_nothing_to_fit(target):
    rigid = scene_from_dict(
        {"fiber": {"model": "rigid", "n_beads": 5}, "time": {"duration": 2.0, "save_interval": 0.5}}
    )
    with pytest.raises(ValueError, match="Only flexible fibers"):
        jf.apps.fit(rigid, target, ("k_b",), progress=False)


def test_measure_targets_are_validated(target):
    ts = target["time"]
    with pytest.raises(ValueError, match=r"series of shape \(5,\)"):
        prepare_target(np.ones(4), "end_to_end", ts, 5)
    with pytest.raises(ValueError, match=r"needs a shape \(5, 3\)"):
        prepare_target(np.ones((4, 3)), "final_shape", ts, 5)
    with pytest.raises(ValueError, match="at least 3 beads"):
        prepare_target(np.ones(5), "curvature", ts, 2)
    series = prepare_target(target, "end_to_end", ts, 5)
    assert series.shape == (5,)
    shape = prepare_target(target["positions"][-1], "final_shape", ts, 5)
    np.testing.assert_allclose(shape.mean(axis=0), 0, atol=1e-12)


# ----------------------------------------------------------------------------------------------------------
# Shape measures


def test_mean_curvature_is_exact_on_a_circular_arc_and_zero_when_straight():
    import jax

    kappa = 0.2
    phi = np.linspace(-0.6, 0.6, 6)
    arc = np.stack([np.sin(phi) / kappa, (1 - np.cos(phi)) / kappa, np.zeros_like(phi)], axis=1)
    assert float(jf.analysis.mean_curvature(arc)) == pytest.approx(kappa, rel=1e-12)
    straight = jf.straight_positions(5, 2.0)
    assert float(jf.analysis.mean_curvature(straight)) == 0.0
    grad = jax.grad(lambda x: jf.analysis.mean_curvature(x))(straight)
    assert np.all(np.isfinite(np.asarray(grad)))
    assert float(jf.analysis.end_to_end_distance(straight)) == pytest.approx(8.0, rel=1e-14)


def test_parameter_aliases():
    assert canonical_parameters("k_b, k_t") == ("bend_stiffness", "twist_stiffness")
    assert canonical_parameters(["E"]) == ("youngs_modulus",)
    assert canonical_parameters("kb,G") == ("bend_stiffness", "shear_modulus")
    assert canonical_parameters("s_F,k_b") == ("load_scale", "bend_stiffness")
