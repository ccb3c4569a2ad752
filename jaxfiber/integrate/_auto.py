r"""`solver = "auto"`: explicit or stiff, from an estimate of the fiber's stiffest elastic relaxation rate.

The stiffest elastic mode of a bead chain relaxes at about (free-drain drags $\zeta_t = 6\pi\eta a$,
$\zeta_r = 8\pi\eta a^3$, bond length $b$; the highest mode of a chain of springs of constant $k$ on beads of drag
$\zeta$ relaxes at $4k/\zeta$):

$\lambda_{max} = \max\big(4k_s/\zeta_t,\; 4k_b/\zeta_r,\; 16k_b/(\zeta_t b^2),\; 4k_t/\zeta_r\big)$ (1/time),

and the flow sets the slow rate $\dot\gamma$ = the largest singular value of the velocity gradient (for a fiber in
a quiescent fluid, 1/duration of the run). Hydrodynamic interactions change $\lambda_{max}$ by an O(1) factor only.
An explicit step is stable up to $h \approx 3.3/\lambda_{max}$, so its cost grows as the ratio
$\lambda_{max}/\dot\gamma$; the stiff path (`StiffESDIRK`) costs about the same whatever the ratio. `STIFF_RATIO` is
where the two cost the same (measured in `benchmarks/bench_stiff.py`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

STIFF_RATIO = 1000.0
"""Above this ratio $\\lambda_{max}/\\dot\\gamma$ (dimensionless) `"auto"` picks the stiff path; below, `tsit5`."""


@dataclasses.dataclass(frozen=True)
class SolverChoice:
    """What `"auto"` picked and why.

    Attributes:
        solver: the registry name picked (`"tsit5"` or `"stiff"`).
        relaxation_rate: the estimated stiffest elastic relaxation rate $\\lambda_{max}$, 1/time (0 without springs).
        flow_rate: the slow rate it is compared with, 1/time.
        ratio: `relaxation_rate / flow_rate` (dimensionless).
    """

    solver: str
    relaxation_rate: float
    flow_rate: float
    ratio: float

    @property
    def reason(self) -> str:
        """One line for the run summary and the file's `solver_choice` attribute."""
        side = ">" if self.ratio > STIFF_RATIO else "≤"
        return (
            f"auto: stiffness ratio λ_max/γ̇ = {self.relaxation_rate:.3g}/{self.flow_rate:.3g} = {self.ratio:.3g} "
            f"{side} {STIFF_RATIO:g} → {self.solver}"
        )


def _stiffness(model, name):
    for term in getattr(model, "energies", ()):
        if term.name == name:
            return float(np.asarray(term.stiffness))
    return 0.0


def relaxation_rate(model) -> float:
    """$\\lambda_{max}$ (1/time) of a fiber model (module docstring); 0 for a rigid fiber or one without springs.

    Needs concrete parameter values (not traced ones): call it outside `jit`, as the scene layer does."""
    a = float(np.asarray(getattr(model, "bead_radius", 1.0)))
    eta = float(np.asarray(getattr(model, "viscosity", 1.0)))
    zeta_t, zeta_r = 6 * np.pi * eta * a, 8 * np.pi * eta * a**3
    b = 2 * a
    for term in getattr(model, "energies", ()):
        if term.name == "stretch":
            b = float(np.max(np.asarray(term.rest_length)))
    ks, kb, kt = (_stiffness(model, n) for n in ("stretch", "bend", "twist"))
    return max(4 * ks / zeta_t, 4 * kb / zeta_r, 16 * kb / (zeta_t * b**2), 4 * kt / zeta_r)


def choose_solver(model, duration: float) -> SolverChoice:
    """The solver `"auto"` stands for, for `model` run over `duration` (time units): `"stiff"` when the
    stiffness ratio exceeds `STIFF_RATIO`, else `"tsit5"` (module docstring)."""
    lam = relaxation_rate(model)
    flow = getattr(model, "flow", None)
    rate = float(np.linalg.norm(np.asarray(flow.velocity_gradient), 2)) if flow is not None else 0.0
    rate = rate if rate > 0 else 1.0 / max(float(duration), 1e-300)
    ratio = lam / rate
    return SolverChoice("stiff" if ratio > STIFF_RATIO else "tsit5", lam, rate, ratio)
