r"""The batch engine: problems of one structure integrated together, as one compiled, vmapped program.

Every application that runs many members (a parameter sweep, the flexible study's stiffness sweep) goes through
here. Members are `jaxfiber.integrate.Problem`s whose models and initial states have the same tree structure and
static configuration and which share the save times and integrator options; only array values differ.

* `ProblemBatch.stack(problems)`: the members' array leaves stacked along a leading member axis.
* `solve_batch(batch)`: `simulate` under `jax.vmap` over the members, jit-compiled once per structure (traces
  counted with `eqx.debug.get_num_traces(solve_batch)`). The adaptive loop runs until the slowest member is done;
  members that finished early are masked.
* `run_problems(problems, chunk_size=..., devices=...)`: chunks of `chunk_size` members (the last padded with
  copies of its last member, so every chunk has one shape and the program compiles once), each chunk sharded
  along the member axis over `devices`; every member gets its own status (`"successful"` or `"failed: …"`).
  A failed member never raises and never spoils the others.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics import RigidFiber
from ..integrate import NON_FINITE, IntegratorOptions, Problem, Solution, result_message, simulate

# ----------------------------------------------------------------------------------------------------------
# The stacked members and the batched program


class ProblemBatch(eqx.Module):
    """Problems of one structure stacked along a leading member axis: what one vmapped solve integrates.

    Attributes:
        models: the members' models as one model tree whose array leaves have a leading axis `(M, ...)`.
        y0: the initial states, stacked the same way.
        save_times: `(n_save,)` save times (time units), shared.
        options: the shared `IntegratorOptions` (compiled into the program).
    """

    models: object
    y0: object
    save_times: jax.Array
    options: IntegratorOptions = eqx.field(static=True)

    @classmethod
    def stack(cls, problems: Sequence[Problem], *, pad_to: int | None = None) -> ProblemBatch:
        """Stack `problems` (padded to `pad_to` members with copies of the last); they must share one structure."""
        problems = list(problems)
        if not problems:
            raise ValueError("A batch needs at least one problem.")
        check_batchable(problems)
        padded = problems + [problems[-1]] * ((pad_to or len(problems)) - len(problems))
        static = eqx.partition(padded[0].model, eqx.is_array)[1]
        dynamic = _stack([eqx.partition(p.model, eqx.is_array)[0] for p in padded])
        y0 = _stack([p.y0 for p in padded])
        dtype = jax.tree_util.tree_leaves(y0)[0].dtype
        save_times = jnp.asarray(np.asarray(padded[0].save_times), dtype=dtype)
        return cls(eqx.combine(dynamic, static), y0, save_times, padded[0].options)

    @property
    def n_members(self) -> int:
        return int(jax.tree_util.tree_leaves(self.y0)[0].shape[0])


@eqx.filter_jit
@eqx.debug.assert_max_traces(max_traces=None)
def solve_batch(batch: ProblemBatch) -> Solution:
    """Integrate every member of `batch` (`simulate` under `jax.vmap`); the `Solution`'s leaves get a leading
    member axis. One compilation per structure; `eqx.debug.get_num_traces(solve_batch)` counts them."""
    dynamic, static = eqx.partition(batch.models, eqx.is_array)
    options = batch.options.as_kwargs()

    def one(dyn, y):
        return simulate(eqx.combine(dyn, static), y, batch.save_times, **options)

    return jax.vmap(one)(dynamic, batch.y0)


@eqx.filter_jit
def _rigid_positions(models, ys):
    """Bead positions `(M, n_save, N, 3)` of stacked rigid models and their saved states."""
    dynamic, static = eqx.partition(models, eqx.is_array)

    def one(dyn, y):
        return jax.vmap(eqx.combine(dyn, static).bead_positions)(y)

    return jax.vmap(one)(dynamic, ys)


def _stack(trees):
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


# ----------------------------------------------------------------------------------------------------------
# One structure


def batch_difference(a: Problem, b: Problem) -> str | None:
    """What differs between two problems that would stop them sharing one compiled program, in words (None if
    nothing does): the integrator options, the save times, a tree structure, a leaf's shape/dtype, or the
    model's static configuration."""
    o_a, o_b = a.options.as_kwargs(), b.options.as_kwargs()
    if o_a != o_b:
        diff = [f"{k}: {o_a[k]!r} vs {o_b[k]!r}" for k in o_a if o_a[k] != o_b[k]]
        return "the integrator settings (compiled into the program) differ: " + "; ".join(diff)
    t_a, t_b = np.asarray(a.save_times), np.asarray(b.save_times)
    if t_a.shape != t_b.shape or not np.array_equal(t_a, t_b):
        return f"the save times differ ({t_a.size} vs {t_b.size} times, ending at {t_a[-1]:g} vs {t_b[-1]:g})"
    dyn_a, stat_a = eqx.partition(a.model, eqx.is_array)
    dyn_b, stat_b = eqx.partition(b.model, eqx.is_array)
    for what, ta, tb in (("model", (dyn_a, stat_a), (dyn_b, stat_b)), ("initial state", a.y0, b.y0)):
        if jax.tree_util.tree_structure(ta) != jax.tree_util.tree_structure(tb):
            return f"the {what}'s structure differs (a term, the flow or a static option present in one only)"
        pa = jax.tree_util.tree_flatten_with_path(ta)[0]
        pb = jax.tree_util.tree_flatten_with_path(tb)[0]
        for (path, la), (_, lb) in zip(pa, pb, strict=True):
            sa = (np.shape(la), getattr(la, "dtype", None))
            sb = (np.shape(lb), getattr(lb, "dtype", None))
            if sa != sb:
                return f"{what} leaf {jax.tree_util.keystr(path)} has shape/dtype {sa} vs {sb}"
    if not eqx.tree_equal(stat_a, stat_b):
        return "the model's static configuration differs"
    return None


def check_batchable(problems: Sequence[Problem]) -> None:
    """Raise a `ValueError` naming the first member that cannot share the first one's compiled program."""
    for j in range(1, len(problems)):
        why = batch_difference(problems[0], problems[j])
        if why is not None:
            raise ValueError(f"Batch member {j} cannot share the compiled program of member 0: {why}.")


# ----------------------------------------------------------------------------------------------------------
# Devices


def resolve_devices(devices) -> list:
    """`None` (all devices of the default backend), a count, or a list → a non-empty list of devices."""
    if devices is None:
        return list(jax.devices())
    if isinstance(devices, int):
        all_ = jax.devices()
        if not 1 <= devices <= len(all_):
            raise ValueError(f"`devices` = {devices}, but {len(all_)} devices are available.")
        return list(all_[:devices])
    devices = list(devices)
    if not devices:
        raise ValueError("`devices` is empty.")
    return devices


def _place(batch: ProblemBatch, devices) -> ProblemBatch:
    """Put the batch's arrays on the devices: member-axis leaves sharded along axis 0, the save times replicated."""
    if len(devices) == 1:
        sharded = replicated = devices[0]
    else:
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        mesh = Mesh(np.asarray(devices), ("batch",))
        sharded, replicated = NamedSharding(mesh, PartitionSpec("batch")), NamedSharding(mesh, PartitionSpec())
    dynamic, static = eqx.partition(batch.models, eqx.is_array)
    models = eqx.combine(jax.device_put(dynamic, sharded), static)
    y0 = jax.device_put(batch.y0, sharded)
    return ProblemBatch(models, y0, jax.device_put(batch.save_times, replicated), batch.options)


def chunk_length(chunk_size: int | None, n_members: int, n_devices: int) -> int:
    """Members per compiled call: `chunk_size` (default all, at most `n_members`) rounded up to a multiple of the
    device count."""
    if chunk_size is not None and (int(chunk_size) != chunk_size or chunk_size < 1):
        raise ValueError(f"`chunk_size` must be a positive integer, got {chunk_size!r}.")
    k = n_members if chunk_size is None else min(int(chunk_size), n_members)
    return int(math.ceil(k / n_devices) * n_devices)


# ----------------------------------------------------------------------------------------------------------
# Chunks and statuses

META = ("status", "ok", "n_saved", "num_steps", "num_rejected_steps")
"""Per-member entries of a chunk's results that are not saved states."""


def _statuses(sol: Solution, n_real: int):
    """Per member: status text, ok flag, number of leading finite saved states."""
    finite = None
    for leaf in jax.tree_util.tree_leaves(sol.ys):
        a = np.asarray(leaf)
        f = np.all(np.isfinite(a.reshape(a.shape[0], a.shape[1], -1)), axis=2)
        finite = f if finite is None else finite & f
    n_saved = np.where(finite.all(axis=1), finite.shape[1], np.argmin(finite, axis=1))
    codes = np.asarray(jax.tree_util.tree_leaves(sol.result)[0])
    message = {}
    for c in np.unique(codes[:n_real]):
        i = int(np.nonzero(codes == c)[0][0])
        member = jax.tree.map(lambda a, i=i: a[i], sol)
        ok, msg = result_message(member)
        message[int(c)] = None if (ok or msg == NON_FINITE) else msg  # None: the solver succeeded
    status, ok = [], np.zeros(n_real, bool)
    for i in range(n_real):
        msg = message[int(codes[i])]
        if msg is None and finite[i, -1]:
            status.append("successful")
            ok[i] = True
        else:
            status.append("failed: " + (msg if msg is not None else NON_FINITE))
    return status, ok, n_saved[:n_real]


def run_chunk(problems: Sequence[Problem], devices, pad_to: int) -> dict:
    """Run one chunk of problems (padded to `pad_to` members) → NumPy results of the real members.

    Returns:
        dict: every saved state field by name `(m, n_save, ...)` (and `positions` `(m, n_save, N, 3)` of rigid
        fibers), `status` (object array of str), `ok` (bool), `n_saved` (leading finite saved states),
        `num_steps`, `num_rejected_steps`.
    """
    n_real = len(problems)
    batch = _place(ProblemBatch.stack(problems, pad_to=pad_to), devices)
    sol = jax.block_until_ready(solve_batch(batch))
    status, ok, n_saved = _statuses(sol, n_real)
    out = {f.name: np.asarray(getattr(sol.ys, f.name))[:n_real] for f in dataclasses.fields(sol.ys)}
    if isinstance(batch.models, RigidFiber):
        real = jax.tree.map(lambda a: a[:n_real] if eqx.is_array(a) else a, (batch.models, sol.ys))
        out["positions"] = np.asarray(_rigid_positions(*real))
    out.update(
        status=np.asarray(status, dtype=object),
        ok=ok,
        n_saved=n_saved,
        num_steps=np.asarray(sol.num_steps)[:n_real],
        num_rejected_steps=np.asarray(sol.num_rejected_steps)[:n_real],
    )
    return out


def assemble(parts: Sequence[dict]) -> dict:
    """The chunks' results concatenated along the member axis."""
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


# ----------------------------------------------------------------------------------------------------------
# Driver


@dataclasses.dataclass(frozen=True)
class BatchRun:
    """What `run_problems` computed, per member (M members, in the order given).

    Attributes:
        states: every saved field by name, `(M, n_save, ...)` (`positions`, `orientations` / `center`,
            `orientation`; rigid fibers also get `positions` (length)).
        status: per member `"successful"` or `"failed: …"`; ok: `(M,)` bool; n_saved: `(M,)` leading finite
            saved states; num_steps, num_rejected_steps: `(M,)` solver statistics.
        chunk_size: members per compiled call; n_devices: devices each chunk was sharded over.
        chunk_seconds: wall time of each chunk (s; the first includes the compilation).
        n_traces: traces of `solve_batch` during the run (0 when the program was already compiled).
    """

    states: dict
    status: tuple
    ok: np.ndarray
    n_saved: np.ndarray
    num_steps: np.ndarray
    num_rejected_steps: np.ndarray
    chunk_size: int
    n_devices: int
    chunk_seconds: tuple
    n_traces: int

    @classmethod
    def from_parts(cls, parts, *, chunk_size, n_devices, chunk_seconds, n_traces) -> BatchRun:
        data = assemble(parts)
        return cls(
            states={k: v for k, v in data.items() if k not in META},
            status=tuple(str(s) for s in data["status"]),
            ok=np.asarray(data["ok"], bool),
            n_saved=np.asarray(data["n_saved"]),
            num_steps=np.asarray(data["num_steps"]),
            num_rejected_steps=np.asarray(data["num_rejected_steps"]),
            chunk_size=chunk_size,
            n_devices=n_devices,
            chunk_seconds=tuple(chunk_seconds),
            n_traces=n_traces,
        )

    @property
    def n_chunks(self) -> int:
        return len(self.chunk_seconds)

    def member_states(self, i: int, like):
        """Member `i`'s saved states as a state of the type of `like` (e.g. its `y0`), leading axis n_save."""
        return type(like)(**{f.name: self.states[f.name][i] for f in dataclasses.fields(like)})


def run_problems(
    problems: Sequence[Problem],
    *,
    chunk_size: int | None = None,
    devices=None,
    on_chunk: Callable[[int, dict], None] | None = None,
) -> BatchRun:
    """Integrate problems of one structure in chunks of one compiled, vmapped program (optionally sharded).

    Args:
        problems: the members (`Problem`s of one structure, same save times and options).
        chunk_size: members per compiled call (default: all); bounds memory. The last chunk is padded.
        devices: devices to shard each chunk across: `None` (all devices of the default backend), a count, or a
            list. Chunks are rounded up to a multiple of the device count.
        on_chunk: called as `on_chunk(members_done, part)` after each chunk (`part`: that chunk's results).

    Returns:
        `BatchRun`. Failed members do not raise: their `status` says why.
    """
    problems = list(problems)
    check_batchable(problems)
    devs = resolve_devices(devices)
    k = chunk_length(chunk_size, len(problems), len(devs))
    traces0 = eqx.debug.get_num_traces(solve_batch)
    parts, seconds = [], []
    for start in range(0, len(problems), k):
        t = time.perf_counter()
        parts.append(run_chunk(problems[start : start + k], devs, k))
        seconds.append(time.perf_counter() - t)
        if on_chunk is not None:
            on_chunk(min(start + k, len(problems)), parts[-1])
    return BatchRun.from_parts(
        parts,
        chunk_size=k,
        n_devices=len(devs),
        chunk_seconds=seconds,
        n_traces=eqx.debug.get_num_traces(solve_batch) - traces0,
    )
