"""Messages for the inputs that used to get unhelpful ones (issue 13): each names the file, key or value."""

import numpy as np
import pytest
from scene_cases import TINY, tiny, toml_of

import jaxfiber as jf
from jaxfiber.apps._run_result import format_rheology, rheology_summary
from jaxfiber.cli._main import main
from jaxfiber.cli._sweep import parse_vary
from jaxfiber.io import TrajectoryFile


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("jaxfiber: error: "), err
    return err


def test_a_binary_scene_file_is_named(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_bytes(b"\x89HDF\r\n\x1a\n\x00\x00\xff\xfe")
    assert main(["run", str(scene), "-o", str(tmp_path / "x.h5")]) == 2
    err = _one_line_error(capsys)
    assert str(scene) in err and "not a text scene file" in err and "TOML" in err
    with pytest.raises(ValueError, match="scene.toml: not a text scene file"):
        jf.scene.load_scene(scene)


@pytest.mark.parametrize("content", [b"not an HDF5 file at all\n", b"\x89HDF\r\n\x1a\n"])  # text; a truncated file
def test_a_file_that_is_not_hdf5_is_named_by_plot_resume_and_fit(tmp_path, capsys, content):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(content)
    scene = tmp_path / "tiny.toml"
    scene.write_text(toml_of(TINY))
    assert main(["plot", str(bad)]) == 2
    err = _one_line_error(capsys)
    assert repr(str(bad)) in err and "not a readable HDF5 trajectory file" in err
    assert main(["run", str(scene), "-o", str(bad), "--resume"]) == 2
    assert repr(str(bad)) in _one_line_error(capsys)
    assert main(["fit", str(scene), "--target", str(bad), "--params", "k_b", "-o", str(tmp_path / "f.h5")]) == 2
    err = _one_line_error(capsys)
    assert repr(str(bad)) in err and "not HDF5, or truncated" in err
    for read in (jf.io.read_output, jf.io.read_sweep, jf.io.read_fit):
        with pytest.raises(ValueError, match="bad.h5' is not a readable HDF5"):
            read(bad)


def test_a_truncated_run_output_is_named(tmp_path, capsys):
    whole = tmp_path / "whole.h5"
    with TrajectoryFile.create(whole, {"scene": "x"}, chunk=2) as f:
        f.append({"time": np.arange(4.0), "positions": np.zeros((4, 3, 3))})
    cut = tmp_path / "cut.h5"
    cut.write_bytes(whole.read_bytes()[:700])
    assert main(["plot", str(cut)]) == 2
    err = _one_line_error(capsys)
    assert repr(str(cut)) in err and "truncated" in err


@pytest.mark.parametrize(
    "text, values",
    [
        ("fiber.youngs_modulus=linspace(300,1000,5)", [300, 475, 650, 825, 1000]),
        ("fiber.youngs_modulus=linspace(300, 1000, 5)", [300, 475, 650, 825, 1000]),
        ("fiber.youngs_modulus=geomspace(100,1000,2),2000", [100, 1000, 2000]),
        ("fiber.youngs_modulus=100,linspace(300,1000,2)", [100, 300, 1000]),
        ("fiber.youngs_modulus=linspace(1,2,1e1)", list(np.linspace(1, 2, 10))),
    ],
)
def test_vary_ranges_are_parsed_with_their_commas(text, values):
    key, parsed = parse_vary(text)
    assert key == "fiber.youngs_modulus"
    np.testing.assert_allclose(np.asarray(list(parsed), float), values, rtol=1e-15)


@pytest.mark.parametrize(
    "text, why",
    [
        ("fiber.youngs_modulus=linspace(300,1000)", "'linspace(300,1000)' is not a value"),
        ("fiber.youngs_modulus=lnspace(300,1000,5)", "'lnspace(300,1000,5)' is not a value"),
        ("fiber.youngs_modulus=linspace(300,1000,2.5)", "n a whole number >= 1"),
        ("fiber.youngs_modulus=linspace(a,1000,5)", "needs numbers a, b, n"),
        ("fiber.youngs_modulus=geomspace(-1,1000,5)", "geomspace needs a and b of one sign"),
    ],
)
def test_bad_vary_values_name_the_key_and_what_is_valid(tmp_path, capsys, text, why):
    with pytest.raises(ValueError, match=r"--vary fiber\.youngs_modulus: .*linspace\(a,b,n\) / geomspace\(a,b,n\)"):
        parse_vary(text)
    assert main(["sweep", "rigid_shear", "--vary", text, "-o", str(tmp_path / "s.h5")]) == 2
    err = _one_line_error(capsys)
    assert "--vary fiber.youngs_modulus" in err and why in err


def test_a_huge_range_is_not_made_until_read():
    key, values = parse_vary("fiber.youngs_modulus=geomspace(100,1000,100000000)")
    assert len(values) == 100_000_000 and values._values is None and "geomspace(100, 1000, 100000000)" in repr(values)


@pytest.mark.parametrize("text", ["100,geomspace(100,1000,100000000)", "geomspace(100,1000,100000000),5,6"])
def test_a_huge_range_mixed_with_plain_values_is_not_made_until_read(text):
    key, values = parse_vary(f"fiber.youngs_modulus={text}")
    assert len(values) == 100_000_000 + text.count(",") - 2 and values._values is None
    assert all(getattr(piece, "_values", None) is None for piece in values.pieces)
    assert "geomspace(100, 1000, 100000000)" in repr(values)


def test_fit_refuses_learning_rate_nan_naming_the_flag_and_what_is_valid(tmp_path, capsys):
    """Refused before the target is read or anything compiles (the target file does not even exist)."""
    scene = tmp_path / "tiny.toml"
    scene.write_text(toml_of(TINY))
    out = tmp_path / "fit.h5"
    argv = ["fit", str(scene), "--target", str(tmp_path / "absent.h5"), "--learning-rate", "nan", "-o", str(out)]
    assert main(argv) == 2
    err = _one_line_error(capsys)
    assert "--learning-rate" in err and "must be a finite number > 0" in err and "got nan" in err, err
    assert "optimizer's default" in err and not out.exists()


def test_a_level_in_the_wrong_case_gets_a_case_hint_naming_the_key_and_file(tmp_path, capsys):
    scene = tmp_path / "upper.toml"
    scene.write_text(toml_of(tiny(hydrodynamics={"level": "FTS"})))
    assert main(["run", str(scene), "-o", str(tmp_path / "x.h5")]) == 2
    err = _one_line_error(capsys)
    assert "`hydrodynamics.level` = 'FTS'" in err and "'free_drain', 'ft', 'fts'" in err, err
    assert err.endswith("Did you mean 'fts'?") and str(scene) in err


@pytest.mark.parametrize("scene_arg", [None, "scene file"])
def test_the_interrupt_hint_names_the_real_scene_and_output(tmp_path, capsys, monkeypatch, scene_arg):
    """No `SCENE`/`OUT.h5` placeholders: the hint is the command to paste (the default scene needs no name)."""
    out = tmp_path / "my out.h5"
    argv = ["run", "-o", str(out)]
    if scene_arg is not None:
        scene = tmp_path / "my scene.toml"
        scene.write_text(toml_of(TINY))
        argv.insert(1, str(scene))

    def interrupted(scene, output, **kwargs):
        out.write_bytes(b"")
        raise KeyboardInterrupt

    monkeypatch.setattr(jf.apps, "run_scene", interrupted)
    assert main(argv) == 130
    err = capsys.readouterr().err.strip()
    shown = "" if scene_arg is None else f" '{tmp_path / 'my scene.toml'}'"
    assert err == f"jaxfiber: interrupted; continue with `jaxfiber run{shown} -o '{out}' --resume`", err
    assert "SCENE" not in err and "OUT.h5" not in err


def test_a_shear_run_with_one_saved_state_says_so_not_no_shear(tmp_path):
    path = tmp_path / "one.h5"
    with TrajectoryFile.create(path, {"scene": "x", "model": "flexible"}, chunk=2) as f:
        f.append(
            {
                "time": np.zeros(1),
                "positions": np.zeros((1, 3, 3)),
                "angle": np.zeros(1),
                "intrinsic_viscosity": np.ones(1),
                "n1": np.ones(1),
                "n2": np.ones(1),
            }
        )
        summary = rheology_summary(f, 1.0)
    text = format_rheology(summary)
    assert "L_xy = 0" not in text and "no simple-shear" not in text
    assert "simple shear, but the run saved 1 state(s)" in text
    assert format_rheology(None) == "  rheology: none (no simple-shear component, L_xy = 0)"
