"""Commit records, write failures and SIGTERM: what a run leaves when it cannot finish normally.

The kill harness (`test_crash.py`) covers SIGKILL; here the pieces it relies on are tested directly: a segment's
write changes no byte of the file outside the datasets' raw data (so a kill cannot break HDF5's metadata), a torn
commit record falls back to the previous commit, injected ENOSPC/EIO at each step of a segment's write end the run
with exit 1 and a one-line message and leave the committed segments, and SIGTERM stops a run as Ctrl-C does.
"""

import os
import resource
import signal

import h5py
import numpy as np
import pytest
from scene_cases import TINY, toml_of

import jaxfiber as jf
import jaxfiber.apps._run_segments as run_module
from jaxfiber.cli._main import main
from jaxfiber.io import _faults
from jaxfiber.io._commit import RECORD, SLOT_BYTES, decode_slot, latest

ROWS_PER_COMMIT = (4, 7, 9)  # TINY: 8 save intervals in segments of 3, 3 and 2


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """TINY run uninterrupted (compiled once for the module; test_io.py compiles the same program)."""
    path = tmp_path_factory.mktemp("commit") / "reference.h5"
    assert jf.apps.run_scene(jf.scene.scene_from_dict(TINY), path, progress=False).ok
    return jf.io.read_output(path)


@pytest.fixture
def scene_file(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(toml_of(TINY))
    return path


def _rows_equal(a, b, n):
    names = ["time", "positions", "orientations", "velocities", "stresslets", "angle", "intrinsic_viscosity"]
    bad = [k for k in names if not np.array_equal(a[k][:n], b[k][:n])]
    bad += [f"forces/{t}" for t in b["forces"] if not np.array_equal(a["forces"][t][:n], b["forces"][t][:n])]
    return bad == [] and len(a["time"]) == n


def _raw_regions(path):
    regions = []
    with h5py.File(path, "r") as f:

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.id.get_offset() is not None:
                regions.append((obj.id.get_offset(), obj.id.get_storage_size()))

        f.visititems(visit)
    return regions


def test_segment_writes_change_no_byte_outside_the_raw_data(reference, tmp_path):
    path = tmp_path / "bytes.h5"
    scene = jf.scene.scene_from_dict(TINY)
    jf.apps.run_scene(scene, path, progress=False, max_segments=1)
    before = np.fromfile(path, np.uint8)
    regions = _raw_regions(path)
    assert jf.apps.run_scene(scene, path, resume=True, progress=False).ok  # reopen, two segments, finish
    after = np.fromfile(path, np.uint8)
    assert after.size == before.size, "the file grew: HDF5 allocated something during the run"
    outside = np.ones(before.size, bool)
    for offset, size in regions:
        outside[offset : offset + size] = False
    changed = np.flatnonzero((before != after) & outside)
    assert changed.size == 0, f"metadata bytes changed at offsets {changed[:10]}"
    assert np.count_nonzero((before != after) & ~outside) > 0  # and the rows themselves were written
    assert _rows_equal(jf.io.read_output(path), reference, 9)


def test_a_torn_commit_falls_back_to_the_previous_commit(reference, tmp_path):
    path = tmp_path / "torn.h5"
    jf.apps.run_scene(jf.scene.scene_from_dict(TINY), path, progress=False)
    with h5py.File(path, "r+") as f:
        slots = f[RECORD][()]
        newest, state = latest(slots)
        older = decode_slot(slots[1 - newest])
        torn = slots[newest].copy()
        torn[SLOT_BYTES // 2 :] = 0  # the second half of the last commit never reached the disk
        torn[20] ^= 0xFF
        f[RECORD][newest] = torn
    assert state["status"] == "successful" and older["seq"] == state["seq"] - 1
    out = jf.io.read_output(path)
    assert out["attrs"]["committed_rows"] == older["committed_rows"] and out["attrs"]["status"] == older["status"]
    assert _rows_equal(out, reference, older["committed_rows"])


@pytest.mark.parametrize(
    "fault, committed",
    [
        ("enospc@data positions#2", 4),  # inside the 2nd segment's rows
        ("eio@data time#1", 0),  # the first segment's last dataset
        ("enospc@flush#3", 7),
        ("eio@fsync#2", 4),
        ("enospc@commit#3", 4),  # commit #1 is the status "running"
    ],
)
def test_a_write_error_ends_the_run_with_exit_1_and_keeps_the_committed_segments(
    reference, scene_file, tmp_path, capsys, monkeypatch, fault, committed
):
    out = tmp_path / "full disk.h5"
    monkeypatch.setenv("JAXFIBER_TEST_FAULT", fault)
    _faults.reset()
    assert main(["run", str(scene_file), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err.strip()
    cause = "No space left on device" if fault.startswith("enospc") else "Input/output error"
    assert len(err.splitlines()) == 1 and err.startswith("jaxfiber: run failed: could not write"), err
    assert repr(str(out)) in err and cause in err
    monkeypatch.delenv("JAXFIBER_TEST_FAULT")
    data = jf.io.read_output(out)
    assert data["attrs"]["committed_rows"] == committed and _rows_equal(data, reference, committed)
    assert data["attrs"]["status"].startswith("interrupted by a write error") and cause in data["attrs"]["status"]
    assert jf.apps.run_scene(jf.scene.load_scene(scene_file), out, resume=True, progress=False).ok
    done = jf.io.read_output(out)
    assert _rows_equal(done, reference, 9) and done["attrs"]["steps"] == reference["attrs"]["steps"]


def test_a_file_that_cannot_be_laid_out_is_refused_with_its_name_and_no_partial_file(reference, tmp_path, capsys):
    """A real OS write failure (EFBIG from a file size limit: what a tiny disk does at creation time)."""
    out = tmp_path / "big.h5"
    scene = toml_of(TINY)
    (tmp_path / "tiny.toml").write_text(scene)
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (8192, hard))
    try:
        status = main(["run", str(tmp_path / "tiny.toml"), "-o", str(out), "-q"])
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, previous)
    err = capsys.readouterr().err.strip()
    assert status == 1 and len(err.splitlines()) == 1, err
    assert err.startswith(f"jaxfiber: run failed: could not create {str(out)!r}: File too large"), err
    assert os.listdir(tmp_path) == ["tiny.toml"]  # neither the output nor its partial file


def test_sigterm_stops_like_ctrl_c_and_keeps_steps_and_wall_time(reference, scene_file, tmp_path, capsys, monkeypatch):
    out = tmp_path / "term.h5"
    calls, inner = [0], run_module.simulate

    def terminated_in_segment_2(*args, **kwargs):
        calls[0] += 1
        if calls[0] == 2:
            os.kill(os.getpid(), signal.SIGTERM)  # as a job scheduler would
        return inner(*args, **kwargs)

    monkeypatch.setattr(run_module, "simulate", terminated_in_segment_2)
    assert main(["run", str(scene_file), "-o", str(out), "-q"]) == 143
    err = capsys.readouterr().err.strip()
    assert err == f"jaxfiber: terminated (SIGTERM); continue with `jaxfiber run {scene_file} -o {out} --resume`"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler is the command's only
    part = jf.io.read_output(out)
    assert part["attrs"]["status"].startswith("interrupted at t = 0.75") and part["attrs"]["committed_rows"] == 4
    assert 0 < part["attrs"]["steps"] < reference["attrs"]["steps"] and part["attrs"]["wall_time"] > 0
    monkeypatch.setattr(run_module, "simulate", inner)
    assert main(["run", str(scene_file), "-o", str(out), "-q", "--resume"]) == 0
    done = jf.io.read_output(out)
    assert _rows_equal(done, reference, 9)
    assert done["attrs"]["steps"] == reference["attrs"]["steps"]  # the first segment's steps are kept, once
    assert done["attrs"]["wall_time"] > part["attrs"]["wall_time"]
