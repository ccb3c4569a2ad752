r"""Parameter sweeps: scenes that differ only in parameter values, run as one jit-compiled vmapped program.

`sweep(scene, vary={"fiber.bend_stiffness": [1, 10, 100], "flow.rate": [0.5, 1.0]})` makes one member scene per
combination of values (an outer-product grid by default, C order with the first key slowest; `zip=True` pairs the
i-th values instead), builds each member's model, checks that all models have the same tree structure and
static configuration (else a `ValueError` names the key that changes the structure: a sweep varies values, not
which effects exist), stacks their array leaves and integrates them together under `jax.vmap`.

* **One compilation.** Members are run in chunks of `chunk_size` (default: all at once); the last chunk is padded
  with copies of its last member so every chunk has the same shape and the program compiles once.
* **Failures stay per member.** The solves run with `throw=False`; each member gets its own status
  (`"successful"` or `"failed: …"`, e.g. `max_steps` reached by a stiff member or a non-finite state), and the
  others are unaffected.
* **Devices.** With several devices (default: all devices of the default backend) each chunk is sharded along the
  batch axis (`NamedSharding` of a 1-d mesh); the chunk is padded to a multiple of the device count.
* **Dask.** `sweep(..., cluster=client)` or `sweep_dask(scene, vary, client)` sends each chunk (one vmapped
  program) to a `dask.distributed` client as a task; each worker compiles once and runs its chunks.

Besides scene keys, `vary` accepts `fiber.initial.angle` (rad): the fiber axis at that angle from $e_x$ in the
x–y (shear) plane, i.e. `fiber.initial.direction = (cos φ, sin φ, 0)`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._misc import nearest
from ..dynamics._rigid import RigidFiber
from ..integrate import NON_FINITE, result_message, simulate
from ..scene._build import build
from ..scene._keys import SCENE_KEYS
from ..scene._scene import Scene, scene_from_dict

SWEEP_ALIASES = {
    "fiber.initial.angle": "rad; the fiber axis at this angle from e_x in the x–y plane: "
    "fiber.initial.direction = (cos φ, sin φ, 0)",
}
"""Keys `vary` accepts besides scene keys, with their meaning."""

_TRACES = [0]
"""Traces of the batched program (tests assert one compilation per sweep structure)."""


# ----------------------------------------------------------------------------------------------------------
# Members


def _canonical_value(key: str, value):
    """A value in the type its scene key wants (NumPy scalars → Python numbers, lists → tuples)."""
    if key in SWEEP_ALIASES:
        return float(value)
    kind = SCENE_KEYS[key].kind
    if kind == "float":
        return float(value)
    if kind == "int":
        if float(value) != int(value):
            raise ValueError(f"Sweep values of `{key}` must be integers, got {value!r}.")
        return int(value)
    if kind == "bool":
        return bool(value)
    if kind == "vec3":
        return tuple(float(v) for v in value)
    if kind == "mat3":
        return tuple(tuple(float(v) for v in row) for row in value)
    return value


def _changes(key: str, value) -> dict:
    if key == "fiber.initial.angle":
        return {"fiber.initial.direction": (math.cos(value), math.sin(value), 0.0)}
    return {key: value}


def expand_vary(vary: Mapping, *, zip: bool = False):
    """Keys, each member's values and the grid shape of a `vary` mapping.

    Returns:
        `(keys, members, shape)`: `members` is a list of value tuples (one per member, in `keys` order); outer
        grid: C order over the keys (the first key slowest), `shape` the number of values per key; zip: member i
        takes the i-th value of every key, `shape = (M,)`.
    """
    if not isinstance(vary, Mapping) or not vary:
        raise ValueError("`vary` must be a non-empty mapping of scene key → list of values.")
    keys = tuple(vary)
    lists = []
    for key in keys:
        if key not in SCENE_KEYS and key not in SWEEP_ALIASES:
            options = list(SCENE_KEYS) + list(SWEEP_ALIASES)
            raise ValueError(f"Unknown sweep key `{key}`.{nearest(key, options)}")
        values = vary[key]
        if isinstance(values, str | bytes) or not isinstance(values, Sequence | np.ndarray):
            raise ValueError(f"Sweep values of `{key}` must be a list, got {values!r}.")
        values = list(values)
        if not values:
            raise ValueError(f"Sweep key `{key}` has no values.")
        lists.append([_canonical_value(key, v) for v in values])
    if zip:
        lengths = {len(v) for v in lists}
        if len(lengths) != 1:
            shown = ", ".join(f"`{k}`: {len(v)}" for k, v in _zip(keys, lists, strict=True))
            raise ValueError(f"zip=True needs the same number of values for every key, got {shown}.")
        members = list(_zip(*lists))
        shape = (len(members),)
    else:
        members = list(itertools.product(*lists))
        shape = tuple(len(v) for v in lists)
    return keys, members, shape


_zip = zip


def member_scenes(scene: Scene, keys, members) -> list[Scene]:
    """Each member's scene (`scene` with that member's values), validated; errors name the member."""
    out = []
    for i, values in enumerate(members):
        changes = {}
        for k, v in _zip(keys, values, strict=True):
            changes.update(_changes(k, v))
        try:
            out.append(scene.replace(**changes))
        except ValueError as e:
            shown = ", ".join(f"{k} = {v!r}" for k, v in _zip(keys, values, strict=True))
            raise ValueError(f"Sweep member {i} ({shown}): {e}") from None
    return out


def _build_member(scene: Scene):
    problem = build(scene)
    model, y0, save_times, kwargs = problem.model, problem.y0, problem.save_times, problem.options.as_kwargs()
    dynamic, static = eqx.partition(model, eqx.is_array)
    return dynamic, static, y0, np.asarray(save_times), tuple(sorted(kwargs.items()))


def _difference(a, b) -> str | None:
    """What differs in structure between two built members, in words (None if nothing does)."""
    dyn_a, stat_a, y_a, t_a, o_a = a
    dyn_b, stat_b, y_b, t_b, o_b = b
    if o_a != o_b:
        diff = [f"{k}: {va!r} vs {vb!r}" for (k, va), (_, vb) in _zip(o_a, o_b) if va != vb]
        return "the integrator settings (compiled into the program) differ: " + "; ".join(diff)
    if t_a.shape != t_b.shape or not np.array_equal(t_a, t_b):
        return f"the save times differ ({t_a.size} vs {t_b.size} times, ending at {t_a[-1]:g} vs {t_b[-1]:g})"
    for what, ta, tb in (("model", (dyn_a, stat_a), (dyn_b, stat_b)), ("initial state", y_a, y_b)):
        if jax.tree_util.tree_structure(ta) != jax.tree_util.tree_structure(tb):
            return f"the {what}'s structure differs (a term, the flow or a static option present in one only)"
        pa = jax.tree_util.tree_flatten_with_path(ta)[0]
        pb = jax.tree_util.tree_flatten_with_path(tb)[0]
        for (path, la), (_, lb) in _zip(pa, pb):
            sa, sb = (
                (np.shape(la), getattr(la, "dtype", None)),
                (np.shape(lb), getattr(lb, "dtype", None)),
            )
            if sa != sb:
                return f"{what} leaf {jax.tree_util.keystr(path)} has shape/dtype {sa} vs {sb}"
    if not eqx.tree_equal(stat_a, stat_b):
        return "the model's static configuration differs"
    return None


def _check_compatible(scene, keys, members, builds):
    """Raise a ValueError naming the varied key that changes the compiled program, if any."""
    first = builds[0]
    for j in range(1, len(builds)):
        why = _difference(first, builds[j])
        if why is None:
            continue
        culprits = []
        for i, k in enumerate(keys):  # which key alone changes the structure?
            if members[j][i] == members[0][i]:
                continue
            changes = {}
            for kk, v in _zip(keys, members[0]):
                changes.update(_changes(kk, v))
            changes.update(_changes(k, members[j][i]))
            try:
                alone = _build_member(scene.replace(**changes))
            except ValueError:
                continue
            if _difference(first, alone) is not None:
                culprits.append((k, members[0][i], members[j][i]))
        if culprits:
            k, v0, vj = culprits[0]
            lead = f"Varying `{k}` ({v0!r} → {vj!r}) changes the compiled program: {why}"
        else:
            shown = ", ".join(f"{k} = {v!r}" for k, v in _zip(keys, members[j]))
            lead = f"Sweep member {j} ({shown}) changes the compiled program: {why}"
        raise ValueError(
            lead + ". A sweep runs one program, so only parameter values may vary; run separate sweeps for "
            "structural choices (effects, hydrodynamics level, number of beads, flow type quiescent, integrator)."
        )


# ----------------------------------------------------------------------------------------------------------
# The batched program


@eqx.filter_jit
def _run_batch(dynamic, static, y0, save_times, options):
    """Integrate a batch: `dynamic`/`y0` have a leading batch axis; `static`, `save_times`, `options` are shared."""
    _TRACES[0] += 1

    def one(dyn, y):
        return simulate(eqx.combine(dyn, static), y, save_times, **dict(options))

    return jax.vmap(one)(dynamic, y0)


def _stack(trees):
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


def _resolve_devices(devices):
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


def _place(tree, devices, batched: bool):
    """Put arrays on the devices: batched leaves sharded along axis 0, the others replicated."""
    if len(devices) == 1:
        return jax.device_put(tree, devices[0])
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.asarray(devices), ("batch",))
    sharding = NamedSharding(mesh, PartitionSpec("batch") if batched else PartitionSpec())
    return jax.device_put(tree, sharding)


def _statuses(sol, n_real: int):
    """Per member: status text, ok flag, number of leading finite saved states."""
    leaves = jax.tree_util.tree_leaves(sol.ys)
    finite = None
    for leaf in leaves:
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
        message[int(c)] = None if (ok or msg == NON_FINITE) else msg  # None: solver succeeded
    status, ok = [], np.zeros(n_real, bool)
    for i in range(n_real):
        msg = message[int(codes[i])]
        if msg is None and finite[i, -1]:
            status.append("successful")
            ok[i] = True
        else:
            status.append("failed: " + (msg if msg is not None else NON_FINITE))
    return status, ok, n_saved[:n_real]


def _run_chunk(built: list, devices, pad_to: int) -> dict:
    """Run one chunk of built members (padded to `pad_to` with copies of the last) → NumPy results."""
    n_real = len(built)
    padded = built + [built[-1]] * (pad_to - n_real)
    _, static, _, save_times, options = padded[0]
    dynamic = _place(_stack([b[0] for b in padded]), devices, True)
    y0 = _place(_stack([b[2] for b in padded]), devices, True)
    ts = _place(jnp.asarray(save_times, dtype=jax.tree_util.tree_leaves(y0)[0].dtype), devices, False)
    sol = _run_batch(dynamic, static, y0, ts, options)
    sol = jax.block_until_ready(sol)
    status, ok, n_saved = _statuses(sol, n_real)
    out = {name: np.asarray(getattr(sol.ys, name))[:n_real] for name in _state_fields(sol.ys)}
    if isinstance(static, RigidFiber):
        stacked = jax.tree.map(lambda a: a[:n_real], sol.ys)
        dyn = _stack([b[0] for b in built])
        out["positions"] = np.asarray(_rigid_positions(dyn, static, stacked))
    out.update(
        status=np.asarray(status, dtype=object),
        ok=ok,
        n_saved=n_saved,
        num_steps=np.asarray(sol.num_steps)[:n_real],
        num_rejected_steps=np.asarray(sol.num_rejected_steps)[:n_real],
    )
    return out


@eqx.filter_jit
def _rigid_positions(dynamic, static, ys):
    def one(dyn, y):
        model = eqx.combine(dyn, static)
        return jax.vmap(model.bead_positions)(y)

    return jax.vmap(one)(dynamic, ys)


def _state_fields(ys) -> list[str]:
    return [f.name for f in dataclasses.fields(ys)]


def _chunk_task(givens: list, source, pad_to: int, x64: bool) -> dict:
    """A dask task: rebuild the chunk's member scenes from their given keys and run them (one vmapped program)."""
    with jax.enable_x64(x64):
        scenes = [scene_from_dict(dict(g), source=source) for g in givens]
        built = [_build_member(s) for s in scenes]
        return _run_chunk(built, [jax.devices()[0]], pad_to)


# ----------------------------------------------------------------------------------------------------------
# Driver


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """What a sweep computed. Member i of an outer grid sits at `np.unravel_index(i, shape)`.

    Attributes:
        scene: the base scene. keys: the varied keys, in grid order. grid: `"outer"` or `"zip"`.
        shape: grid shape (`(M,)` for zip).
        values: key → `(M,)` (or `(M, 3)`) value of every member (the coordinates).
        grid_values: key → the listed values.
        scenes: the M member scenes.
        time: `(n_save,)` save times (shared).
        positions: `(M, n_save, N, 3)` bead positions; orientations `(M, n_save, N, 4)` (flexible), center /
            orientation (rigid) in `states`.
        states: every saved field by name (`positions`, `orientations` / `center`, `orientation`, …).
        status: per member `"successful"` or `"failed: …"`; ok: `(M,)` bool; n_saved: `(M,)` leading finite
            saved states; num_steps, num_rejected_steps: `(M,)` solver statistics.
        chunk_size: members per compiled call (after rounding to the device count); n_chunks; n_devices;
            backend: `"local"` or `"dask"`.
        n_traces: traces of the batched program during this call (local backend; `None` for dask).
        wall_time: seconds (compilation included). first_chunk_time: seconds of the first chunk (mostly
            compilation). path: the HDF5 file written, if any.
    """

    scene: Scene
    keys: tuple
    grid: str
    shape: tuple
    values: dict
    grid_values: dict
    scenes: tuple
    time: np.ndarray
    states: dict
    status: tuple
    ok: np.ndarray
    n_saved: np.ndarray
    num_steps: np.ndarray
    num_rejected_steps: np.ndarray
    chunk_size: int
    n_chunks: int
    n_devices: int
    backend: str
    n_traces: int | None
    wall_time: float
    first_chunk_time: float
    path: str | None = None

    @property
    def positions(self) -> np.ndarray:
        return self.states["positions"]

    @property
    def orientations(self) -> np.ndarray | None:
        return self.states.get("orientations")

    @property
    def n_members(self) -> int:
        return len(self.scenes)

    def grid_view(self, name: str = "positions") -> np.ndarray:
        """A per-member array reshaped to the grid: `(*shape, ...)`."""
        a = self.states[name] if name in self.states else getattr(self, name)
        a = np.asarray(a)
        return a.reshape(*self.shape, *a.shape[1:])

    def summary(self) -> str:
        n_failed = int((~self.ok).sum())
        keys = ", ".join(f"{k} ({len(v)} values)" for k, v in self.grid_values.items())
        lines = [
            f"jaxfiber sweep: {self.n_members} members ({self.grid} grid over {keys}), {self.n_chunks} chunks of "
            f"{self.chunk_size} on {self.n_devices} device(s), backend {self.backend}",
            f"  wall time {self.wall_time:.1f} s (first chunk {self.first_chunk_time:.1f} s), "
            f"solver steps {int(self.num_steps.sum())}",
            f"  {self.n_members - n_failed} successful, {n_failed} failed",
        ]
        for i in np.nonzero(~self.ok)[0][:5]:
            shown = ", ".join(f"{k} = {_fmt(self.values[k][i])}" for k in self.keys)
            lines.append(f"    member {i} ({shown}): {self.status[i]}")
        if self.path:
            lines.append(f"  output {self.path}")
        return "\n".join(lines)

    def save(self, path, *, force: bool = False) -> None:
        """Write the sweep to HDF5 (layout: `jaxfiber._io`)."""
        from ..io._files import write_sweep

        arrays = {
            "time": self.time,
            **self.states,
            "status": np.asarray(self.status, dtype=object),
            "ok": self.ok,
            "n_saved": self.n_saved,
            "num_steps": self.num_steps,
            "num_rejected_steps": self.num_rejected_steps,
        }
        attrs = dict(
            scene=self.scene.to_toml(),
            keys=list(self.keys),
            grid=self.grid,
            shape=list(self.shape),
            n_members=self.n_members,
            chunk_size=self.chunk_size,
            n_chunks=self.n_chunks,
            n_devices=self.n_devices,
            backend=self.backend,
            wall_time=self.wall_time,
            n_failed=int((~self.ok).sum()),
        )
        write_sweep(
            path,
            arrays,
            self.values,
            self.grid_values,
            [s.to_toml() for s in self.scenes],
            attrs,
            force=force,
        )


def _fmt(v):
    v = np.asarray(v)
    return f"{v.item():g}" if v.ndim == 0 and v.dtype.kind in "fi" else str(v.tolist())


class _SweepProgress:
    def __init__(self, enabled: bool, n_chunks: int, n_members: int, stream=None):
        self.enabled, self.n_chunks, self.n_members = enabled, n_chunks, n_members
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.done = self.members = self.failed = 0
        if enabled:
            self.stream.write(f"sweep: {n_members} members in {n_chunks} chunks; compiling the batched solve…\n")
            self.stream.flush()

    def update(self, n_members: int, n_failed: int):
        self.done += 1
        self.members += n_members
        self.failed += n_failed
        if not self.enabled:
            return
        el = time.perf_counter() - self.start
        eta = el / self.done * (self.n_chunks - self.done)
        bar = "#" * int(round(20 * self.done / self.n_chunks))
        self.stream.write(
            f"sweep [{bar:-<20}] chunk {self.done}/{self.n_chunks}  {self.members}/{self.n_members} members  "
            f"{self.failed} failed  elapsed {el:.0f} s  ETA {eta:.0f} s\n"
        )
        self.stream.flush()


def _grid_values(keys, vary):
    return {k: np.asarray([_canonical_value(k, v) for v in vary[k]]) for k in keys}


def _prepare(scene, vary, zip):
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a Scene (see load_scene), got {type(scene).__name__}.")
    keys, members, shape = expand_vary(vary, zip=zip)
    scenes = member_scenes(scene, keys, members)
    values = {k: np.asarray([m[i] for m in members]) for i, k in enumerate(keys)}
    return keys, members, shape, scenes, values


def _prepare_checked(scene, vary, zip, output, force):
    """Refuse an existing output (before any work), expand the grid, build and check every member."""
    if output is not None and os.path.exists(output) and not force:
        raise FileExistsError(f"Output file {os.fspath(output)!r} already exists; pass force=True (CLI: --force).")
    keys, members, shape, scenes, values = _prepare(scene, vary, zip)
    built = [_build_member(s) for s in scenes]
    _check_compatible(scene, keys, members, built)
    return keys, members, shape, scenes, values, built


def _assemble(parts: list[dict]) -> dict:
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


def sweep(
    scene: Scene,
    vary: Mapping,
    *,
    zip: bool = False,
    chunk_size: int | None = None,
    devices=None,
    output=None,
    force: bool = False,
    cluster=None,
    progress: bool = True,
) -> SweepResult:
    """Run the members of a parameter sweep as one compiled, vmapped program (chunked, optionally sharded).

    Args:
        scene: the base `Scene`.
        vary: scene key (or `SWEEP_ALIASES` key) → list of values; every key must vary only values, never the
            model's structure.
        zip: pair the i-th values of all keys (all lists the same length) instead of the outer product.
        chunk_size: members per compiled call (default: all); bounds memory. The last chunk is padded.
        devices: devices to shard each chunk across: `None` (all devices of the default backend), a count, or a
            list. Chunks are rounded up to a multiple of the device count.
        output: HDF5 path to write (layout in `jaxfiber._io`); `force` overwrites an existing file.
        cluster: a `dask.distributed.Client`: send the chunks to its workers (see `sweep_dask`).
        progress: one line per chunk on stderr.

    Returns:
        `SweepResult`. Failed members do not raise: their `status` says why.

    Raises:
        ValueError: an unknown key, a member scene that is invalid (the member is named), or a key that changes
            the compiled program (named).
    """
    if cluster is not None:
        return sweep_dask(
            scene,
            vary,
            cluster,
            chunk_size=chunk_size,
            zip=zip,
            output=output,
            force=force,
            progress=progress,
        )
    started = time.perf_counter()
    keys, members, shape, scenes, values, built = _prepare_checked(scene, vary, zip, output, force)
    devs = _resolve_devices(devices)
    m = len(built)
    k = _chunk(chunk_size, m, len(devs))
    chunks = [built[i : i + k] for i in range(0, m, k)]
    bar = _SweepProgress(progress, len(chunks), m)
    traces0 = _TRACES[0]
    parts, first = [], None
    for chunk in chunks:
        part = _run_chunk(chunk, devs, k)
        parts.append(part)
        first = first if first is not None else time.perf_counter() - started
        bar.update(len(chunk), int((~part["ok"]).sum()))
    result = _result(
        scene,
        keys,
        zip,
        shape,
        values,
        _grid_values(keys, vary),
        scenes,
        built,
        _assemble(parts),
        k,
        len(chunks),
        len(devs),
        "local",
        _TRACES[0] - traces0,
        started,
        first,
    )
    return _finish(result, output, force, progress)


def _chunk(chunk_size, m, n_devices):
    if chunk_size is not None and (int(chunk_size) != chunk_size or chunk_size < 1):
        raise ValueError(f"`chunk_size` must be a positive integer, got {chunk_size!r}.")
    k = m if chunk_size is None else min(int(chunk_size), m)
    return int(math.ceil(k / n_devices) * n_devices)


def _result(
    scene,
    keys,
    zip,
    shape,
    values,
    grid_values,
    scenes,
    built,
    data,
    k,
    n_chunks,
    n_devices,
    backend,
    traces,
    started,
    first,
):
    meta = ("status", "ok", "n_saved", "num_steps", "num_rejected_steps")
    states = {name: a for name, a in data.items() if name not in meta}
    return SweepResult(
        scene=scene,
        keys=keys,
        grid="zip" if zip else "outer",
        shape=shape,
        values=values,
        grid_values=grid_values,
        scenes=tuple(scenes),
        time=np.asarray(built[0][3]),
        states=states,
        status=tuple(str(s) for s in data["status"]),
        ok=np.asarray(data["ok"], bool),
        n_saved=np.asarray(data["n_saved"]),
        num_steps=np.asarray(data["num_steps"]),
        num_rejected_steps=np.asarray(data["num_rejected_steps"]),
        chunk_size=k,
        n_chunks=n_chunks,
        n_devices=n_devices,
        backend=backend,
        n_traces=traces,
        wall_time=time.perf_counter() - started,
        first_chunk_time=first or 0.0,
    )


def _finish(result: SweepResult, output, force, progress):
    if output is not None:
        result.save(output, force=force)
        result = dataclasses.replace(result, path=os.fspath(output))
    if progress:
        print(result.summary(), file=sys.stderr, flush=True)
    return result


def sweep_dask(
    scene: Scene,
    vary: Mapping,
    client,
    *,
    chunk_size: int | None = None,
    zip: bool = False,
    output=None,
    force: bool = False,
    progress: bool = True,
) -> SweepResult:
    """`sweep` with each chunk (one vmapped program) sent as a task to a `dask.distributed.Client`.

    Members are validated and checked for a common structure here; each worker rebuilds its chunk from the member
    scenes, compiles the batched program once (per worker process) and runs it on its first device, in the
    precision of this process (float64 when `jax_enable_x64` is on here). Results equal `sweep(...,
    chunk_size=chunk_size)` run in one process on the same kind of machine. Needs the `distributed` extra
    (`pip install "jaxfiber[distributed]"`).
    """
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ImportError(
            'sweep_dask needs dask.distributed: pip install "jaxfiber[distributed]" (or dask[distributed]).'
        ) from None
    started = time.perf_counter()
    keys, members, shape, scenes, values, built = _prepare_checked(scene, vary, zip, output, force)
    m = len(scenes)
    k = _chunk(chunk_size, m, 1)
    x64 = bool(jax.config.jax_enable_x64)
    givens = [dict(s.given) for s in scenes]
    futures = [client.submit(_chunk_task, givens[i : i + k], scene.source, k, x64, pure=False) for i in range(0, m, k)]
    bar = _SweepProgress(progress, len(futures), m)
    from distributed import as_completed

    parts, first = {}, None
    index = {f.key: j for j, f in enumerate(futures)}  # futures' keys are unique per submission
    for future in as_completed(futures):
        part = future.result()
        parts[index[future.key]] = part
        first = first if first is not None else time.perf_counter() - started
        bar.update(len(part["ok"]), int((~part["ok"]).sum()))
    data = _assemble([parts[j] for j in range(len(futures))])
    result = _result(
        scene,
        keys,
        zip,
        shape,
        values,
        _grid_values(keys, vary),
        scenes,
        built,
        data,
        k,
        len(futures),
        1,
        "dask",
        None,
        started,
        first,
    )
    return _finish(result, output, force, progress)


# ----------------------------------------------------------------------------------------------------------
# Command line: `jaxfiber sweep SCENE --vary KEY=V1,V2 [--vary ...] [--zip] [--chunk-size K] -o SWEEP.h5`


def parse_vary(text: str) -> tuple[str, list]:
    """`KEY=V1,V2,...` → `(key, values)`. Values: numbers, true/false, strings; vectors as `[1,0,0],[0,1,0]`;
    ranges `linspace(a,b,n)` and `geomspace(a,b,n)`."""
    import json
    import re

    if "=" not in text:
        raise ValueError(f"--vary takes KEY=V1,V2,..., got {text!r}.")
    key, _, rhs = text.partition("=")
    key, rhs = key.strip(), rhs.strip()
    if not rhs:
        raise ValueError(f"--vary {key}: no values.")
    match = re.fullmatch(r"(linspace|geomspace)\(\s*([^,]+),\s*([^,]+),\s*(\d+)\s*\)", rhs)
    if match:
        fn, a, b, n = match.groups()
        return key, list(getattr(np, fn)(float(a), float(b), int(n)))
    try:
        values = json.loads(f"[{rhs}]")
    except json.JSONDecodeError:
        values = [v.strip() for v in rhs.split(",")]
    return key, values


def add_sweep_parser(subparsers) -> None:
    """Add the `sweep` subcommand to an `argparse` subparsers object."""
    p = subparsers.add_parser("sweep", help="run many values of scene parameters as one vmapped program")
    p.add_argument("scene", help="scene TOML file or bundled scene name")
    p.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="KEY=V1,V2,...",
        help="a scene key and its values (repeat for more keys); linspace(a,b,n) / geomspace(a,b,n) "
        "ranges; vectors as [1,0,0],[0,1,0]; also fiber.initial.angle (rad, in the x-y plane)",
    )
    p.add_argument(
        "--zip",
        action="store_true",
        help="pair the i-th values of every key instead of the outer product",
    )
    p.add_argument("--chunk-size", type=int, default=None, help="members per compiled call (default: all)")
    p.add_argument("-o", "--output", default="sweep.h5", help="HDF5 output (default: sweep.h5)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines and no summary")


def run_sweep_command(args) -> int:
    """Run `jaxfiber sweep` from parsed arguments; 0 when every member succeeded, 1 when some failed."""
    from ..scene._scene import load_scene

    vary = {}
    for text in args.vary:
        key, values = parse_vary(text)
        if key in vary:
            raise ValueError(f"--vary {key} is given twice.")
        vary[key] = values
    scene = load_scene(args.scene)
    result = sweep(
        scene,
        vary,
        zip=args.zip,
        chunk_size=args.chunk_size,
        output=args.output,
        force=args.force,
        progress=not args.quiet,
    )
    return 0 if bool(result.ok.all()) else 1


__all__ = [
    "SWEEP_ALIASES",
    "SweepResult",
    "add_sweep_parser",
    "expand_vary",
    "member_scenes",
    "parse_vary",
    "run_sweep_command",
    "sweep",
    "sweep_dask",
]
