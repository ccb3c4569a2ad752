"""The `jaxfiber` command line: run, plot, scene; one-line errors (exit 2); the default scene."""

import argparse
import subprocess
import sys
import time
import tomllib

import numpy as np
import pytest
from scene_cases import TINY, tiny, toml_of

import jaxfiber as jf
from jaxfiber.analysis import rigid_in_plane_orbit
from jaxfiber.cli import main

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def tiny_toml(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(toml_of(TINY))
    return path


def test_run_writes_output_and_prints_summary(tiny_toml, tmp_path, capsys):
    out = tmp_path / "tiny.h5"
    assert main(["run", str(tiny_toml), "-o", str(out)]) == 0
    captured = capsys.readouterr()
    assert "scene 'tiny'" in captured.out and "status successful" in captured.out
    assert "N = 3 beads" in captured.out and "solver steps" in captured.out
    assert "100.0%" in captured.err  # the progress bar
    assert jf.io.read_output(out)["attrs"]["status"] == "successful"
    # plotting it makes a PNG
    png = tmp_path / "fig.png"
    assert main(["plot", str(out), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    # an existing output is not overwritten without --force; --quiet prints nothing
    assert main(["run", str(tiny_toml), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "already exists" in err and "--force" in err
    assert main(["run", str(tiny_toml), "-o", str(out), "--quiet", "--force"]) == 0
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize(
    "text, message",
    [
        ("[fiber]\nradius = 1.0\n", "Unknown scene key `radius` in section [fiber]"),
        ("[fiber]\nbead_radius = -1.0\n", "`fiber.bead_radius` = -1.0 is not allowed"),
        ("[fiber\n", "not valid TOML"),
    ],
)
def test_bad_scene_exits_2_with_one_line(tmp_path, capsys, text, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert main(["run", str(bad), "-o", str(tmp_path / "x.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("jaxfiber: error: ") and message in err
    assert str(bad) in err
    assert not (tmp_path / "x.h5").exists()


def test_missing_files_exit_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "none.toml")]) == 2
    assert "No scene file" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "none.h5")]) == 2
    assert "No output file" in capsys.readouterr().err


def test_failed_run_exits_1_with_the_reason(tmp_path, capsys):
    scene = tmp_path / "fails.toml"
    scene.write_text(toml_of(tiny(integrator={"max_steps": 4})))  # the same program as test_io's failing run
    assert main(["run", str(scene), "-o", str(tmp_path / "fails.h5"), "--quiet"]) == 1
    assert "jaxfiber: run failed: the solver reached max_steps" in capsys.readouterr().err


def test_scene_subcommand_shows_default_keys_and_list(capsys):
    assert main(["scene", "--show-default"]) == 0
    text = capsys.readouterr().out
    assert jf.scene.scene_from_dict(tomllib.loads(text)) == jf.scene.default_scene()
    assert main(["scene", "--keys"]) == 0
    keys = capsys.readouterr().out
    assert "fiber.bead_radius" in keys and "force/length²" in keys and "1/time" in keys
    assert main(["scene", "--list"]) == 0
    assert "rigid_shear" in capsys.readouterr().out.split()


def test_default_scene_runs_from_the_command_line(tmp_path):
    """`jaxfiber run` without a scene runs the default scene (fresh process, compile included)."""
    out = tmp_path / "default.h5"
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "jaxfiber.cli", "run", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    wall = time.perf_counter() - start
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "scene 'default'" in proc.stdout and "status successful" in proc.stdout
    data = jf.io.read_output(out)
    assert data["time"].shape == (121,) and data["positions"].shape == (121, 10, 3)
    assert data["attrs"]["status"] == "successful"
    print(f"default scene: {wall:.1f} s wall in a fresh process")
    # the run's rheology: a soft fiber (E* = 500) turns faster than the rigid chain, bends (not rigid rotation)
    # and, bent, carries a positive first normal-stress coefficient; the rigid value comes from the quadrature
    attrs = data["attrs"]
    assert "rotation period T" in proc.stdout and "orbit class" in proc.stdout
    rigid = rigid_in_plane_orbit(
        jf.straight_positions(10, 2.0), bead_radius=1.0, viscosity=1.0, hydrodynamics="fts", n_angles=64
    )
    assert 0.8 * float(rigid["period_strain"]) < attrs["rotation_period"] < float(rigid["period_strain"])
    assert attrs["orbit_class"] in ("springy_rotation", "s_turn")
    assert attrs["mean_n1"] > 0 and attrs["mean_intrinsic_viscosity"] < float(rigid["mean_intrinsic_viscosity"])
    assert np.isinf(attrs["orbit_constant"])  # it starts and stays in the shear plane


def test_every_subcommand_help_lists_all_its_options(capsys):
    from jaxfiber.cli._main import SUBCOMMANDS, parser

    with pytest.raises(SystemExit) as exit_:
        main(["scene", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert all(option in text for option in ("--show-default", "--keys", "--list"))
    subparsers = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert set(subparsers.choices) == set(SUBCOMMANDS)
    for name, sub in subparsers.choices.items():
        text = sub.format_help()
        for action in sub._actions:
            for option in action.option_strings:
                assert option in text, f"`jaxfiber {name} --help` does not list {option}"


def test_interrupted_run_prints_the_resume_command(tmp_path, capsys, monkeypatch):
    out = tmp_path / "my run.h5"

    def interrupted(scene, output, **kwargs):
        out.write_bytes(b"")  # the file exists: what was committed is in it
        raise KeyboardInterrupt

    monkeypatch.setattr(jf.apps, "run_scene", interrupted)
    assert main(["run", "rigid_shear", "-o", str(out)]) == 130
    err = capsys.readouterr().err.strip()
    assert err == f"jaxfiber: interrupted; continue with `jaxfiber run rigid_shear -o '{out}' --resume`"
