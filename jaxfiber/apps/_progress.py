"""One progress reporter for the long-running applications (run, fit, sweep): a bar on stderr.

On a terminal the line is rewritten in place at every update; in a log (not a TTY) a line is written each time the
bar crosses another tenth of the work, so logs stay short. Every line carries the fraction done, the elapsed wall
time and an estimate of the time left from the rate so far.
"""

from __future__ import annotations

import math
import sys
import time


def format_duration(seconds: float) -> str:
    """`m:ss` or `h:mm:ss` of a wall time in seconds; `--:--` when unknown (not finite)."""
    if not math.isfinite(seconds):
        return "--:--"
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:d}:{s:02d}"


class Progress:
    """A progress bar for `total` units of work (simulated time, iterations, members), `done` of them already.

    Args:
        label: what is running (`"run"`, `"fit"`, `"sweep"`), the first word of each line.
        total: the amount of work, in the caller's unit.
        done: work already done before this process started (a resumed run); the ETA counts only what is new.
        enabled: `False` writes nothing (`--quiet`).
        stream: where to write (default stderr).
        width: characters of the bar.
    """

    def __init__(self, label: str, total: float, *, done: float = 0.0, enabled: bool = True, stream=None, width=30):
        self.label, self.total, self.first, self.width = label, float(total), float(done), width
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.perf_counter()
        self.printed = -1  # last tenth written to a log
        self.open = False

    def note(self, text: str) -> None:
        """A line of its own (what is happening now, e.g. compiling), outside the bar."""
        if self.enabled:
            self._end_line()
            self.stream.write(f"{self.label}: {text}\n")
            self.stream.flush()

    def update(self, done: float, detail: str = "") -> None:
        """The bar at `done` units of work, with `detail` after the times."""
        if not self.enabled:
            return
        frac = min(max(done / self.total, 0.0), 1.0) if self.total > 0 else 1.0
        if not self.tty:
            if int(10 * frac) == self.printed:
                return
            self.printed = int(10 * frac)
        elapsed = time.perf_counter() - self.start
        rate = (done - self.first) / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else math.inf
        bar = "#" * int(round(self.width * frac))
        line = (
            f"{self.label} [{bar:-<{self.width}}] {100 * frac:5.1f}%  elapsed {format_duration(elapsed)}  "
            f"ETA {format_duration(eta)}  {detail}"
        ).rstrip()
        if self.tty:
            self.stream.write("\r" + line.ljust(110))
            self.open = True
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def _end_line(self) -> None:
        if self.open:
            self.stream.write("\n")
            self.open = False

    def close(self, message: str | None = None) -> None:
        """End the bar (and write `message` on a line of its own)."""
        if not self.enabled:
            return
        self._end_line()
        if message:
            self.stream.write(f"{self.label}: {message}\n")
        self.stream.flush()
