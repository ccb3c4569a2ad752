"""What a run reports: `RunResult`, its summary text, and the rheology summary read back from the file."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..analysis import aspect_ratio_from_period, classify_orbit, orbit_constant
from ..analysis._kinematics import COARSE_ANGLE_STEP
from ..analysis._stress import period_summary
from ..io import TrajectoryFile
from ..scene import Scene


def rheology_summary(f: TrajectoryFile, shear_rate: float) -> dict | None:
    """Rotation period and whole-period averages from the file's series (None without a shear flow).

    Args:
        f: the trajectory file (its `time`, `angle`, `positions` and intrinsic series).
        shear_rate: $\\dot\\gamma$ (1/time).

    Returns:
        None without the intrinsic series (no shear, L_xy = 0); with fewer than two saved states NaN
            figures, `n_periods` 0 and `"n_saved"`; else `period_summary`'s `{"period" (time), "n_periods",
            "mean_*" (1), "max_angle_step" (rad)}`, with a period also `"effective_aspect_ratio"` and
            `"orbit_constant"` (1), for flexible fibers `"orbit_class"`, and `"shear_rate"` (1/time).
    """
    n = len(f)
    if "intrinsic_viscosity" not in f:
        return None
    if n < 2:  # a shear run that stopped before its second saved state: no series yet
        nan = float("nan")
        means = {f"mean_{k}": nan for k in ("intrinsic_viscosity", "n1", "n2")}
        return {"period": nan, "n_periods": 0, **means, "shear_rate": shear_rate, "n_saved": n}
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
    out["shear_rate"] = shear_rate
    return out


def safe_rheology_summary(f: TrajectoryFile, shear_rate: float) -> dict | None:
    """`rheology_summary`, or None if it fails: a summary must never lose the file's status."""
    try:
        return rheology_summary(f, shear_rate)
    except Exception:
        return None


def format_rheology(r: dict | None) -> str:
    """Summary lines for a run's rheology (`RunResult.rheology`)."""
    if r is None:
        return "  rheology: none (no simple-shear component, L_xy = 0)"
    if "n_saved" in r:
        return (
            f"  rheology: none yet (simple shear, but the run saved {r['n_saved']} state(s) and a period needs the "
            "series of at least two)"
        )
    if r["n_periods"] < 1:
        orbit = f"; orbit class so far {r['orbit_class']}" if "orbit_class" in r else ""
        return (
            "  rheology: no full revolution in the run, so no period average "
            f"(series intrinsic_viscosity, n1, n2 are in the file){orbit}"
        )
    orbit = f"orbit class {r['orbit_class']}; " if "orbit_class" in r else ""
    text = (
        f"  rotation period T = {r['period']:.6g} (γ̇T = {r['period'] * r['shear_rate']:.6g}, Jeffery r_e = "
        f"{r['effective_aspect_ratio']:.4g}, orbit constant C = {r['orbit_constant']:.4g}); {orbit}over "
        f"{r['n_periods']} period(s): <[η]> = {r['mean_intrinsic_viscosity']:.6g}, "
        f"<[N1]> = {r['mean_n1']:.6g}, <[N2]> = {r['mean_n2']:.6g}"
    )
    step = r.get("max_angle_step", float("nan"))
    if step > COARSE_ANGLE_STEP:
        saves = max(2, math.ceil(step / COARSE_ANGLE_STEP))
        text += (
            f"\n  warning: the saves sample the flip coarsely (the angle turns up to {step:.2g} rad between saves, "
            f"> {COARSE_ANGLE_STEP} rad), so the averages can be off by more than 1e-4 (by tens of per cent at "
            f"2 rad); save at least {saves}× as often (time.save_interval) for averages to ~1e-4"
        )
    return text


@dataclasses.dataclass(frozen=True)
class RunResult:
    """What a run did.

    Attributes:
        scene: the scene run. path: the output file.
        ok: `True` when the whole duration was simulated successfully.
        status: `"successful"`, `"failed: …"`, `"incomplete: …"` (stopped by `max_segments`).
        n_saved: saved states in the file. t_end: time of the last saved state (time).
        wall_time: seconds this call took (compilation included).
        steps, rejected_steps: solver steps, summed over all runs of this file (a resume after a
            crash counts again the steps of the segment it repeats).
        segments: output segments integrated by this call.
        rheology: `None` without shear (L_xy = 0); else `{"period", "n_periods",
            "mean_intrinsic_viscosity", "mean_n1", "mean_n2", "shear_rate"}` from the saved series
            (time, 1, 1, 1, 1/time; NaN where the run holds no full revolution), with a period also
            `"effective_aspect_ratio"` (Jeffery r_e from γ̇T = 2π(r_e + 1/r_e)) and `"orbit_constant"`
            (Jeffery C of the initial end-to-end direction; inf in the shear plane), and for flexible
            fibers `"orbit_class"` (Forgacs–Mason class of the saved shapes, `classify_orbit`), and
            `"max_angle_step"` (rad, the largest angle change between saves; the summary warns above 0.5, where
            the flip is sampled too coarsely for the averages to be good to 1e-4).
        solver: the solver run (what `"auto"` stood for); solver_choice: why `"auto"` picked it (the estimated
            stiffness ratio), `""` when the scene named the solver.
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
    solver: str = ""
    solver_choice: str = ""

    def summary(self) -> str:
        s = self.scene
        src = f" ({s.source})" if s.source else ""
        flow = s["flow.type"] + (f" rate {s['flow.rate']:g}" if s["flow.rate"] is not None else "")
        return "\n".join(
            [
                f"jaxfiber: scene {s.name!r}{src}",
                f"  {s['fiber.model']} fiber, N = {s['fiber.n_beads']} beads, "
                f"hydrodynamics {s['hydrodynamics.level']}, flow {flow}, "
                f"solver {self.solver or s['integrator.solver']}"
                + (f" ({self.solver_choice})" if self.solver_choice else ""),
                f"  simulated t = 0 → {self.t_end:g} of {s['time.duration']:g} "
                f"({self.n_saved} saved states, {self.segments} segments this run)",
                f"  wall time {self.wall_time:.1f} s, solver steps {self.steps} ({self.rejected_steps} rejected)",
                format_rheology(self.rheology),
                f"  output {self.path}",
                f"  status {self.status}",
            ]
        )
