"""Running a scene: integrate segment by segment, write each segment to HDF5, resume, report.

A run is a host loop over *output segments* (style §4.9): each segment is one `simulate` call from
the last saved state over the next `time.segment_saves` save times. Every segment has the same
number of save times (the last one is padded by repeating the final time), so the integrator
compiles once per scene structure. Resuming restarts from the last segment boundary in the file with
the same segment boundaries, so a resumed run is bitwise identical to an uninterrupted one (on the
same machine and software).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..analysis._kinematics import aspect_ratio_from_period, orbit_constant
from ..analysis._orbit_class import classify_orbit
from ..analysis._stress import continued_angle, period_summary, saved_rheology_rows
from ..dynamics._rigid import RigidFiber
from ..geometry._states import FiberState, RigidState
from ..integrate import last_finite_index, result_message, simulate
from ..io._files import TrajectoryFile, package_versions
from ..scene._build import build
from ..scene._scene import Scene, scene_from_toml

UNITS = {
    "time": "time",
    "positions": "length",
    "center": "length",
    "orientations": "1 (unit quaternion w, x, y, z; body → lab)",
    "orientation": "1 (unit quaternion w, x, y, z; body → lab)",
    "velocities": "length/time",
    "velocity": "length/time",
    "angular_velocities": "rad/time",
    "angular_velocity": "rad/time",
    "forces": "force",
    "torques": "force·length",
    "hydrodynamic_forces": "force",
    "hydrodynamic_torques": "force·length",
    "stresslets": "force·length",
    "stresslet": "force·length",
    "particle_stresslet": "force·length",
    "intrinsic_viscosity": "1 ([η] = S_xy/(η γ̇ V_p), V_p = N·4/3·π a³)",
    "n1": "1 ([N1] = (S_xx − S_yy)/(η γ̇ V_p))",
    "n2": "1 ([N2] = (S_yy − S_zz)/(η γ̇ V_p))",
    "angle": "rad (in-plane angle of x_N − x_1 from the flow axis, unwrapped)",
}


def _unit_of(name: str) -> str:
    return UNITS[name.split("/")[0]]


@eqx.filter_jit
def _diagnostics(model, ys):
    """Per-saved-state datasets (besides `time`) for a batch of states `ys` (leading axis)."""
    if isinstance(model, RigidFiber):
        x = jax.vmap(model.bead_positions)(ys)
        r = jax.vmap(model.response)(ys)
        n = x.shape[1]
        out = {
            "center": ys.center,
            "orientation": ys.orientation,
            "positions": x,
            "orientations": jnp.repeat(ys.orientation[:, None, :], n, axis=1),
            "velocity": r.velocity,
            "angular_velocity": r.angular_velocity,
            "stresslet": r.stresslet,
            "hydrodynamic_forces": r.bead_forces,
            "hydrodynamic_torques": r.bead_torques,
            "stresslets": r.bead_stresslets,
        }
        if model.body_force is not None:
            out["forces/body_force"] = jnp.broadcast_to(model.body_force.astype(x.dtype), x.shape)
            out["torques/body_force"] = jnp.zeros_like(x)
        return out
    d = jax.vmap(model.dynamics)(ys)
    out = {
        "positions": ys.positions,
        "orientations": ys.orientations,
        "velocities": d.velocities,
        "angular_velocities": d.angular_velocities,
        "hydrodynamic_forces": d.hydrodynamic_forces,
        "hydrodynamic_torques": d.hydrodynamic_torques,
        "stresslets": d.stresslets,
    }
    out.update({f"forces/{k}": v for k, v in d.forces.items()})
    out.update({f"torques/{k}": v for k, v in d.torques.items()})
    return out


def _shear_rate(model) -> float:
    return 0.0 if model.flow is None else float(model.flow.velocity_gradient[0, 1])


def _rheology_rows(model, rows: dict, previous_angle) -> dict:
    """Particle stresslet, [η], [N1], [N2] and the continued end-to-end angle of appended rows (host)."""
    out = saved_rheology_rows(
        rows["positions"],
        rows["hydrodynamic_forces"],
        rows["stresslets"],
        viscosity=model.viscosity,
        bead_radius=model.bead_radius,
        shear_rate=_shear_rate(model),
    )
    out["angle"] = continued_angle(rows["positions"], previous_angle)
    return out


def _rheology_summary(f: TrajectoryFile, shear_rate: float) -> dict | None:
    """Rotation period and whole-period averages from the file's series (None without a shear flow)."""
    if len(f) < 2 or "intrinsic_viscosity" not in f.dataset_names():
        return None
    n = len(f)
    ts = f.column("time", n)
    series = {k: f.column(k, n) for k in ("intrinsic_viscosity", "n1", "n2")}
    out = period_summary(ts, f.column("angle", n), series)
    x = f.column("positions", n)
    if np.isfinite(out["period"]):
        # Jeffery-equivalent aspect ratio from the measured period, and the orbit constant of the start
        r_e = float(aspect_ratio_from_period(out["period"] * shear_rate))
        with np.errstate(divide="ignore"):
            c = orbit_constant(np.asarray(x[0, -1] - x[0, 0]), r_e)
        out["effective_aspect_ratio"], out["orbit_constant"] = r_e, float(c)
    if f.attrs.get("model") == "flexible" and x.shape[1] > 2:
        out["orbit_class"] = classify_orbit(x, ok=bool(np.all(np.isfinite(x))))[0]
    return out


def format_rheology(r: dict | None) -> str:
    """Summary lines for a run's rheology (`RunResult.rheology`)."""
    if r is None:
        return "  rheology: none (no simple-shear component, L_xy = 0)"
    if r["n_periods"] < 1:
        orbit = f"; orbit class so far {r['orbit_class']}" if "orbit_class" in r else ""
        return (
            "  rheology: no full revolution in the run, so no period average "
            f"(series intrinsic_viscosity, n1, n2 are in the file){orbit}"
        )
    orbit = f"orbit class {r['orbit_class']}; " if "orbit_class" in r else ""
    return (
        f"  rotation period T = {r['period']:.6g} (γ̇T = {r['period'] * r['shear_rate']:.6g}, Jeffery r_e = "
        f"{r['effective_aspect_ratio']:.4g}, orbit constant C = {r['orbit_constant']:.4g}); {orbit}over "
        f"{r['n_periods']} period(s): <[η]> = {r['mean_intrinsic_viscosity']:.6g}, "
        f"<[N1]> = {r['mean_n1']:.6g}, <[N2]> = {r['mean_n2']:.6g}"
    )


def _row(tree, index):
    """State `index` of a batch of host (NumPy) states, as device arrays."""
    return jax.tree.map(lambda a: jnp.asarray(a[index]), tree)


def _first_rows(tree, k):
    """States 0…k of a host batch, the later (possibly non-finite) ones replaced by state 0.

    The batch keeps its size, so the diagnostics never recompile for a failed segment. (Host-side
    NumPy, like `_row`: eager `jax.numpy` ops would each compile once per process.)
    """

    def keep(a):
        mask = (np.arange(a.shape[0]) <= k).reshape(-1, *[1] * (a.ndim - 1))
        return jnp.asarray(np.where(mask, a, a[0]))

    return jax.tree.map(keep, tree)


def _state_at(f: TrajectoryFile, index: int, rigid: bool, dtype):
    if rigid:
        return RigidState(
            jnp.asarray(f.row("center", index), dtype),
            jnp.asarray(f.row("orientation", index), dtype),
        )
    return FiberState(
        jnp.asarray(f.row("positions", index), dtype),
        jnp.asarray(f.row("orientations", index), dtype),
    )


def _fmt_time(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:d}:{s:02d}"


class _Progress:
    """Text progress bar on stderr: % of simulated time, elapsed wall time and ETA."""

    def __init__(self, t_total: float, t_done: float, enabled: bool, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.t_total, self.t_first = t_total, t_done
        self.start = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.printed = -1  # last tenth printed: logs get a line per 10 %, terminals every update
        self.update(t_done, note="compiling and integrating the first segment…")

    def update(self, t: float, note: str = ""):
        if not self.enabled:
            return
        frac = t / self.t_total if self.t_total > 0 else 1.0
        if not self.tty:
            if int(10 * frac) == self.printed:
                return
            self.printed = int(10 * frac)
        elapsed = time.perf_counter() - self.start
        rate = (t - self.t_first) / elapsed if elapsed > 0 else 0.0
        eta = (self.t_total - t) / rate if rate > 0 else math.inf
        bar = "#" * int(round(30 * frac))
        line = (
            f"[{bar:-<30}] {100 * frac:5.1f}%  t = {t:.4g}/{self.t_total:.4g}  "
            f"elapsed {_fmt_time(elapsed)}  ETA {_fmt_time(eta)}  {note}"
        )
        self.stream.write(("\r" + line.ljust(100)) if self.tty else line.rstrip() + "\n")
        self.stream.flush()

    def close(self):
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


@dataclasses.dataclass(frozen=True)
class RunResult:
    """What a run did.

    Attributes:
        scene: the scene run. path: the output file.
        ok: `True` when the whole duration was simulated successfully.
        status: `"successful"`, `"failed: …"`, `"incomplete: …"` (stopped by `max_segments`).
        n_saved: saved states in the file. t_end: time of the last saved state.
        wall_time: seconds this call took (compilation included).
        steps, rejected_steps: solver steps, summed over all runs of this file (a resume after a
            crash counts again the steps of the segment it repeats).
        segments: output segments integrated by this call.
        rheology: `None` without shear (L_xy = 0); else `{"period", "n_periods",
            "mean_intrinsic_viscosity", "mean_n1", "mean_n2", "shear_rate"}` from the saved series
            (time, 1, 1, 1, 1/time; NaN where the run holds no full revolution), with a period also
            `"effective_aspect_ratio"` (Jeffery r_e from γ̇T = 2π(r_e + 1/r_e)) and `"orbit_constant"`
            (Jeffery C of the initial end-to-end direction; inf in the shear plane), and for flexible
            fibers `"orbit_class"` (Forgacs–Mason class of the saved shapes, `classify_orbit`).
    """

    scene: Scene
    path: str
    ok: bool
    status: str
    n_saved: int
    t_end: float
    wall_time: float
    steps: int
    rejected_steps: int
    segments: int
    rheology: dict | None = None

    def summary(self) -> str:
        s = self.scene
        src = f" ({s.source})" if s.source else ""
        flow = s["flow.type"] + (f" rate {s['flow.rate']:g}" if s["flow.rate"] is not None else "")
        return "\n".join(
            [
                f"jaxfiber: scene {s.name!r}{src}",
                f"  {s['fiber.model']} fiber, N = {s['fiber.n_beads']} beads, "
                f"hydrodynamics {s['hydrodynamics.level']}, flow {flow}, "
                f"solver {s['integrator.solver']}",
                f"  simulated t = 0 → {self.t_end:g} of {s['time.duration']:g} "
                f"({self.n_saved} saved states, {self.segments} segments this run)",
                f"  wall time {self.wall_time:.1f} s, solver steps {self.steps} ({self.rejected_steps} rejected)",
                format_rheology(self.rheology),
                f"  output {self.path}",
                f"  status {self.status}",
            ]
        )


def _check_resumable(f: TrajectoryFile, scene: Scene, path: str, dtype):
    attrs = f.attrs
    stored = scene_from_toml(attrs["scene"], source=attrs.get("scene_source") or None)
    diff = stored.physics_differences(scene)
    if diff:
        shown = "; ".join(f"{k}: file {stored[k]!r}, given {scene[k]!r}" for k in diff[:4])
        raise ValueError(
            f"Cannot resume {path!r}: its scene differs from the given one ({shown}). "
            "Run with the scene stored in the file, or start over with --force."
        )
    status = str(attrs.get("status", ""))
    if status.startswith("failed"):
        raise ValueError(f"Cannot resume {path!r}: that run {status}. Fix the scene and start over with --force.")
    if attrs.get("dtype") != jnp.dtype(dtype).name:
        raise ValueError(
            f"Cannot resume {path!r}: it was computed in {attrs.get('dtype')}, this session "
            f"computes in {jnp.dtype(dtype).name} (enable jax_enable_x64 for float64)."
        )
    return attrs


def run_scene(
    scene: Scene,
    output=None,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    max_segments: int | None = None,
) -> RunResult:
    """Simulate a scene and write its trajectory and diagnostics to HDF5, one output segment at a
    time.

    Args:
        scene: the `Scene`.
        output: HDF5 path (default: the scene's `output.path`).
        resume: continue an interrupted run in `output` (its stored scene must equal `scene`, apart
            from name and output path); the result equals an uninterrupted run.
        force: overwrite an existing `output`.
        progress: show a progress bar on stderr and print a summary on stdout.
        max_segments: stop after this many segments (status `"incomplete"`, resumable), e.g. for job
            time limits.

    Returns:
        `RunResult`. A solver failure does not raise: the run stops, the states up to the failure
            are written and `status` (in the result and the file) says why. Ctrl-C marks the file
            "interrupted" (resumable) and re-raises.

    Raises:
        FileExistsError: `output` exists and neither `force` nor `resume` is set.
        ValueError: `resume` with a different scene, a failed run, or both `resume` and `force`.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a Scene (see load_scene / default_scene), got {type(scene).__name__}.")
    if resume and force:
        raise ValueError("`resume` and `force` exclude each other: resume continues the file, force replaces it.")
    path = os.fspath(output if output is not None else scene["output.path"])
    scene = scene.with_value("output.path", path)
    started = time.perf_counter()
    problem = build(scene)
    model, y, save_times, kwargs = problem.model, problem.y0, problem.save_times, problem.options.as_kwargs()
    rigid = isinstance(model, RigidFiber)
    dtype = jax.tree_util.tree_leaves(y)[0].dtype
    per = scene["time.segment_saves"]
    last = len(save_times) - 1
    n_segments = math.ceil(last / per)
    steps = rejected = 0
    prev_wall = 0.0
    if resume:
        f = TrajectoryFile.open(path, chunk=per)
        try:
            attrs = _check_resumable(f, scene, path, dtype)
        except BaseException:
            f.close()
            raise
        steps, rejected = int(attrs.get("steps", 0)), int(attrs.get("rejected_steps", 0))
        prev_wall = float(attrs.get("wall_time", 0.0))
        n = len(f)
        if n == last + 1:  # complete already
            keep, j0 = n, n_segments
        else:  # back to the last segment boundary: the segments of an uninterrupted run
            keep = ((n - 1) // per) * per + 1 if n else 0
            j0 = (keep - 1) // per if keep else 0
        f.truncate(keep)
        if keep:
            y = _state_at(f, keep - 1, rigid, dtype)
    else:
        attrs = dict(
            scene=scene.to_toml(),
            scene_name=scene.name,
            scene_source=scene.source or "",
            versions=package_versions(),
            units={},
            dtype=jnp.dtype(dtype).name,
            model=scene["fiber.model"],
            n_beads=scene["fiber.n_beads"],
            hydrodynamics=scene["hydrodynamics.level"],
            segment_saves=per,
            status="running",
            wall_time=0.0,
            steps=0,
            accepted_steps=0,
            rejected_steps=0,
        )
        f = TrajectoryFile.create(path, attrs, chunk=per, force=force)
        j0 = 0
    bar = _Progress(float(save_times[-1]), float(save_times[min(j0 * per, last)]), progress and j0 < n_segments)
    status, done = "running", 0
    f.set_attrs(status=status)
    names = set(f.dataset_names())
    try:
        for j in range(j0, n_segments):
            if max_segments is not None and done >= max_segments:
                status = f"incomplete: stopped after {done} segments at t = {save_times[j * per]:g}; resume to continue"
                break
            lo = j * per
            ts = save_times[np.minimum(lo + np.arange(per + 1), last)]
            n_new = min(per, last - lo)
            first = 0 if j == 0 else 1  # the start of a later segment is already in the file
            try:
                sol = simulate(model, y, ts, **kwargs)
                ok, message = result_message(sol)
                steps += int(sol.num_steps)
                rejected += int(sol.num_rejected_steps)
                k = n_new if ok else min(last_finite_index(sol), n_new)
                host = jax.tree.map(np.asarray, sol.ys)  # one transfer per segment
                if k >= first:
                    ys = _first_rows(host, k)
                    rows = {name: np.asarray(a)[first : k + 1] for name, a in _diagnostics(model, ys).items()}
                    prev = f.row("angle", len(f) - 1) if len(f) and "angle" in names else None
                    rows.update(_rheology_rows(model, rows, prev))
                    names.add("angle")
                    rows["time"] = ts[first : k + 1]
                    f.append(rows, units={name: _unit_of(name) for name in rows})
                if ok:
                    y = _row(host, n_new)
            except (eqx.EquinoxRuntimeError, jax.errors.JaxRuntimeError) as e:
                ok, message = (
                    False,
                    str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__,
                )
            if not ok:
                t_saved = save_times[len(f) - 1] if len(f) else float("nan")
                status = (
                    f"failed: {message} (in the segment t = {ts[0]:g} … {ts[-1]:g}; "
                    f"states up to t = {t_saved:g} are saved)"
                )
                break
            done += 1
            bar.update(float(save_times[lo + n_new]))
        else:
            status = "successful"
    except KeyboardInterrupt:
        status = f"interrupted at t = {save_times[len(f) - 1] if len(f) else 0:g}; resume to continue"
        raise
    except Exception as e:  # a bug or an I/O error: the file says so, and the error propagates
        status = f"failed: {type(e).__name__}: {e}"
        raise
    finally:
        bar.close()
        wall = time.perf_counter() - started
        n_saved = len(f)
        try:
            rheology = _rheology_summary(f, _shear_rate(model))
        except Exception:  # a summary must never lose the file's status
            rheology = None
        if rheology is not None:
            rheology["shear_rate"] = _shear_rate(model)
            extra = ("effective_aspect_ratio", "orbit_constant", "orbit_class")
            f.set_attrs(
                rotation_period=rheology["period"],
                n_periods=rheology["n_periods"],
                **{k: rheology[k] for k in rheology if k.startswith("mean_") or k in extra},
            )
        f.set_attrs(
            status=status,
            wall_time=prev_wall + wall,
            steps=steps,
            rejected_steps=rejected,
            accepted_steps=steps - rejected,
            units={name: _unit_of(name) for name in f.dataset_names()},
        )
        f.close()
    result = RunResult(
        scene=scene,
        path=path,
        ok=status == "successful",
        status=status,
        n_saved=n_saved,
        t_end=float(save_times[n_saved - 1]) if n_saved else 0.0,
        wall_time=wall,
        steps=steps,
        rejected_steps=rejected,
        segments=done,
        rheology=rheology,
    )
    if progress:
        print(result.summary(), flush=True)
    return result
