"""Memory guards: runs and sweeps the machine cannot hold are refused at once, with the estimate and the way out."""

import time

import pytest
from scene_cases import TINY, tiny, toml_of

import jaxfiber as jf
import jaxfiber.apps._run_guard as guard
from jaxfiber.cli._main import main

QUICK_S = 10.0  # a refusal builds and compiles nothing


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
