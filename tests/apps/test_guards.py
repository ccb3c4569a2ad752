"""Memory guards: runs and sweeps the machine cannot hold are refused at once, with the estimate and the way out."""

import resource
import time

import pytest
from scene_cases import TINY, tiny, toml_of

import jaxfiber as jf
import jaxfiber.apps._run_guard as guard
from jaxfiber.cli._main import main

QUICK_S = 10.0  # a refusal builds and compiles nothing
MAX_GROWTH = 200e6  # bytes a refusal may add to the process's peak (1e8 values would be ≥ 800 MB)


def test_a_billion_beads_is_refused_quickly_with_the_estimate_and_the_way_out(tmp_path, capsys):
    scene_file = tmp_path / "huge.toml"
    scene_file.write_text(toml_of(tiny(fiber={"n_beads": 1_000_000_000})))
    started = time.perf_counter()
    assert main(["run", str(scene_file), "-o", str(tmp_path / "huge.h5"), "-q"]) == 2
    assert time.perf_counter() - started < QUICK_S
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("jaxfiber: error: This run needs about"), err
    assert "N = 1000000000" in err and "available" in err and "fewer beads" in err
    assert "--ignore-memory-limit" in err and not (tmp_path / "huge.h5").exists()


def test_a_hundred_million_member_sweep_is_refused_before_any_member_is_made(tmp_path, capsys):
    started = time.perf_counter()
    vary = "fiber.youngs_modulus=geomspace(100,1000,100000000)"
    assert main(["sweep", "rigid_shear", "--vary", vary, "-o", str(tmp_path / "s.h5"), "-q"]) == 2
    assert time.perf_counter() - started < QUICK_S
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "This sweep of 100,000,000 members" in err, err
    assert "fewer values" in err and "--chunk-size" in err and "--ignore-memory-limit" in err


@pytest.mark.parametrize("vary", ["100,geomspace(100,1000,100000000)", "100,200,linspace(1,2,100000000),300"])
def test_a_huge_range_mixed_with_plain_values_is_refused_without_growing(tmp_path, capsys, vary):
    """The range is counted, not made: no 1e8-value list (≥ 0.8 GB) appears before the refusal."""
    peak_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # bytes (Linux reports KiB)
    started = time.perf_counter()
    argv = ["sweep", "rigid_shear", "--vary", f"fiber.youngs_modulus={vary}", "-o", str(tmp_path / "s.h5"), "-q"]
    assert main(argv) == 2
    assert time.perf_counter() - started < QUICK_S
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - peak_before < MAX_GROWTH
    err = capsys.readouterr().err.strip()
    members = 100_000_000 + vary.count(",") - 2
    assert len(err.splitlines()) == 1 and f"This sweep of {members:,} members" in err, err
    assert "fewer values" in err and "--chunk-size" in err and "--ignore-memory-limit" in err
    assert not (tmp_path / "s.h5").exists()


def test_the_chunk_counts_in_a_sweep_estimate(monkeypatch):
    scene = jf.scene.scene_from_dict(tiny(fiber={"n_beads": 2000}))  # dense matrices of 2000 beads per member
    monkeypatch.setattr(guard, "available_memory", lambda: 64e9)
    vary = {"fiber.youngs_modulus": list(range(1, 101))}
    with pytest.raises(MemoryError, match=r"100 members, 100 per chunk"):
        guard.check_sweep_memory(scene, vary, zip=False, chunk_size=None, flag="F")
    guard.check_sweep_memory(scene, vary, zip=False, chunk_size=1, flag="F")  # one member at a time fits


def test_estimates_grow_as_n_squared_and_spare_small_runs():
    small = guard.run_memory(jf.scene.scene_from_dict(TINY))
    assert small["total"] < 1e9 and small["total"] < guard.available_memory()
    a, b = (guard.run_memory(jf.scene.scene_from_dict(tiny(fiber={"n_beads": n})))["solver"] for n in (100, 200))
    assert b == pytest.approx(4 * a)
    fts, fd = (
        guard.run_memory(jf.scene.scene_from_dict(tiny(fiber={"n_beads": 100}, hydrodynamics={"level": lv})))
        for lv in ("fts", "free_drain")
    )
    assert fts["solver"] > fd["solver"]


def test_the_override_runs_what_the_guard_refuses(tmp_path, monkeypatch):
    monkeypatch.setattr(guard, "available_memory", lambda: 1e6)  # a machine of 1 MB
    scene = jf.scene.scene_from_dict(TINY)
    with pytest.raises(MemoryError, match="override with --ignore-memory-limit"):
        jf.apps.run_scene(scene, tmp_path / "a.h5", progress=False)
    assert not (tmp_path / "a.h5").exists()
    result = jf.apps.run_scene(scene, tmp_path / "a.h5", progress=False, max_segments=1, check_memory=False)
    assert result.segments == 1


def test_a_billion_bead_fit_is_refused_before_its_problem_is_built(tmp_path, capsys):
    """The estimate comes from the scene's keys: no 1e9-bead state is made, the target is not even read."""
    scene_file = tmp_path / "huge.toml"
    scene_file.write_text(toml_of(tiny(fiber={"n_beads": 1_000_000_000}, hydrodynamics={"level": "fts"})))
    started = time.perf_counter()
    argv = ["fit", str(scene_file), "--target", str(tmp_path / "absent.h5"), "-o", str(tmp_path / "fit.h5")]
    assert main(argv) == 2
    assert time.perf_counter() - started < QUICK_S
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("jaxfiber: error: This fit needs about"), err
    assert "N = 1000000000" in err and "dense fts" in err and "available" in err
    assert "fewer beads" in err and "a cheaper level" in err and "--ignore-memory-limit" in err
    assert not (tmp_path / "fit.h5").exists()


def test_the_fit_override_gets_past_the_guard(tmp_path, capsys, monkeypatch):
    """On a 1 MB machine the fit is refused; with the flag it goes on (and stops at the absent target, which is
    read after the guard, before anything compiles)."""
    monkeypatch.setattr(guard, "available_memory", lambda: 1e6)
    scene_file = tmp_path / "tiny.toml"
    scene_file.write_text(toml_of(TINY))
    argv = ["fit", str(scene_file), "--target", str(tmp_path / "absent.h5"), "-o", str(tmp_path / "fit.h5")]
    assert main(argv) == 2
    assert "This fit needs about" in capsys.readouterr().err
    assert main([*argv, "--ignore-memory-limit"]) == 2
    err = capsys.readouterr().err
    assert "absent.h5" in err and "memory" not in err, err
    problem = jf.scene.build(jf.scene.scene_from_dict(TINY))
    with pytest.raises(MemoryError, match="This fit needs about .*the direct adjoint.*recursive_checkpoint adjoint"):
        jf.apps.fit(problem, tmp_path / "absent.h5", ("k_b",), adjoint="direct", progress=False)
    with pytest.raises(FileNotFoundError, match="absent.h5"):
        jf.apps.fit(problem, tmp_path / "absent.h5", ("k_b",), progress=False, check_memory=False)


def test_fit_estimates_grow_as_n_squared_by_adjoint_and_agree_for_scene_and_problem():
    scenes = {n: jf.scene.scene_from_dict(tiny(fiber={"n_beads": n}, hydrodynamics={"level": "fts"})) for n in (5, 10)}
    assert guard._fit_size(scenes[5]) == guard._fit_size(jf.scene.build(scenes[5])) == (5, "fts")
    a, b = (guard.fit_memory(n, "fts", "recursive_checkpoint")["solver"] for n in (100, 200))
    assert b == pytest.approx(4 * a)
    assert guard.fit_memory(100, "fts", "direct")["solver"] > 10 * a
    assert guard.fit_memory(100, "free_drain", "recursive_checkpoint")["solver"] < a
    small = guard.fit_memory(10, "fts", "recursive_checkpoint")["total"]
    assert small < 1e9 and small < guard.available_memory()  # the fits the tests run are never refused
    assert guard._fit_size(lambda: scenes[5]) is None  # a builder is not run to be estimated
