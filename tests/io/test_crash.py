"""Crash consistency of trajectory files: SIGKILL at seeded instants inside the writes (`crash_harness.py`).

The harness runs in a subprocess of its own (it forks, and enables float64 and single-threaded kernels as the
command line does). It kills 22 writers, 21 forked replays of a real run's writes at checkpoints drawn over all
of them or from outside on a slow disk, and `jaxfiber run` itself in the middle of a segment's write; after each
kill the file must open, hold exactly the uninterrupted run's rows up to its last commit, plot, and resume to the
uninterrupted run bit for bit (steps included).
"""

import json
import pathlib
import subprocess
import sys

HARNESS = pathlib.Path(__file__).with_name("crash_harness.py")
MIN_INSTANTS = 20


def test_sigkill_at_any_instant_leaves_committed_rows_and_resumes_bitwise(tmp_path):
    done = subprocess.run(
        [sys.executable, str(HARNESS), str(tmp_path)], capture_output=True, text=True, timeout=600, check=False
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    details = report.pop("details")
    print(f"crash harness: {report}")  # how many instants landed inside a write (pytest -s)
    assert report["problems"] == [], report["problems"]
    assert report["instants"] >= MIN_INSTANTS
    assert report["inside_write"] >= MIN_INSTANTS // 2, details
    # kills landed in every phase of a write and left files at several commit points, including none
    last = {d["last_checkpoint"].split(" ")[0] for d in details}
    assert {"data", "fsync"} <= last or {"data", "commit"} <= last, last
    assert len(report["committed_rows"]) >= 4 and 0 in report["committed_rows"], report["committed_rows"]
    assert any(d["how"].startswith("jaxfiber run") for d in details)
