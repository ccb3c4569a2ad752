"""Scene files: validation (errors name key, value and what is allowed), building, round trips."""

import dataclasses
import math
import tomllib

import equinox as eqx
import numpy as np
import pytest
from scene_cases import TINY, TINY_RIGID, tiny

import jaxfiber as jf
from jaxfiber.geometry import host_to_matrix
from jaxfiber.geometry._states import FiberState
from jaxfiber.scene._keys import SCENE_KEYS, keys_table
from jaxfiber.scene._scene import BUNDLED_SCENES, scene_from_toml

EXACT = 1e-12


@eqx.filter_jit
def _energy_and_residual(model, state):
    """Elastic energy and non-slip residual of a flexible model (one compilation per structure)."""
    return model.energy(state), model.non_slip.residual(state.positions, state.orientations)


# --- unknown keys
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "d, pattern",
    [
        (
            tiny(fiber={"n_bead": 3}),
            r"Unknown scene key `n_bead` in section \[fiber\]; allowed: .*bead_radius.* "
            r"Did you mean 'n_beads'\?",
        ),
        (
            {**TINY, "fibre": {}},
            r"Unknown scene key `fibre` at the top level; allowed: .*fiber.* "
            r"Did you mean 'fiber'\?",
        ),
        (
            tiny(fiber={"initial": {"centre": [0, 0, 0]}}),
            r"`centre` in section \[fiber.initial\].* Did you mean 'center'\?",
        ),
        (tiny(effects={"bending_": True}), r"`bending_` in section \[effects\].*Did you mean 'bend'\?"),
        (
            tiny(time={"zzz": 1}),
            r"`zzz` in section \[time\]; allowed: duration, save_interval, segment_saves\.$",
        ),
    ],
)
def test_unknown_key_names_section_allowed_keys_and_suggestion(d, pattern):
    with pytest.raises(ValueError, match=pattern):
        jf.scene.scene_from_dict(d)


def test_dotted_keys_are_accepted_and_checked():
    with pytest.raises(ValueError, match="`flow.rate` is given twice"):
        jf.scene.scene_from_dict({**TINY, "flow.rate": 2.0})
    d = dict(TINY)
    del d["flow"]
    assert jf.scene.scene_from_dict({**d, "flow.rate": 3.0})["flow.rate"] == 3.0
    with pytest.raises(ValueError, match="Did you mean 'rate'"):
        jf.scene.scene_from_dict({**d, "flow.rat": 3.0})


# --- bad values and wrong types
# -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "d, pattern",
    [
        (
            tiny(fiber={"bead_radius": -1.0}),
            r"`fiber.bead_radius` = -1.0 is not allowed: must be a finite number > 0 \(length\)",
        ),
        (tiny(fiber={"bead_radius": 0}), r"`fiber.bead_radius` = 0 .*> 0"),
        (tiny(fiber={"gap": -0.1}), r"`fiber.gap` = -0.1 .*≥ 0 \(length\)"),
        (tiny(fiber={"n_beads": 0}), r"`fiber.n_beads` = 0 .*an integer ≥ 1"),
        (tiny(fiber={"n_beads": 2.5}), r"`fiber.n_beads` = 2.5 .*an integer"),
        (tiny(fiber={"n_beads": True}), r"`fiber.n_beads` = true .*an integer"),
        (tiny(fiber={"bead_radius": "1"}), r"`fiber.bead_radius` = '1' .*a finite number"),
        (tiny(fiber={"bead_radius": math.inf}), r"`fiber.bead_radius` = inf"),
        (tiny(fiber={"model": "soft"}), r"`fiber.model` = 'soft' .*one of 'flexible', 'rigid'"),
        (tiny(hydrodynamics={"level": "FTS"}), r"`hydrodynamics.level` = 'FTS' .*'fts'\. Did you mean 'fts'\?"),
        (
            tiny(flow={"type": "simple_sheer"}),
            r"`flow.type` = 'simple_sheer' .*Did you mean 'simple_shear'",
        ),
        (
            tiny(hydrodynamics={"level": "FTS"}),
            r"`hydrodynamics.level` = 'FTS' .*'free_drain', 'ft', 'fts'",
        ),
        (
            tiny(integrator={"solver": "tsit"}),
            r"`integrator.solver` = 'tsit' .*Did you mean 'tsit5'",
        ),
        (tiny(effects={"stretch": "yes"}), r"`effects.stretch` = 'yes' .*true or false"),
        (
            tiny(effects={"body_force": [0, 1]}),
            r"`effects.body_force` = \[0, 1\] .*3 finite numbers \(force\)",
        ),
        (
            tiny(fiber={"initial": {"direction": [0, 0, 0]}}),
            r"`fiber.initial.direction` .*non-zero vector",
        ),
        (tiny(time={"segment_saves": 0}), r"`time.segment_saves` = 0 .*≥ 1"),
        (tiny(time={"save_interval": 3.0}), r"`time.save_interval` = 3.0 .*≤ time.duration = 2"),
        (
            tiny(time={"save_interval": 0.3}),
            r"`time.save_interval` = 0.3 .*whole fraction of time.duration",
        ),
        (tiny(integrator={"max_steps": 0}), r"`integrator.max_steps` = 0"),
        (
            tiny(fiber={"initial": {"bend_curvature": 0.9}}),
            r"`fiber.initial.bend_curvature` = 0.9 .*\|curvature\| ≤",
        ),
        (tiny(fiber={"bead_radius": {"x": 1}}), r"`fiber.bead_radius` .*not a table"),
        (
            tiny(
                flow={
                    "type": "velocity_gradient",
                    "rate": None,
                    "velocity_gradient": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                }
            ),
            r"traceless",
        ),
    ],
)
def test_bad_value_names_key_value_and_what_is_allowed(d, pattern):
    with pytest.raises(ValueError, match=pattern):
        jf.scene.scene_from_dict(d)


# --- inconsistent options
# -------------------------------------------------------------------------------------


def _without(d, section, key):
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in d.items()}
    d[section].pop(key)
    return d


@pytest.mark.parametrize(
    "d, pattern",
    [
        (
            tiny(fiber={"bend_stiffness": 1.0}),
            r"both `fiber.youngs_modulus` and `fiber.bend_stiffness` are given",
        ),
        (
            tiny(fiber={"youngs_modulus": None, "shear_modulus": 10.0}),
            r"`fiber.shear_modulus` is given without",
        ),
        (
            tiny(fiber={"youngs_modulus": None, "stretch_stiffness": 1.0, "bend_stiffness": 1.0}),
            r"effects.twist is on, so the scene needs .*`fiber.twist_stiffness`",
        ),
        (
            tiny(
                fiber={
                    "youngs_modulus": None,
                    "stretch_stiffness": 1.0,
                    "bend_stiffness": 1.0,
                    "twist_stiffness": 1.0,
                },
                effects={"twist": False},
            ),
            r"`fiber.twist_stiffness` is given but effects.twist = false",
        ),
        (
            tiny(integrator={"solver": "euler"}),
            r"'euler' is a fixed-step solver and needs `integrator.dt0`",
        ),
        (
            tiny(integrator={"solver": "heun", "dt0": 1e-4, "max_steps": 10}),
            r"fixed steps .* exceed integrator.max_steps",
        ),
        (
            tiny(flow={"velocity_gradient": [[0, 1, 0], [0, 0, 0], [0, 0, 0]]}),
            r"`flow.velocity_gradient` is given but flow.type = 'simple_shear'",
        ),
        (tiny(flow={"type": "velocity_gradient", "rate": None}), r"needs `flow.velocity_gradient`"),
        (tiny(flow={"type": "quiescent"}), r"`flow.rate` is given but flow.type = 'quiescent'"),
        (
            tiny(fiber={"rest_shape": "helix", "helix_radius": 2.0}),
            r"'helix' needs `fiber.helix_pitch`",
        ),
        (
            tiny(fiber={"helix_radius": 2.0}),
            r"`fiber.helix_radius` is given but fiber.rest_shape = 'straight'",
        ),
        (
            tiny(fiber={"rest_shape": "helix", "helix_radius": 0.1, "helix_pitch": 0.1}),
            r"cannot hold beads 2 apart",
        ),
        (
            tiny(
                fiber={
                    "n_beads": 12,
                    "rest_shape": "helix",
                    "helix_radius": 2.0,
                    "helix_pitch": 0.5,
                }
            ),
            r"overlap.*raise the pitch",
        ),
        (
            tiny(
                fiber={
                    "rest_shape": "helix",
                    "helix_radius": 2.0,
                    "helix_pitch": 9.0,
                    "initial": {"bend_curvature": 0.1},
                }
            ),
            r"bend_curvature` needs fiber.rest_shape = 'straight'",
        ),
        (tiny(effects={"excluded_volume": True}), r"needs `effects.excluded_volume_stiffness`"),
        (
            tiny(effects={"excluded_volume_stiffness": 5.0}),
            r"given but effects.excluded_volume = false",
        ),
        (
            {**TINY_RIGID, "fiber": {**TINY_RIGID["fiber"], "youngs_modulus": 1.0}},
            r"`fiber.youngs_modulus` is for fiber.model = 'flexible' only",
        ),
        (_without(TINY, "time", "duration"), r"`time.duration` is required \(time\)"),
    ],
)
def test_inconsistent_options_are_rejected(d, pattern):
    with pytest.raises(
        ValueError,
        match=f"Inconsistent scene: .*{pattern}" if "required" not in pattern else pattern,
    ):
        jf.scene.scene_from_dict(d)


def test_missing_stiffness_for_flexible_fiber_is_explained():
    with pytest.raises(ValueError, match="effects.stretch is on, so the scene needs fiber.youngs_modulus"):
        jf.scene.scene_from_dict(_without(TINY, "fiber", "youngs_modulus"))


# --- files
# ------------------------------------------------------------------------------------------------


def test_load_scene_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="No scene file .*nope.toml.*bundled scenes"):
        jf.scene.load_scene(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[fiber\nn_beads = 3\n")
    with pytest.raises(ValueError, match="bad.toml: not valid TOML"):
        jf.scene.load_scene(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[fiber]\nn_beads = -2\n")
    with pytest.raises(ValueError, match=r"wrong.toml: Scene key `fiber.n_beads` = -2"):
        jf.scene.load_scene(wrong)


@pytest.mark.parametrize("name", BUNDLED_SCENES)
def test_bundled_scenes_parse_build_and_round_trip(name):
    scene = jf.scene.load_scene(name)
    problem = jf.scene.build(scene)
    model, save_times, kwargs = problem.model, problem.save_times, problem.options.as_kwargs()
    assert scene.name == name
    assert isinstance(model, jf.RigidFiber if scene["fiber.model"] == "rigid" else jf.FlexibleFiber)
    assert save_times[0] == 0 and save_times[-1] == pytest.approx(scene["time.duration"], rel=EXACT)
    assert np.allclose(np.diff(save_times), scene["time.save_interval"], rtol=EXACT)
    assert set(kwargs) == {"solver", "rtol", "atol", "dt0", "max_steps"}
    again = scene_from_toml(scene.to_toml())
    assert again == scene and again.to_toml() == scene.to_toml()


def test_default_scene_builds_the_documented_fiber():
    scene = jf.scene.default_scene()
    problem = jf.scene.build(scene)
    model, y0, save_times, kwargs = problem.model, problem.y0, problem.save_times, problem.options.as_kwargs()
    assert isinstance(model, jf.FlexibleFiber) and isinstance(y0, FiberState)
    assert y0.positions.shape == (10, 3) and y0.orientations.shape == (10, 4)
    assert [e.name for e in model.energies] == ["stretch", "bend", "twist"]
    assert model.non_slip is not None and type(model.hydrodynamics).__name__ == "ForceTorqueStresslet"
    r = np.asarray(y0.positions[-1] - y0.positions[0])
    assert math.atan2(r[1], r[0]) == pytest.approx(0.3, abs=EXACT) and abs(r[2]) < EXACT
    assert np.linalg.norm(r) == pytest.approx(18.0, rel=EXACT)  # 9 bonds of 2a, touching beads
    ks, kb, kt = jf.psm_stiffness(500.0, 500.0 / 2.6, 1.0)
    assert float(model.energies[1].stiffness) == pytest.approx(kb, rel=EXACT)
    assert float(model.flow.velocity_gradient[0, 1]) == 1.0
    # "auto" resolves to the explicit solver at E* = 500: λ_max = 4 k_s/(6πηa) = 167/time against γ̇ = 1
    assert scene["integrator.solver"] == "auto" and kwargs["solver"] == "tsit5" and len(save_times) == 121
    assert "167" in problem.options.choice and "tsit5" in problem.options.choice


# --- the Scene object
# -----------------------------------------------------------------------------------------


def test_scene_is_immutable_and_replace_revalidates():
    scene = jf.scene.scene_from_dict(TINY)
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.source = "x"
    with pytest.raises(TypeError):
        scene.values["flow.rate"] = 3.0
    faster = scene.replace(**{"flow.rate": 2.0})
    assert faster["flow.rate"] == 2.0 and scene["flow.rate"] == 1.0
    assert scene.with_value("fiber.n_beads", 4)["fiber.n_beads"] == 4
    assert scene.physics_differences(faster) == ["flow.rate"]
    assert scene.with_value("name", "other").physics_differences(scene) == []
    with pytest.raises(ValueError, match="Did you mean 'flow.rate'"):
        scene.replace(**{"flow.rat": 2.0})
    with pytest.raises(ValueError, match="`fiber.bead_radius` = -1.0"):
        scene.with_value("fiber.bead_radius", -1.0)
    with pytest.raises(KeyError, match="Did you mean 'flow.rate'"):
        scene["flow.rates"]
    # removing a key returns it to its default; changing the flow type drops keys it does not take
    assert scene.with_value("flow.rate", None)["flow.rate"] == 1.0
    quiet = scene.replace(**{"flow.type": "quiescent", "flow.rate": None})
    assert quiet["flow.rate"] is None and jf.scene.build(quiet).model.flow is None


def test_to_dict_and_to_toml_are_fully_resolved():
    scene = jf.scene.scene_from_dict(TINY)
    d = scene.to_dict()
    assert d["fiber"]["shear_modulus"] == pytest.approx(100.0 / 2.6, rel=EXACT)
    assert d["effects"]["non_slip"] is True and "body_force" not in d["effects"]
    assert tomllib.loads(scene.to_toml()) == d
    assert jf.scene.scene_from_dict(d) == scene


def test_keys_table_documents_every_key_with_its_unit():
    text, md = keys_table(), keys_table(markdown=True)
    for key, spec in SCENE_KEYS.items():
        assert key in text and f"`{key}` | {spec.unit} |" in md


# --- from scene to model
# --------------------------------------------------------------------------------------


def test_effects_that_are_off_are_absent_from_the_model():
    scene = jf.scene.scene_from_dict(
        tiny(
            effects={"twist": False, "non_slip": False, "body_force": [0.0, 0.0, -1.0]},
            flow={"type": "quiescent", "rate": None},
        )
    )
    model = jf.scene.build(scene).model
    assert [e.name for e in model.energies] == ["stretch", "bend", "body_force"]
    assert model.non_slip is None and model.flow is None
    ev = jf.scene.build(
        jf.scene.scene_from_dict(tiny(effects={"excluded_volume": True, "excluded_volume_stiffness": 7.0}))
    ).model
    assert [e.name for e in ev.energies][-1] == "excluded_volume"


@pytest.mark.parametrize("rest", ["straight", "helix"])
def test_initial_placement_rotates_positions_and_frames_together(rest):
    helix = {"rest_shape": "helix", "helix_radius": 1.5, "helix_pitch": 8.0} if rest == "helix" else {}
    d = np.array([1.0, 2.0, 2.0]) / 3
    base = tiny(fiber={"n_beads": 5, **helix})
    placed = tiny(
        fiber={
            "n_beads": 5,
            **helix,
            "initial": {
                "center": [1.0, -2.0, 3.0],
                "direction": list(3 * d),
                "rotation_angle": 0.7,
            },
        }
    )
    problem = jf.scene.build(jf.scene.scene_from_dict(base))
    y0 = problem.y0
    problem = jf.scene.build(jf.scene.scene_from_dict(placed))
    m1, y1 = problem.model, problem.y0
    x1 = np.asarray(y1.positions)
    assert np.allclose(x1.mean(axis=0), [1.0, -2.0, 3.0], atol=EXACT)
    # a rigid motion of the rest shape: zero elastic energy and zero non-slip residual
    energy, residual = _energy_and_residual(m1, y1)
    assert float(energy) == pytest.approx(0.0, abs=1e-18)
    assert np.max(np.abs(np.asarray(residual))) < EXACT
    if rest == "straight":
        r = x1[-1] - x1[0]
        assert np.allclose(r / np.linalg.norm(r), d, atol=EXACT)

    # frames turned with the shape: body-frame bond vectors are the same before and after
    def body_bonds(y):
        b = np.diff(np.asarray(y.positions), axis=0)
        return np.stack([host_to_matrix(q).T @ v for q, v in zip(np.asarray(y.orientations), b, strict=False)])

    assert np.allclose(body_bonds(y0), body_bonds(y1), atol=1e-12)


def test_bend_curvature_starts_from_a_planar_arc_that_satisfies_non_slip():
    kappa = 0.1
    problem = jf.scene.build(jf.scene.scene_from_dict(tiny(fiber={"n_beads": 6, "initial": {"bend_curvature": kappa}})))
    model, y0 = problem.model, problem.y0
    x = np.asarray(y0.positions)
    # circle through three beads has radius 1/κ
    a, b, c = x[0], x[2], x[5]
    area2 = np.linalg.norm(np.cross(b - a, c - a))
    radius = np.linalg.norm(b - a) * np.linalg.norm(c - b) * np.linalg.norm(c - a) / (2 * area2)
    assert radius == pytest.approx(1 / kappa, rel=1e-10)
    assert np.allclose(np.linalg.norm(np.diff(x, axis=0), axis=1), 2.0, rtol=EXACT)
    energy, residual = _energy_and_residual(model, y0)
    assert np.max(np.abs(np.asarray(residual))) < EXACT
    assert float(energy) > 0  # bent, so it will relax


def test_rigid_scene_builds_center_and_orientation():
    scene = jf.scene.scene_from_dict(
        {
            **TINY_RIGID,
            "fiber": {
                **TINY_RIGID["fiber"],
                "initial": {"center": [0, 5, 0], "direction": [0, 1, 0]},
            },
        }
    )
    problem = jf.scene.build(scene)
    model, y0 = problem.model, problem.y0
    assert isinstance(y0, jf.RigidState) and model.body_force is not None
    x = np.asarray(model.bead_positions(y0))
    assert np.allclose(x.mean(axis=0), [0, 5, 0], atol=EXACT)
    assert np.allclose(x[:, 0], 0, atol=EXACT) and np.allclose(np.diff(x[:, 1]), 2.0, atol=EXACT)


def test_renamed_effect_keys_still_work_with_a_deprecation_message():
    """`effects.bending` / `effects.torsion` (the names before one vocabulary per term) still work."""
    with pytest.warns(DeprecationWarning, match=r"`effects.bending` is deprecated; it is now `effects.bend`"):
        old = jf.scene.scene_from_dict(tiny(effects={"bending": False}))
    with pytest.warns(DeprecationWarning, match=r"`effects.torsion` is deprecated; it is now `effects.twist`"):
        old_t = jf.scene.scene_from_dict({**tiny(), "effects.torsion": False})
    assert old["effects.bend"] is False and old_t["effects.twist"] is False
    assert old.values == jf.scene.scene_from_dict(tiny(effects={"bend": False})).values
