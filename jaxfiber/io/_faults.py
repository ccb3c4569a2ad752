"""Test hooks inside the trajectory writer: a slow disk, a kill or a write error at a chosen point of a write.

The writer calls `checkpoint(path, label)` between the steps of every write (each dataset of a segment, the flush
to the operating system, the fsync, the commit record, its flush). Without the environment variables below it does
nothing but count. The crash and fault tests set them in the process they run:

* `JAXFIBER_TEST_FAULT="<action>@<n>"` or `"<action>@<label>#<k>"`: at the n-th checkpoint of the process (from 1),
  or at the k-th checkpoint with that label (e.g. `kill@data positions#4`: in the 4th segment's write of
  `positions`), `kill` (SIGKILL itself), `enospc` or `eio` (raise `OSError` with that errno, as a full disk or a
  failing device would);
* `JAXFIBER_TEST_WRITE_DELAY=<seconds>`: sleep that long at every checkpoint (a slow disk, so that a kill sent
  from outside at a random instant lands inside a write);
* `JAXFIBER_TEST_TRACE=<file>`: append `"<n> <label>"` to that file at every checkpoint, before acting, so a test
  can tell where a killed run stood.
"""

from __future__ import annotations

import errno
import os
import signal
import time

_ERRNOS = {"enospc": errno.ENOSPC, "eio": errno.EIO}
_count = [0]
_labels: dict[str, int] = {}


def reset() -> None:
    """Start counting checkpoints from zero again (in-process tests)."""
    _count[0] = 0
    _labels.clear()


def checkpoint(path: str, label: str) -> None:
    """One step of a write of `path` is about to happen (`label`, e.g. `"data positions"`, `"commit"`)."""
    _count[0] += 1
    _labels[label] = _labels.get(label, 0) + 1
    env = os.environ
    if "JAXFIBER_TEST_TRACE" in env:
        fd = os.open(env["JAXFIBER_TEST_TRACE"], os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{_count[0]} {label}\n".encode())
        finally:
            os.close(fd)
    if "JAXFIBER_TEST_WRITE_DELAY" in env:
        time.sleep(float(env["JAXFIBER_TEST_WRITE_DELAY"]))
    action, _, at = env.get("JAXFIBER_TEST_FAULT", "").partition("@")
    where, _, k = at.partition("#")
    if not action or (at != str(_count[0]) and (where != label or k != str(_labels[label]))):
        return
    if action == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    if action in _ERRNOS:
        code = _ERRNOS[action]
        raise OSError(code, f"{os.strerror(code)} (injected at {label})", path)
    raise ValueError(f"JAXFIBER_TEST_FAULT: unknown action {action!r} (kill, enospc, eio).")
