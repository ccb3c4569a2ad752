"""Sweeps: one compiled vmapped program, equal to individual runs, per-member failures, chunking, devices, dask."""

import os
import subprocess
import sys
import textwrap

import equinox as eqx
import jax
import numpy as np
import pytest

from jaxfiber.apps import solve_batch, sweep
from jaxfiber.cli import main
from jaxfiber.cli._sweep import parse_vary
from jaxfiber.io import read_sweep
from jaxfiber.scene import build, scene_from_dict

BATCH_RTOL = 1e-10  # vmapped/chunked/sharded vs single runs: the same arithmetic up to reassociation
BATCH_ATOL = 1e-12  # length

CHUNK = 4  # every chunked sweep below uses this batch shape, so they share one compilation


def base_scene():
    """4 beads in shear, free drain; max_steps = 300 is ample for k_b ≤ 100 and too few for k_b = 1e6."""
    return scene_from_dict(
        {
            "fiber": {
                "n_beads": 4,
                "stretch_stiffness": 100.0,
                "bend_stiffness": 10.0,
                "twist_stiffness": 5.0,
            },
            "flow": {"type": "simple_shear", "rate": 1.0},
            "hydrodynamics": {"level": "free_drain"},
            "time": {"duration": 2.0, "save_interval": 0.5},
            "integrator": {"max_steps": 300},
        }
    )


VARY = {"fiber.bend_stiffness": [5.0, 10.0, 20.0], "fiber.initial.angle": [0.2, 0.5]}


@pytest.fixture(scope="module")
def chunked():
    before = eqx.debug.get_num_traces(solve_batch)
    result = sweep(base_scene(), VARY, chunk_size=CHUNK, progress=False)
    return result, eqx.debug.get_num_traces(solve_batch) - before


def test_outer_grid_is_c_ordered_first_key_slowest(chunked):
    result, _ = chunked
    assert result.grid == "outer" and result.shape == (3, 2) and result.n_members == 6
    np.testing.assert_array_equal(result.values["fiber.bend_stiffness"], [5, 5, 10, 10, 20, 20])
    np.testing.assert_array_equal(result.values["fiber.initial.angle"], [0.2, 0.5] * 3)
    assert result.grid_view("positions").shape == (3, 2, 5, 4, 3)
    assert result.scenes[3]["fiber.bend_stiffness"] == 10.0
    np.testing.assert_allclose(result.scenes[3]["fiber.initial.direction"], (np.cos(0.5), np.sin(0.5), 0.0))


def test_sweep_compiles_once_for_all_chunks(chunked):
    result, traces = chunked
    assert result.n_chunks == 2 and result.chunk_size == CHUNK  # 6 members: 4 + (2 padded to 4)
    assert traces <= 1  # 0 when an earlier test compiled the same batch shape
    before = eqx.debug.get_num_traces(solve_batch)
    again = sweep(
        base_scene(),
        {"fiber.bend_stiffness": [7.0, 8.0, 9.0, 11.0, 12.0]},
        chunk_size=CHUNK,
        progress=False,
    )
    assert eqx.debug.get_num_traces(solve_batch) == before, "new values (and a new padding) must not recompile"
    assert again.n_traces == 0 and again.ok.all()


def test_sweep_members_equal_individual_runs(chunked):
    result, _ = chunked
    assert result.ok.all(), result.status
    for i in (0, 3, 5):
        problem = build(result.scenes[i])
        sol = problem.simulate()
        np.testing.assert_allclose(result.positions[i], np.asarray(sol.ys.positions), rtol=BATCH_RTOL, atol=BATCH_ATOL)
        np.testing.assert_allclose(
            result.orientations[i],
            np.asarray(sol.ys.orientations),
            rtol=BATCH_RTOL,
            atol=BATCH_ATOL,
        )
        assert result.num_steps[i] == int(sol.num_steps)
    np.testing.assert_array_equal(result.time, problem.save_times)


def test_auto_runs_a_mixed_stiffness_sweep_on_the_stiff_path():
    """'auto' members that resolve to tsit5 and to stiff all run 'stiff' (one program), and say so."""
    from jaxfiber.apps._sweep_members import sweep_members

    *_, problems = sweep_members(base_scene(), {"fiber.bend_stiffness": [5.0, 1e6]})
    assert [p.options.solver for p in problems] == ["stiff", "stiff"]
    assert (
        "→ tsit5" in problems[0].options.choice and "sweep runs every member on 'stiff'" in problems[0].options.choice
    )


def test_a_failing_member_does_not_spoil_the_others(chunked):
    result, _ = chunked
    failing = sweep(  # the explicit solver at k_b = 1e6 runs into max_steps ("auto" would take the stiff path)
        base_scene().replace(**{"integrator.solver": "tsit5"}),
        {"fiber.bend_stiffness": [5.0, 1e6, 20.0, 10.0]},
        chunk_size=CHUNK,
        progress=False,
    )
    assert failing.ok.tolist() == [True, False, True, True]
    assert failing.status[1].startswith("failed: ") and "max_steps" in failing.status[1]
    assert failing.status[0] == failing.status[2] == "successful"
    assert failing.num_steps[1] == 300
    assert failing.n_saved[1] < failing.time.size and failing.n_saved[0] == failing.time.size
    # the good members are what they are on their own
    np.testing.assert_allclose(
        failing.positions[2],
        np.asarray(build(failing.scenes[2]).simulate().ys.positions),
        rtol=BATCH_RTOL,
        atol=BATCH_ATOL,
    )


def test_rigid_sweep_has_bead_positions_of_individual_runs():
    """Rigid members: the saved pose and the bead positions derived from it, as in single runs."""
    scene = scene_from_dict(
        {
            "fiber": {"model": "rigid", "n_beads": 3},
            "hydrodynamics": {"level": "free_drain"},
            "time": {"duration": 1.0, "save_interval": 0.5},
        }
    )
    result = sweep(scene, {"fiber.initial.angle": [0.1, 0.7]}, progress=False)
    assert result.ok.all() and {"center", "orientation", "positions"} <= set(result.states)
    for i in range(2):
        problem = build(result.scenes[i])
        sol = problem.simulate()
        x = np.asarray(jax.vmap(problem.model.bead_positions)(sol.ys))
        np.testing.assert_allclose(result.positions[i], x, rtol=BATCH_RTOL, atol=BATCH_ATOL)


def test_chunking_gives_the_same_results_as_one_batch(chunked):
    result, _ = chunked
    whole = sweep(base_scene(), VARY, progress=False)
    assert whole.n_chunks == 1 and whole.chunk_size == 6
    np.testing.assert_allclose(whole.positions, result.positions, rtol=BATCH_RTOL, atol=BATCH_ATOL)
    assert whole.status == result.status


def test_zip_grid_pairs_values(chunked):
    zipped = sweep(
        base_scene(),
        {
            "fiber.bend_stiffness": [5.0, 20.0, 10.0, 5.0],
            "fiber.initial.angle": [0.2, 0.5, 0.5, 0.5],
        },
        zip=True,
        chunk_size=CHUNK,
        progress=False,
    )
    result, _ = chunked
    assert zipped.grid == "zip" and zipped.shape == (4,)
    for z, outer in enumerate([0, 5, 3, 1]):  # the same (k_b, angle) pairs in the outer grid
        np.testing.assert_allclose(zipped.positions[z], result.positions[outer], rtol=BATCH_RTOL, atol=BATCH_ATOL)
    with pytest.raises(ValueError, match="same number of values"):
        sweep(base_scene(), {"fiber.bend_stiffness": [1.0, 2.0], "flow.rate": [1.0]}, zip=True)


@pytest.mark.parametrize(
    ("vary", "match"),
    [
        ({"fiber.n_beads": [4, 5]}, "Varying `fiber.n_beads`"),
        ({"effects.twist": [True, False]}, "Sweep member 1 .*effects.twist"),
        ({"integrator.rtol": [1e-6, 1e-7]}, "Varying `integrator.rtol`.*integrator settings"),
        ({"hydrodynamics.level": ["free_drain", "ft"]}, "Varying `hydrodynamics.level`"),
        ({"fiber.bend_stifness": [1.0]}, "Did you mean 'fiber.bend_stiffness'"),
        ({"fiber.bend_stiffness": []}, "has no values"),
        ({"fiber.bend_stiffness": [-1.0]}, "Sweep member 0 .*bend_stiffness"),
    ],
)
def test_structure_changes_and_bad_keys_are_named(vary, match):
    with pytest.raises(ValueError, match=match):
        sweep(base_scene(), vary, progress=False)


def test_sweep_file_has_coordinates_and_statuses(chunked, tmp_path):
    result, _ = chunked
    path = tmp_path / "sweep.h5"
    result.save(path)
    data = read_sweep(path)
    assert data["attrs"]["keys"] == list(VARY) and data["attrs"]["grid"] == "outer"
    assert data["attrs"]["shape"] == [3, 2]
    np.testing.assert_array_equal(data["vary"]["fiber.bend_stiffness"], result.values["fiber.bend_stiffness"])
    np.testing.assert_array_equal(data["grid"]["fiber.initial.angle"], [0.2, 0.5])
    np.testing.assert_array_equal(data["positions"], result.positions)
    assert data["status"] == list(result.status)
    assert len(data["scenes"]) == 6 and "bend_stiffness = 20.0" in data["scenes"][5]
    with pytest.raises(FileExistsError):
        result.save(path)


def test_sweep_command_line(chunked, tmp_path, capsys):
    scene_file = tmp_path / "base.toml"
    scene_file.write_text(base_scene().to_toml())
    out = tmp_path / "cli.h5"
    status = main(
        [
            "sweep",
            str(scene_file),
            "--vary",
            "fiber.bend_stiffness=5,20",
            "--vary",
            "fiber.initial.angle=0.2,0.5",
            "--chunk-size",
            str(CHUNK),
            "-o",
            str(out),
            "-q",
        ]
    )
    assert status == 0
    assert read_sweep(out)["positions"].shape == (4, 5, 4, 3)
    capsys.readouterr()
    # without -q: the summary on stdout (like run and fit), the progress on stderr; an existing output is refused
    args = ["sweep", str(scene_file), "--vary", "fiber.bend_stiffness=5,20", "--chunk-size", str(CHUNK)]
    assert main([*args, "-o", str(tmp_path / "loud.h5")]) == 0
    printed = capsys.readouterr()
    assert printed.out.startswith("jaxfiber sweep: 2 members") and "jaxfiber sweep" not in printed.err
    assert "sweep: 2 members in 1 chunks" in printed.err
    assert main([*args, "-o", str(out), "-q"]) == 2 and "already exists" in capsys.readouterr().err


def test_parse_vary():
    assert parse_vary("flow.rate=0.5,1,2") == ("flow.rate", [0.5, 1, 2])
    key, values = parse_vary("fiber.bend_stiffness=geomspace(1,100,3)")
    np.testing.assert_allclose(values, [1, 10, 100])
    assert parse_vary("fiber.initial.direction=[1,0,0],[0,1,0]")[1] == [[1, 0, 0], [0, 1, 0]]
    assert parse_vary("hydrodynamics.level=ft,fts")[1] == ["ft", "fts"]
    with pytest.raises(ValueError, match="KEY=V1"):
        parse_vary("flow.rate")


_SHARDED = textwrap.dedent(
    """
    import sys, jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    from jaxfiber.apps import sweep
    from tests.apps.test_sweep import CHUNK, VARY, base_scene
    assert len(jax.devices()) == 2, jax.devices()
    two = sweep(base_scene(), VARY, chunk_size=CHUNK, progress=False)
    np.savez(sys.argv[1], positions=two.positions, ok=two.ok, n_devices=two.n_devices)
    """
)


def test_sharded_sweep_equals_single_device_sweep(chunked, tmp_path):
    result, _ = chunked
    assert result.n_devices == 1
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository
    env = {
        **os.environ,
        "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
        "JAX_PLATFORMS": "cpu",
        "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", ""),
    }
    out = tmp_path / "sharded.npz"
    proc = subprocess.run(
        [sys.executable, "-c", _SHARDED, str(out)],
        capture_output=True,
        text=True,
        env=env,
        cwd=root,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    sharded = np.load(out)
    assert int(sharded["n_devices"]) == 2
    np.testing.assert_array_equal(sharded["ok"], result.ok)
    np.testing.assert_allclose(sharded["positions"], result.positions, rtol=BATCH_RTOL, atol=BATCH_ATOL)


def test_dask_sweep_equals_single_process_sweep(chunked):
    distributed = pytest.importorskip("distributed")
    result, _ = chunked
    with (
        distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = sweep(base_scene(), VARY, chunk_size=CHUNK, cluster=client, progress=False)
    assert remote.backend == "dask" and remote.n_chunks == 2
    np.testing.assert_array_equal(remote.positions, result.positions)  # same program, same machine: bitwise
    assert remote.status == result.status
