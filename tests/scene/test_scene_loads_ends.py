"""Scene keys for loads on chosen beads and held ends: validation, did-you-mean, round trip, what the build makes."""

import numpy as np
import pytest

import jaxfiber as jf
from jaxfiber.energy import SineProfile, StepProfile


def _scene(model="flexible", n=5, **sections):
    d = {
        "fiber": {"model": model, "n_beads": n, **({"youngs_modulus": 100.0} if model == "flexible" else {})},
        "hydrodynamics": {"level": "free_drain"},
        "time": {"duration": 1.0, "save_interval": 0.5},
    }
    d.update(sections)
    return d


@pytest.mark.parametrize(
    "sections, pattern",
    [
        (dict(loads={"beads": [5], "force": [0, 1, 0]}), r"`loads.beads` = \[5\].*from -5 to 4"),
        (dict(loads={"beads": [1, -4], "force": [0, 1, 0]}), r"each bead once"),
        (dict(loads={"beads": [1], "forse": [0, 1, 0]}), r"`forse` in section \[loads\].*Did you mean 'force'\?"),
        (dict(loads={"beads": [1]}), r"without `loads.force`"),
        (dict(loads={"force": [0, 1, 0]}), r"`loads.force` is given without `loads.beads`"),
        (dict(loads={"beads": [0, 1], "force": [[0, 1, 0]] * 3}), r"one per bead \(2\)"),
        (dict(loads={"beads": [0.5], "force": [0, 1, 0]}), r"`loads.beads` = \[0.5\].*list of integers"),
        (dict(loads={"beads": [1], "force": [0, 1]}), r"`loads.force`.*list of 3 finite numbers"),
        (dict(loads={"beads": [1], "force": [0, 1, 0], "profile": "sin"}), r"Did you mean 'sine'\?"),
        (dict(loads={"beads": [1], "force": [0, 1, 0], "profile": "sine"}), r"needs `loads.frequency`"),
        (dict(loads={"beads": [1], "force": [0, 1, 0], "frequency": 1.0}), r"`loads.frequency` is given but"),
        (
            dict(loads={"beads": [1], "force": [0, 1, 0], "profile": "steps", "step_times": [1.0, 0.5]}),
            r"needs `loads.step_factors`",
        ),
        (
            dict(
                loads={
                    "beads": [1],
                    "force": [0, 1, 0],
                    "profile": "steps",
                    "step_times": [1.0, 0.5],
                    "step_factors": [1, 0, 1],
                }
            ),
            r"strictly increasing",
        ),
        (
            dict(
                loads={"beads": [1], "force": [0, 1, 0], "profile": "steps", "step_times": [1.0], "step_factors": [1]}
            ),
            r"2 factors",
        ),
        (dict(loads={"profile": "sine", "frequency": 1.0}), r"without `loads.beads`"),
        (dict(ends={"first": "clamp"}), r"`ends.first` = 'clamp'.*Did you mean 'clamped'\?"),
        (dict(ends={"frist": "clamped"}), r"`frist` in section \[ends\].*Did you mean 'first'\?"),
        (dict(ends={"first_axis": [0, 0, 1]}), r"`ends.first_axis` is given but ends.first = 'free'"),
        (dict(ends={"first": "pinned", "first_axis": [0, 0, 0]}), r"`ends.first_axis`.*non-zero"),
    ],
)
def test_bad_loads_and_ends_name_the_key_and_what_is_allowed(sections, pattern):
    with pytest.raises(ValueError, match=pattern):
        jf.scene.scene_from_dict(_scene(**sections))


@pytest.mark.parametrize(
    "model, n, ends, pattern",
    [
        ("flexible", 2, {"first": "clamped", "last": "tethered"}, r"fiber.n_beads ≥ 3"),
        ("flexible", 1, {"first": "tethered"}, r"fiber.n_beads ≥ 2"),
        ("rigid", 4, {"first": "clamped"}, r"rigid fiber takes one tethered end"),
        ("rigid", 4, {"first": "tethered", "last": "tethered"}, r"rigid fiber takes one tethered end"),
    ],
)
def test_ends_must_fit_the_model(model, n, ends, pattern):
    with pytest.raises(ValueError, match=pattern):
        jf.scene.scene_from_dict(_scene(model, n, ends=ends))


def test_loads_and_ends_build_into_the_model_and_round_trip():
    """One shared force on two beads (negative index), a per-bead torque, a sine profile, a pinned end with a
    hinge axis (normalised) and a clamped end: the build makes exactly these; TOML round trip is exact."""
    scene = jf.scene.scene_from_dict(
        _scene(
            loads={
                "beads": [1, -1],
                "force": [0.0, 2.0, 0.0],
                "torque": [[0, 0, 1.0], [0, 0, -1.0]],
                "profile": "sine",
                "frequency": 0.5,
            },
            ends={"first": "pinned", "first_axis": [0, 0, 2.0], "last": "clamped"},
        )
    )
    assert scene["loads.phase"] == 0.0 and scene["ends.first_axis"] == (0.0, 0.0, 1.0)
    again = jf.scene.scene_from_toml(scene.to_toml())
    assert again == scene and again.to_toml() == scene.to_toml()
    problem = jf.scene.build(scene)
    model = problem.model
    assert model.loads.beads == (1, 4) and isinstance(model.loads.profile, SineProfile)
    np.testing.assert_array_equal(model.loads.force, [[0, 2.0, 0], [0, 2.0, 0]])
    np.testing.assert_array_equal(model.loads.torque, [[0, 0, 1.0], [0, 0, -1.0]])
    holds = [(e.bead, e.hold) for e in model.ends.ends]
    assert holds == [(0, "pinned"), (4, "clamped")]
    np.testing.assert_array_equal(model.ends.ends[1].point, problem.y0.positions[-1])
    d = model.diagnostics(problem.y0, 0.5)
    assert {"forces/loads", "torques/loads", "forces/ends", "torques/ends"} <= set(d)
    np.testing.assert_allclose(d["torques/loads"][1], [0, 0, np.sin(2 * np.pi * 0.5 * 0.5)], rtol=1e-14)


def test_no_loads_no_ends_by_default_and_rigid_pivot_with_steps():
    plain = jf.scene.build(jf.scene.scene_from_dict(_scene())).model
    assert plain.loads is None and plain.ends is None
    scene = jf.scene.scene_from_dict(
        _scene(
            "rigid",
            4,
            loads={"beads": [-1], "force": [0, 1, 0], "profile": "steps", "step_times": [2.0], "step_factors": [1, 0]},
            ends={"last": "tethered"},
        )
    )
    model = jf.scene.build(scene).model
    assert model.tether.bead == 3 and isinstance(model.loads.profile, StepProfile)


@pytest.mark.parametrize("name", ["cantilever", "tethered_rigid", "clamped_flow"])
def test_bundled_scenes_of_held_fibers_hold_them(name):
    problem = jf.scene.build(jf.scene.load_scene(name))
    held = problem.model.tether if name == "tethered_rigid" else problem.model.ends
    assert held is not None
