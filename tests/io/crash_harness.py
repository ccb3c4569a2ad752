"""Crash harness for trajectory files (run by tests/io/test_crash.py in a subprocess of its own).

1. Runs a small real scene (`SCENE`: a flexible 3-bead fiber in shear, free drain, 6 segments of 2 saves)
   uninterrupted, configured as `jaxfiber run` is (`configure_jax`), recording every call it makes to the writer
   (`TrajectoryFile.create`, `append`, `set_attrs`, `finish`) and the checkpoints of its writes (`JAXFIBER_TEST_TRACE`).
2. Meanwhile `jaxfiber run` itself runs the same scene in another process that kills itself with SIGKILL in the
   middle of a segment's write (`JAXFIBER_TEST_FAULT=kill@K`).
3. For each of `--instants` seeded instants, forks a process that replays the recorded writes into a file of its own
   and is killed with SIGKILL: half at a chosen checkpoint of the writes (`kill@n`, n drawn over all of them), half
   from outside after a random delay while the writer runs on a slow disk (`JAXFIBER_TEST_WRITE_DELAY`). The replay
   touches no JAX (a forked JAX process may deadlock); the writes and their order are exactly those of the run.
4. After each kill: the file opens with `read_output`, every committed row equals the uninterrupted run's row bit
   for bit, `plot_output` draws it, and `run_scene(..., resume=True)` finishes it bitwise identical to the
   uninterrupted run, with the same step counts.

Prints one JSON line: the instants, how many landed inside a segment's write (from the trace), and any failures.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time

from jaxfiber.cli._main import configure_jax

configure_jax()

import numpy as np  # noqa: E402

import jaxfiber as jf  # noqa: E402
from jaxfiber.io import TrajectoryFile, _faults  # noqa: E402

SCENE = """
name = "crash"
[fiber]
n_beads = 3
youngs_modulus = 100.0
[fiber.initial]
direction = [0.955336489125606, 0.29552020666133955, 0.0]
[flow]
type = "simple_shear"
rate = 1.0
[hydrodynamics]
level = "free_drain"
[time]
duration = 3.0
save_interval = 0.25
segment_saves = 2
"""
DELAY = 0.002  # s per checkpoint on the "slow disk"
REAL_KILL = "data positions#4"
ROW_DATASETS = ("time", "positions", "orientations", "velocities", "stresslets", "angle", "intrinsic_viscosity")


def record_run(scene, path, trace):
    """The uninterrupted run, with the writer calls it makes and the checkpoint trace of its writes."""
    calls = []
    create, append = TrajectoryFile.create.__func__, TrajectoryFile.append
    set_attrs, finish = TrajectoryFile.set_attrs, TrajectoryFile.finish

    def rec_create(cls, p, attrs, **kw):
        calls.append(("create", dict(attrs), dict(kw)))
        return create(cls, p, attrs, **kw)

    def rec_append(self, arrays, units=None, **state):
        calls.append(("append", {k: np.array(v) for k, v in arrays.items()}, dict(state)))
        return append(self, arrays, units, **state)

    def rec_set_attrs(self, **attrs):
        if calls and calls[-1][0] != "finish_inner":
            calls.append(("set_attrs", dict(attrs)))
        return set_attrs(self, **attrs)

    def rec_finish(self, **kw):
        calls.append(("finish", dict(kw)))
        calls.append(("finish_inner",))
        try:
            return finish(self, **kw)
        finally:
            calls.pop()

    TrajectoryFile.create = classmethod(rec_create)
    TrajectoryFile.append, TrajectoryFile.set_attrs, TrajectoryFile.finish = rec_append, rec_set_attrs, rec_finish
    os.environ["JAXFIBER_TEST_TRACE"] = trace
    try:
        result = jf.apps.run_scene(scene, path, progress=False)
    finally:
        del os.environ["JAXFIBER_TEST_TRACE"]
        TrajectoryFile.create = classmethod(create)
        TrajectoryFile.append, TrajectoryFile.set_attrs, TrajectoryFile.finish = append, set_attrs, finish
    assert result.ok, result.status
    return calls


def replay(calls, path):
    """The recorded writes into `path` (in a forked child: no JAX here)."""
    f = None
    for call in calls:
        if call[0] == "create":
            f = TrajectoryFile.create(path, call[1], **{**call[2], "force": True})
        elif call[0] == "append":
            f.append(call[1], **call[2])
        elif call[0] == "set_attrs":
            f.set_attrs(**call[1])
        elif call[0] == "finish":
            f.finish(**call[1])
    f.close()


def fork_replay(calls, path, env: dict, kill=None) -> int:
    """Replay in a forked child with `env` set there. `kill = (trace, m, after)`: SIGKILL it `after` s once its
    trace shows checkpoint `m`; None: let it run."""
    pid = os.fork()
    if pid == 0:  # the child: replay, then leave without running any of the parent's clean-up
        code = 0
        try:
            os.environ.update(env)
            _faults.reset()
            replay(calls, path)
        except BaseException:
            code = 3
        os._exit(code)
    if kill is not None:
        trace, m, after = kill
        while os.waitpid(pid, os.WNOHANG) == (0, 0) and len(read_lines(trace)) < m:
            time.sleep(0.0002)
        time.sleep(after)
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


def read_lines(trace) -> list[str]:
    try:
        with open(trace) as fh:
            return fh.read().splitlines()
    except FileNotFoundError:
        return []


def last_label(trace) -> str:
    lines = read_lines(trace)
    return lines[-1].split(" ", 1)[1] if lines else ""


def inside_write(label: str) -> bool:
    """Whether a run stopped at checkpoint `label` stood inside a segment's write (data, flush, fsync, commit)."""
    return label.startswith(("data ", "flush", "fsync", "commit"))


def same_rows(a, b, n) -> list[str]:
    """Datasets whose first `n` rows differ between two `read_output` dicts (bitwise), and a missing one."""
    bad = [name for name in ROW_DATASETS if name in b and not np.array_equal(a.get(name)[:n], b[name][:n])]
    for group in ("forces", "torques"):
        bad += [f"{group}/{t}" for t in b[group] if not np.array_equal(a[group][t][:n], b[group][t][:n])]
    return bad


def check(scene, path, reference, problems, label, plotted=None):
    """The checks after a kill: open, committed rows = reference rows, plot, resume bitwise identical."""
    if not os.path.exists(path):  # killed while the file was being laid out: nothing was claimed
        done = jf.apps.run_scene(scene, path, progress=False)
        if any(name.startswith(f".{os.path.basename(path)}.partial") for name in os.listdir(os.path.dirname(path))):
            problems.append(f"{label}: the next run left the killed run's partial file behind")
        if not done.ok or same_rows(jf.io.read_output(path), reference, len(reference["time"])):
            problems.append(f"{label}: the run after a kill before the file existed differs")
        return None
    data = jf.io.read_output(path)
    n = len(data["time"])
    if n and same_rows(data, reference, n):
        problems.append(f"{label}: committed rows differ: {same_rows(data, reference, n)}")
    if n % 2 != 1 and n != 0:
        problems.append(f"{label}: {n} committed rows is not a segment boundary")
    if plotted is None or n not in plotted:  # the plot of each number of committed rows (a plot takes ~1 s)
        try:
            jf.apps.plot_output(path, path + ".png")
        except ValueError as e:
            if n or "holds no saved states" not in str(e):
                problems.append(f"{label}: plot failed: {e}")
        if plotted is not None:
            plotted.add(n)
    done = jf.apps.run_scene(scene, path, resume=True, progress=False)
    again = jf.io.read_output(path)
    if not done.ok or len(again["time"]) != len(reference["time"]) or same_rows(again, reference, len(again["time"])):
        problems.append(f"{label}: resume is not the uninterrupted run ({done.status})")
    if again["attrs"]["steps"] != reference["attrs"]["steps"]:
        problems.append(f"{label}: steps {again['attrs']['steps']} after resume, {reference['attrs']['steps']} without")
    return n


def main():
    started = time.perf_counter()
    ap = argparse.ArgumentParser()
    ap.add_argument("folder")
    ap.add_argument("--instants", type=int, default=22)
    ap.add_argument("--seed", type=int, default=13)
    args = ap.parse_args()
    folder = args.folder
    scene_file = os.path.join(folder, "crash.toml")
    with open(scene_file, "w") as fh:
        fh.write(SCENE)
    scene = jf.scene.load_scene(scene_file)
    rng = random.Random(args.seed)
    problems, instants = [], []

    # the real command, killed by itself in the middle of the 4th segment's write (compiling meanwhile)
    trace = os.path.join(folder, "reference.trace")
    ref_path = os.path.join(folder, "reference.h5")
    real_path = os.path.join(folder, "real.h5")
    probe = os.path.join(folder, "probe.trace")
    env = {**os.environ, "JAXFIBER_TEST_FAULT": f"kill@{REAL_KILL}", "JAXFIBER_TEST_TRACE": probe}
    real = subprocess.Popen(
        [sys.executable, "-m", "jaxfiber.cli", "run", scene_file, "-o", real_path, "-q"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    calls = record_run(scene, ref_path, trace)
    labels = [line.split(" ", 1)[1] for line in open(trace).read().splitlines()]
    reference = jf.io.read_output(ref_path)

    check_time, t_loop, plotted = 0.0, time.perf_counter(), set()
    for i in range(args.instants):
        path = os.path.join(folder, f"kill{i}.h5")
        trace_i = os.path.join(folder, f"kill{i}.trace")
        env = {"JAXFIBER_TEST_TRACE": trace_i}
        if i % 2 == 0:  # at a checkpoint of the writes, drawn over all of them
            n = rng.randint(1, len(labels))
            how = f"kill@{n} ({labels[n - 1]})"
            code = fork_replay(calls, path, {**env, "JAXFIBER_TEST_FAULT": f"kill@{n}"}, None)
        else:  # from outside, at a random instant within or just after a random checkpoint of a slow disk
            m, after = rng.randint(1, len(labels)), rng.uniform(0.0, 1.5 * DELAY)
            how = f"SIGKILL {1e3 * after:.2f} ms after checkpoint {m} began"
            code = fork_replay(calls, path, {**env, "JAXFIBER_TEST_WRITE_DELAY": str(DELAY)}, (trace_i, m, after))
        label = last_label(trace_i)
        if code != -signal.SIGKILL:
            problems.append(f"instant {i} ({how}): the writer was not killed (exit {code})")
            continue
        tc = time.perf_counter()
        rows = check(scene, path, reference, problems, f"instant {i} ({how})", plotted)
        check_time += time.perf_counter() - tc
        instants.append({"how": how, "last_checkpoint": label, "inside_write": inside_write(label), "rows": rows})

    t_loop = time.perf_counter() - t_loop
    t_wait = time.perf_counter()
    _, err = real.communicate(timeout=300)
    t_wait = time.perf_counter() - t_wait
    if real.returncode != -signal.SIGKILL:
        problems.append(f"real run: exit {real.returncode}, not SIGKILL: {err.decode()[-500:]}")
    else:
        rows = check(scene, real_path, reference, problems, "real run")
        instants.append(
            {
                "how": f"jaxfiber run, kill@{REAL_KILL}",
                "last_checkpoint": last_label(probe),
                "inside_write": True,
                "rows": rows,
            }
        )
    print(
        json.dumps(
            {
                "instants": len(instants),
                "inside_write": sum(x["inside_write"] for x in instants),
                "committed_rows": sorted({x["rows"] for x in instants if x["rows"] is not None}),
                "seconds": {
                    "total": time.perf_counter() - started,
                    "loop": t_loop,
                    "checks": check_time,
                    "waiting for the real run": t_wait,
                },
                "checkpoints": len(labels),
                "problems": problems,
                "details": instants,
            }
        )
    )


if __name__ == "__main__":
    main()
