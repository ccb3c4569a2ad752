"""Memory guards: estimate what a run, a sweep or a fit needs before anything is built or compiled, and refuse what the
machine cannot hold (a message with the estimate and the way out), unless the caller overrides it.

The estimate is an upper-bound model, not a measurement. A flexible fiber's right-hand side forms dense matrices
whatever the level: the effective mobility (6N)², the non-slip Jacobian 2(N−1)×6N and its products, and at the FTS
level the grand-mobility blocks M_uu, M_su, M_ss and M_ss⁻¹M_su. These `_FLOATS_PER_N2` coefficients (float64
entries per N², two copies for XLA's temporaries) were checked against XLA's compiled memory analysis (README,
"Output file" and "Accuracy and cost"). The diagnostics of a segment are vmapped over its P + 1 saved states, so
the peak is about (P + 2) right-hand sides; the trajectory file is built in memory once (its size), and a sweep
keeps every member's saved states and a little host bookkeeping per member (`_MEMBER_BYTES`). A fit's compiled
loss and gradient through the solve hold about `_FIT_RHS` right-hand sides (a step's stages and their
residuals for the backward pass) and the adjoint's checkpoints of the state (`_FIT_BYTES_PER_BEAD`).
"""

from __future__ import annotations

import math
import os

from ..hydro import ForceTorque, ForceTorqueStresslet, FreeDrain
from ..integrate import Problem
from ..scene import Scene

_FLOATS_PER_N2 = {"free_drain": 2 * 64, "ft": 2 * 100, "fts": 2 * 190}
"""Dense float64 entries per N² of one right-hand side evaluation, by hydrodynamics level (×2: temporaries)."""
_FLOATS_PER_BEAD_ROW = 60
"""Saved floats per bead and saved state (positions, orientations, velocities, forces and torques by term, ...)."""
_BASE_BYTES = 400e6
"""JAX, XLA and the compiled programs."""
_MEMBER_BYTES = 60e3
"""Host bookkeeping per sweep member (its scene, problem and status)."""
_FIT_RHS = {"recursive_checkpoint": 2, "backsolve": 2, "direct": 260}
"""Right-hand sides' worth of dense matrices (in the units of `_FLOATS_PER_N2`) a fit's loss and gradient hold, by
adjoint: about twice what XLA plans (its temporaries, FTS, tsit5, the default max_steps, N = 20 and 40): 2.9 kB·N²
with recursive_checkpoint (backsolve about the same: README, adjoints), 393 kB·N² with direct (it stores the
steps); at free drain recursive_checkpoint plans 0.24 kB·N²."""
_FIT_BYTES_PER_BEAD = {"recursive_checkpoint": 150e3, "backsolve": 150e3, "direct": 1.4e6}
"""The adjoint's checkpoints and stored steps of the state, per bead, by adjoint (twice the 74 kB and 0.69 MB
measured with them)."""


def available_memory() -> float:
    """Bytes this process can still allocate: the system's available memory, or the cgroup limit when lower."""
    avail = math.inf
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = float(line.split()[1]) * 1024
    except OSError:
        try:
            avail = float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            pass
    try:
        with open("/sys/fs/cgroup/memory.max") as fh:
            limit = fh.read().strip()
        with open("/sys/fs/cgroup/memory.current") as fh:
            used = float(fh.read().strip())
        if limit != "max":
            avail = min(avail, float(limit) - used)
    except (OSError, ValueError):
        pass
    return avail


def _gb(x: float) -> str:
    return f"{x / 1e9:.3g} GB" if x < 1e15 else f"{x:.2e} bytes"


def run_memory(scene) -> dict:
    """Estimated bytes of one run of `scene`: `{"solver", "file", "total"}` (see the module docstring)."""
    n = float(scene["fiber.n_beads"])
    per = float(scene["time.segment_saves"])
    saves = float(scene["time.duration"]) / float(scene["time.save_interval"]) + 1
    solver = _FLOATS_PER_N2[scene["hydrodynamics.level"]] * n * n * 8 * (per + 2)
    file = saves * n * _FLOATS_PER_BEAD_ROW * 8
    return {"solver": solver, "file": file, "total": _BASE_BYTES + solver + 2 * file}


def check_run_memory(scene, *, flag: str = "--ignore-memory-limit (check_memory=False)") -> None:
    """Refuse a run whose estimated memory exceeds what the machine has (`available_memory`).

    Raises:
        MemoryError: with the estimate, what dominates it and the way out.
    """
    need, have = run_memory(scene), available_memory()
    if need["total"] <= have:
        return
    n = scene["fiber.n_beads"]
    if need["solver"] >= need["file"]:
        why = (
            f"dense {scene['hydrodynamics.level']} mobility and non-slip matrices at N = {n}: "
            f"{_gb(need['solver'])}, growing as N²"
        )
        out = "fewer beads, a cheaper level (free_drain < ft < fts) or a smaller time.segment_saves"
    else:
        why = f"the trajectory file of {n} beads × {scene['time.duration'] / scene['time.save_interval']:.4g} saves"
        out = "a longer time.save_interval, a shorter time.duration or fewer beads"
    raise MemoryError(
        f"This run needs about {_gb(need['total'])} of memory ({why}); the machine has {_gb(have)} available. "
        f"Use {out}, or override with {flag}."
    )


def check_sweep_memory(scene, vary, *, zip: bool, chunk_size, flag: str) -> None:
    """Refuse a sweep whose members (all kept) and chunk (members × one run's solver memory) exceed the machine's
    available memory, from the number of values of each key alone (before any member is made).

    Raises:
        MemoryError: with the estimate and the way out (fewer members, a smaller chunk).
    """
    lengths = [len(v) for v in vary.values() if hasattr(v, "__len__")]
    if not lengths:
        return
    members = min(lengths) if zip else math.prod(lengths)
    chunk = members if chunk_size is None else min(int(chunk_size), members)
    one = run_memory(scene)
    keep = members * (_MEMBER_BYTES + one["file"])
    need = _BASE_BYTES + keep + chunk * one["solver"]
    have = available_memory()
    if need <= have:
        return
    raise MemoryError(
        f"This sweep of {members:,} members, {chunk:,} per chunk, needs about {_gb(need)} of memory "
        f"({_gb(keep)} to keep the members, {_gb(chunk * one['solver'])} for a chunk); the machine has "
        f"{_gb(have)} available. Use fewer values (members), a smaller --chunk-size, or override with {flag}."
    )


_LEVEL_NAMES = {FreeDrain: "free_drain", ForceTorque: "ft", ForceTorqueStresslet: "fts"}


def fit_memory(n_beads: int, level: str, adjoint: str) -> dict:
    """Estimated bytes of a fit's compiled loss and gradient: `{"solver", "total"}` (see the module docstring)."""
    n = float(n_beads)
    solver = _FIT_RHS.get(adjoint, max(_FIT_RHS.values())) * _FLOATS_PER_N2[level] * n * n * 8
    states = _FIT_BYTES_PER_BEAD.get(adjoint, max(_FIT_BYTES_PER_BEAD.values())) * n
    return {"solver": solver, "total": _BASE_BYTES + solver + states}


def _fit_size(scene_or_problem) -> tuple[int, str] | None:
    """`(n_beads, level)` of a `Scene` (from its keys, before it is built) or a `Problem` (its model and state);
    None for anything else (a builder would have to run first)."""
    if isinstance(scene_or_problem, Scene):
        return int(scene_or_problem["fiber.n_beads"]), scene_or_problem["hydrodynamics.level"]
    if isinstance(scene_or_problem, Problem):
        level = _LEVEL_NAMES.get(type(getattr(scene_or_problem.model, "hydrodynamics", None)))
        positions = getattr(scene_or_problem.y0, "positions", None)
        if level is not None and positions is not None:
            return int(positions.shape[0]), level
    return None


def check_fit_memory(scene_or_problem, *, adjoint: str, flag: str = "--ignore-memory-limit (check_memory=False)"):
    """Refuse a fit whose estimated memory (`fit_memory`) exceeds what the machine has (`available_memory`),
    before its problem is built or anything compiles. A `Scene` or a `Problem` is estimated; a builder is not.

    Raises:
        MemoryError: with the estimate, what dominates it and the way out.
    """
    size = _fit_size(scene_or_problem)
    if size is None:
        return
    n, level = size
    need, have = fit_memory(n, level, adjoint), available_memory()
    if need["total"] <= have:
        return
    ways = ["fewer beads"]
    if level != "free_drain":
        ways.append("a cheaper level (free_drain < ft < fts)")
    if adjoint != "recursive_checkpoint":
        ways.append("the recursive_checkpoint adjoint (--adjoint)")
    raise MemoryError(
        f"This fit needs about {_gb(need['total'])} of memory (the gradient through the solve holds dense {level} "
        f"mobility and non-slip matrices at N = {n}: {_gb(need['solver'])}, growing as N², with the {adjoint} "
        f"adjoint); the machine has {_gb(have)} available. Use {', '.join(ways)}, or override with {flag}."
    )
