"""Shared timing and bookkeeping helpers for the benchmark scripts (not part of the library).

Measurement protocol: compile separately with
`jax.jit(fn).lower(*args).compile()`, run once as a warm-up (whose output the caller may check
before anything is timed), then time `repeats` calls, each ending in `jax.block_until_ready`, and
report the median and the minimum.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import statistics
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import jax

REPO_ROOT = Path(__file__).resolve().parent.parent


@dataclass
class Timing:
    """Result of `bench`: seconds for compilation, and median / minimum / all timed calls."""

    compile_s: float
    median_s: float
    min_s: float
    times_s: list[float]
    output: object

    def record(self) -> dict:
        return {
            "compile_s": self.compile_s,
            "median_s": self.median_s,
            "min_s": self.min_s,
            "repeats": len(self.times_s),
            "times_s": self.times_s,
        }


def bench(
    fn: Callable,
    *args,
    repeats: int = 5,
    check: Callable[[object], None] | None = None,
) -> Timing:
    """Compile `fn` for `args`, warm up once, optionally `check(output)`, then time `repeats` calls.

    `check` runs on the warm-up output before any timing and should raise if the answer is wrong,
    so that a benchmark never reports the speed of a wrong result.
    """
    if repeats < 1:
        raise ValueError(f"`repeats` must be ≥ 1, got {repeats}.")
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    output = jax.block_until_ready(compiled(*args))  # warm-up
    if check is not None:
        check(output)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return Timing(compile_s, statistics.median(times), min(times), times, output)


def _git(*cmd: str) -> str:
    try:
        out = subprocess.run(["git", *cmd], cwd=REPO_ROOT, capture_output=True, text=True, check=True, timeout=10)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def environment() -> dict:
    """What a benchmark record needs to be comparable: device, versions, git state, host."""
    device = jax.devices()[0]
    try:
        load1 = os.getloadavg()[0]
    except OSError:
        load1 = None
    return {
        "device_kind": device.device_kind,
        "platform": device.platform,
        "jax_version": jax.__version__,
        "jaxlib_version": _jaxlib_version(),
        "git_sha": _git("rev-parse", "HEAD"),
        "git_dirty": _git("status", "--porcelain", "--untracked-files=no") not in ("", "unknown"),
        "cpu_model": cpu_model(),
        "nproc": os.cpu_count(),
        "loadavg_1m_at_start": load1,
        "python": platform.python_version(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }


def _jaxlib_version() -> str | None:
    try:
        import jaxlib

        return jaxlib.__version__
    except (ImportError, AttributeError):
        return None


def append_jsonl(path: Path, records: Sequence[dict]) -> None:
    """Append one JSON object per line (creating the folder if needed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    stamp = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    with path.open("a") as fh:
        for rec in records:
            fh.write(json.dumps({"timestamp": stamp, **rec}, sort_keys=True) + "\n")


def format_seconds(s: float | None) -> str:
    """Human-readable duration with a unit chosen for the magnitude."""
    if s is None:
        return "—"
    if s < 1e-3:
        return f"{s * 1e6:.1f} µs"
    if s < 1:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def format_table(rows: Sequence[dict], columns: Sequence[tuple[str, str]]) -> str:
    """Plain-text table; `columns` lists (key, header). Values are str()-ed as given."""
    header = [h for _, h in columns]
    body = [[str(r.get(k, "")) for k, _ in columns] for r in rows]
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(header)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))
    sep = "  ".join("-" * w for w in widths)
    out = [line, sep]
    out += ["  ".join(c.rjust(w) for c, w in zip(b, widths, strict=True)) for b in body]
    return "\n".join(out)
