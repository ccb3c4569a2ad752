"""HDF5 output: layout, metadata, equality with the in-memory run, overwrite, resume, failure."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scene_cases import TINY, TINY_RIGID, tiny

import jaxfiber as jf
import jaxfiber.apps._run_segments as run_module
import jaxfiber.integrate._simulate as integrate
from jaxfiber.apps._run_segments import batch_diagnostics
from jaxfiber.integrate import simulate
from jaxfiber.io import TrajectoryFile
from jaxfiber.scene._scene import scene_from_toml

EXACT = 1e-12
SEGMENTS = 3  # TINY: 8 save intervals in segments of 3, 3 and 2 (the last one padded)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One uninterrupted run of TINY, counting traces of the vector field after each segment."""
    path = tmp_path_factory.mktemp("io") / "tiny.h5"
    traces, after_segment = [0], []
    inner_vf, inner_sim = integrate._vector_field, run_module.simulate

    def counting_vf(t, y, model):
        traces[0] += 1
        return inner_vf(t, y, model)

    def recording_sim(*args, **kwargs):
        out = inner_sim(*args, **kwargs)
        after_segment.append(traces[0])
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(integrate, "_vector_field", counting_vf)
        mp.setattr(run_module, "simulate", recording_sim)
        result = jf.apps.run_scene(jf.scene.scene_from_dict(TINY), path, progress=False)
    return result, jf.io.read_output(path), after_segment


def test_run_writes_every_dataset_with_units_and_metadata(tiny_run):
    result, out, _ = tiny_run
    assert result.ok and result.status == "successful" and result.n_saved == 9 and result.t_end == 2.0
    n, N = 9, 3
    assert out["time"].shape == (n,)
    for name in (
        "positions",
        "velocities",
        "angular_velocities",
        "hydrodynamic_forces",
        "hydrodynamic_torques",
    ):
        assert out[name].shape == (n, N, 3), name
    assert out["orientations"].shape == (n, N, 4) and out["stresslets"].shape == (n, N, 3, 3)
    assert sorted(out["forces"]) == sorted(out["torques"]) == ["bend", "non_slip", "stretch", "twist"]
    for term in out["forces"]:
        assert out["forces"][term].shape == out["torques"][term].shape == (n, N, 3)
    attrs = out["attrs"]
    assert attrs["status"] == "successful" and attrs["dtype"] == "float64" and attrs["model"] == "flexible"
    assert scene_from_toml(attrs["scene"]).physics_differences(result.scene) == []
    assert set(attrs["versions"]) >= {
        "jaxfiber",
        "jax",
        "jaxlib",
        "equinox",
        "diffrax",
        "h5py",
        "numpy",
    }
    assert attrs["units"]["positions"] == "length" and attrs["units"]["torques/bend"] == "force·length"
    assert attrs["units"]["time"] == "time" and attrs["units"]["stresslets"] == "force·length"
    assert attrs["wall_time"] > 0 and attrs["steps"] == result.steps > 0
    assert attrs["steps"] == attrs["accepted_steps"] + attrs["rejected_steps"]
    assert json.loads(json.dumps(attrs["units"])) == attrs["units"]


def test_segments_compile_once(tiny_run):
    _, _, after_segment = tiny_run
    assert len(after_segment) == SEGMENTS
    assert after_segment[0] == after_segment[-1], "a later segment retraced the integrator"


def test_output_equals_the_in_memory_solution(tiny_run):
    result, out, _ = tiny_run
    problem = jf.scene.build(result.scene)
    model, y, save_times, kwargs = problem.model, problem.y0, problem.save_times, problem.options.as_kwargs()
    assert np.array_equal(out["time"], save_times)
    rows_x, rows_q = [np.asarray(y.positions)[None]], [np.asarray(y.orientations)[None]]
    for j in range(SEGMENTS):  # the same segments in memory (compiled already by the run)
        idx = np.minimum(3 * j + np.arange(4), 8)
        sol = simulate(model, y, save_times[idx], **kwargs)
        k = min(3, 8 - 3 * j)
        rows_x.append(np.asarray(sol.ys.positions)[1 : k + 1])
        rows_q.append(np.asarray(sol.ys.orientations)[1 : k + 1])
        y = jax.tree.map(lambda a, k=k: a[k], sol.ys)
    assert np.array_equal(out["positions"], np.concatenate(rows_x))
    assert np.array_equal(out["orientations"], np.concatenate(rows_q))
    # each row's diagnostics belong to that row's state: recompute them for rows 2…5, across a
    # segment boundary (a batch of segment size, so the compiled diagnostics are reused) ...
    rows = slice(2, 6)
    batch = jf.FiberState(jnp.asarray(out["positions"][rows]), jnp.asarray(out["orientations"][rows]))
    again = batch_diagnostics(model, batch, jnp.asarray(out["time"][rows]))
    for name in (
        "velocities",
        "angular_velocities",
        "forces/bend",
        "torques/non_slip",
        "stresslets",
    ):
        group, _, term = name.partition("/")
        stored = out[group][term] if term else out[group]
        np.testing.assert_allclose(stored[rows], again[name], rtol=EXACT, atol=EXACT, err_msg=name)
    # ... and one term independently: Hookean bonds, F = k_s (|r| - r0) r̂ on either end
    k_s = np.pi * 1.0 * 100.0 / 2  # PSM: π a E / 2
    x = out["positions"][4]
    r = np.diff(x, axis=0)
    length = np.linalg.norm(r, axis=1, keepdims=True)
    f_bond = k_s * (length - 2.0) * r / length
    expected = np.zeros_like(x)
    expected[:-1] += f_bond
    expected[1:] -= f_bond
    np.testing.assert_allclose(out["forces"]["stretch"][4], expected, rtol=1e-10, atol=1e-12)


def test_refuses_to_overwrite_without_force(tiny_run, tmp_path):
    path = tmp_path / "exists.h5"
    path.write_bytes(b"precious")
    with pytest.raises(FileExistsError, match=r"exists.h5' already exists; pass force=True \(CLI: --force\)"):
        jf.apps.run_scene(jf.scene.scene_from_dict(TINY), path, progress=False)
    assert path.read_bytes() == b"precious"
    result = jf.apps.run_scene(jf.scene.scene_from_dict(TINY), path, force=True, progress=False)
    assert result.ok and jf.io.read_output(path)["time"].shape == (9,)


def _assert_same_trajectory(a, b):
    for name in ("time", "positions", "orientations", "velocities", "stresslets"):
        assert np.array_equal(a[name], b[name]), name
    for term in a["forces"]:
        assert np.array_equal(a["forces"][term], b["forces"][term]), term


def test_resume_after_max_segments_equals_uninterrupted_run(tiny_run, tmp_path):
    full = tiny_run[1]
    path = tmp_path / "resumed.h5"
    scene = jf.scene.scene_from_dict(TINY)
    part = jf.apps.run_scene(scene, path, progress=False, max_segments=1)
    assert not part.ok and part.status.startswith("incomplete") and part.n_saved == 4
    assert jf.io.read_output(path)["attrs"]["status"].startswith("incomplete")
    done = jf.apps.run_scene(scene, path, resume=True, progress=False)
    assert done.ok and done.segments == SEGMENTS - 1
    resumed = jf.io.read_output(path)
    _assert_same_trajectory(resumed, full)
    assert resumed["attrs"]["steps"] == full["attrs"]["steps"]
    # resuming a finished run does nothing
    again = jf.apps.run_scene(scene, path, resume=True, progress=False)
    assert again.ok and again.segments == 0 and jf.io.read_output(path)["time"].shape == (9,)


def test_resume_after_a_crash_mid_run_equals_uninterrupted_run(tiny_run, tmp_path, monkeypatch):
    full = tiny_run[1]
    path = tmp_path / "crashed.h5"
    scene = jf.scene.scene_from_dict(TINY)
    calls = [0]
    inner = run_module.simulate

    def interrupt_in_segment_3(*args, **kwargs):
        calls[0] += 1
        if calls[0] == 3:
            raise KeyboardInterrupt
        return inner(*args, **kwargs)

    monkeypatch.setattr(run_module, "simulate", interrupt_in_segment_3)
    with pytest.raises(KeyboardInterrupt):
        jf.apps.run_scene(scene, path, progress=False)
    monkeypatch.setattr(run_module, "simulate", inner)
    partial = jf.io.read_output(path)
    assert partial["attrs"]["status"].startswith("interrupted") and partial["time"].shape == (7,)
    # a crash can also leave a file cut at any row: resume goes back to the last segment boundary
    with TrajectoryFile.open(path, chunk=3) as f:
        f.truncate(6)
    jf.apps.run_scene(scene, path, resume=True, progress=False)
    _assert_same_trajectory(jf.io.read_output(path), full)


def test_resume_refuses_a_different_scene(tiny_run, tmp_path):
    path = tmp_path / "other.h5"
    jf.apps.run_scene(jf.scene.scene_from_dict(TINY), path, progress=False, max_segments=1)
    changed = jf.scene.scene_from_dict(tiny(flow={"rate": 2.0}))
    with pytest.raises(ValueError, match=r"Cannot resume .*flow.rate: file 1.0, given 2.0.*--force"):
        jf.apps.run_scene(changed, path, resume=True, progress=False)
    renamed = jf.scene.scene_from_dict(TINY).with_value("name", "renamed")  # name and output path are not physics
    assert jf.apps.run_scene(renamed, path, resume=True, progress=False).ok


def test_failed_run_keeps_partial_trajectory_and_says_why(tmp_path):
    path = tmp_path / "fails.h5"
    scene = jf.scene.scene_from_dict(tiny(integrator={"max_steps": 4}))
    result = jf.apps.run_scene(scene, path, progress=False)
    assert not result.ok and result.status.startswith("failed: the solver reached max_steps")
    out = jf.io.read_output(path)
    assert out["attrs"]["status"] == result.status
    assert 1 <= out["time"].shape[0] < 9 and np.all(np.isfinite(out["positions"]))
    assert out["forces"]["stretch"].shape[0] == out["time"].shape[0]
    with pytest.raises(ValueError, match="Cannot resume .*failed"):
        jf.apps.run_scene(scene, path, resume=True, progress=False)


def test_rigid_run_writes_center_orientation_and_bead_data(tmp_path):
    path = tmp_path / "rigid.h5"
    result = jf.apps.run_scene(jf.scene.scene_from_dict(TINY_RIGID), path, progress=False)
    assert result.ok
    out = jf.io.read_output(path)
    n = 5
    assert out["center"].shape == (n, 3) and out["orientation"].shape == (n, 4)
    assert out["positions"].shape == (n, 3, 3) and out["orientations"].shape == (n, 3, 4)
    assert np.array_equal(out["orientations"][:, 1], out["orientation"])
    assert out["stresslet"].shape == (n, 3, 3) and out["stresslets"].shape == (n, 3, 3, 3)
    assert np.allclose(out["positions"].mean(axis=1), out["center"], atol=EXACT)
    assert np.array_equal(out["forces"]["body_force"][0], np.tile([0.0, -1.0, 0.0], (3, 1)))
    assert out["center"][-1, 1] < out["center"][0, 1]  # it sediments along the force


def test_xarray_reads_named_dimensions_with_time_as_coordinate(tiny_run):
    """The dimension scales name every axis for netCDF readers; `read_output` does not see the label scales."""
    xarray = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    result, out, _ = tiny_run
    with xarray.open_dataset(result.path, engine="h5netcdf") as ds:
        assert ds["positions"].dims == ("time", "bead", "xyz") and ds["positions"].shape == (9, 3, 3)
        assert ds["orientations"].dims == ("time", "bead", "quaternion")
        assert ds["stresslets"].dims == ("time", "bead", "row", "col")
        assert ds["particle_stresslet"].dims == ("time", "row", "col") and ds["angle"].dims == ("time",)
        assert "time" in ds.coords and np.array_equal(ds["time"].values, out["time"])
        assert list(ds["xyz"].values) == ["x", "y", "z"] and list(ds["quaternion"].values) == ["w", "x", "y", "z"]
        assert np.array_equal(ds["bead"].values, np.arange(3))
        np.testing.assert_array_equal(ds["positions"].values, out["positions"])
    with xarray.open_dataset(result.path, engine="h5netcdf", group="forces") as forces:
        assert forces["bend"].dims == ("time", "bead", "xyz")
    assert not {"bead", "xyz", "quaternion", "row", "col"} & set(out)
    assert set(out["attrs"]["units"]) == {name for name in out if name not in ("attrs", "forces", "torques")} | {
        f"{g}/{t}" for g in ("forces", "torques") for t in out[g]
    }


def test_create_or_refuse_is_the_one_overwrite_rule(tmp_path):
    path = tmp_path / "out.h5"
    assert jf.io.check_new_output(path) == str(path)
    jf.io.create_or_refuse(path).close()
    with pytest.raises(FileExistsError, match=r"already exists; pass force=True \(CLI: --force\) to overwrite it\.$"):
        jf.io.create_or_refuse(path)
    with pytest.raises(FileExistsError, match=r"or resume=True \(CLI: --resume\) to continue it"):
        jf.io.check_new_output(path, resumable=True)
    with jf.io.create_or_refuse(path, force=True) as f:
        assert "created" in f.attrs
    with pytest.raises(FileNotFoundError, match="no folder"):
        jf.io.create_or_refuse(tmp_path / "missing" / "out.h5")
