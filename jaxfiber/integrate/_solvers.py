"""The solver and adjoint registries: names a scene or a caller may use, each an object that says what it is.

`simulate` takes a registered name or any diffrax solver / adjoint instance. The scene layer reads the registry (which
names exist, which need a fixed step `dt0`) and never re-parses solver classes itself.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import diffrax as dfx
import optimistix as optx

from .._misc import nearest
from ..hydro import LoopBatchedLU
from ._esdirk import StiffESDIRK
from ._rosenbrock import RosenbrockW


@dataclasses.dataclass(frozen=True)
class SolverEntry:
    """One registered solver.

    Attributes:
        name: the registry name (scene key `integrator.solver`).
        solver_class: the diffrax solver class (`None` for `"auto"`, which stands for another entry).
        adaptive: `True` for an adaptive step (PID controller at rtol/atol); `False` for a constant step `dt0`.
        doc: one line for `jaxfiber scene --keys` and the docs.
    """

    name: str
    solver_class: type | None
    adaptive: bool
    doc: str

    @property
    def implicit(self) -> bool:
        return self.solver_class is not None and issubclass(self.solver_class, dfx.AbstractImplicitSolver)

    def make(self, rtol: float, atol: float) -> dfx.AbstractSolver:
        """The diffrax solver instance.

        Implicit solvers use a full Newton iteration (Jacobian refreshed each iteration) at the step-size
        controller's tolerances: on stiff fibers diffrax's default chord iteration kept failing and halved the step
        (measured: 1639 steps, 882 rejected, vs 35 steps, 5 rejected, for k_s a²/k_b = 1e4 over 2 time units). Its
        linear solves are `hydro._linalg.LoopBatchedLU` (LU that loops over a vmapped batch on CPU), so a vmap over
        implicit runs (a sweep) cannot hang jaxlib's thread pool.
        """
        if self.solver_class is None:
            raise ValueError(
                "solver 'auto' stands for another solver: resolve it with `choose_solver(model, duration)`."
            )
        if self.solver_class is StiffESDIRK:
            return StiffESDIRK(jacobian=model_stiff_jacobian, rtol=rtol, atol=atol)
        if self.solver_class is RosenbrockW:
            return RosenbrockW(jacobian=model_stiff_jacobian)
        if self.implicit:
            return self.solver_class(root_finder=optx.Newton(rtol=rtol, atol=atol, linear_solver=LoopBatchedLU()))
        return self.solver_class()


def model_stiff_jacobian(t, y, model):
    """The stiff Jacobian of a fiber model, `model.stiff_jacobian(t, y)` (the `args` of the solve is the model): the
    matrix of the stiff path's Newton iteration and of the Rosenbrock-W step."""
    return model.stiff_jacobian(t, y)


def _entries(*entries: SolverEntry) -> dict[str, SolverEntry]:
    return {e.name: e for e in entries}


SOLVERS: dict[str, SolverEntry] = _entries(
    SolverEntry(
        "auto",
        None,
        True,
        "the scene default: stiff when the estimated elastic relaxation rate exceeds 1000× the flow rate, else tsit5",
    ),
    SolverEntry(
        "stiff",
        StiffESDIRK,
        True,
        "ESDIRK 5(4) with Newton on the refreshed elastic Jacobian, adaptive: stiff fibers at flat cost",
    ),
    SolverEntry("tsit5", dfx.Tsit5, True, "explicit Runge-Kutta 5(4), adaptive"),
    SolverEntry("dopri5", dfx.Dopri5, True, "explicit Dormand-Prince 5(4), adaptive"),
    SolverEntry("dopri8", dfx.Dopri8, True, "explicit Dormand-Prince 8(7), adaptive"),
    SolverEntry(
        "rosw",
        RosenbrockW,
        True,
        "linearly implicit Rosenbrock-W (ROS34PW2) on the elastic Jacobian, adaptive (steps grow ~1.6×/decade of E*)",
    ),
    SolverEntry("kvaerno3", dfx.Kvaerno3, True, "implicit ESDIRK 3(2) for stiff fibers, adaptive"),
    SolverEntry("kvaerno5", dfx.Kvaerno5, True, "implicit ESDIRK 5(4) for stiff fibers, adaptive"),
    SolverEntry("euler", dfx.Euler, False, "explicit Euler, constant step dt0"),
    SolverEntry("heun", dfx.Heun, False, "explicit Heun, constant step dt0"),
    SolverEntry("midpoint", dfx.Midpoint, False, "explicit midpoint, constant step dt0"),
    SolverEntry("tsit5_fixed", dfx.Tsit5, False, "Tsit5 at a constant step dt0"),
)
"""Registered solvers by name: `auto` (the scene default: `stiff` or `tsit5`, `_auto.choose_solver`), the stiff path
`stiff` (`StiffESDIRK`), explicit adaptive (tsit5, dopri5, dopri8), linearly implicit `rosw`, implicit with diffrax's
dense Newton (kvaerno3, kvaerno5), fixed step (euler, heun, midpoint, tsit5_fixed)."""

ADJOINTS: dict[str, Callable[[], dfx.AbstractAdjoint]] = {
    "recursive_checkpoint": dfx.RecursiveCheckpointAdjoint,
    "direct": dfx.DirectAdjoint,
    "backsolve": dfx.BacksolveAdjoint,
}
"""How gradients flow through a solve, by name: `recursive_checkpoint` (default), `direct`, `backsolve`."""


def solver_entry(name: str) -> SolverEntry:
    """The registry entry of `name`, or a `ValueError` that lists the names (and the closest one)."""
    if name not in SOLVERS:
        raise ValueError(f"Unknown solver {name!r}; choose one of {', '.join(SOLVERS)}.{nearest(name, SOLVERS)}")
    return SOLVERS[name]


def as_adjoint(adjoint) -> dfx.AbstractAdjoint:
    """A diffrax adjoint from a name of `ADJOINTS` or an `AbstractAdjoint` instance."""
    if isinstance(adjoint, dfx.AbstractAdjoint):
        return adjoint
    if adjoint not in ADJOINTS:
        raise ValueError(
            f"Unknown adjoint {adjoint!r}; choose one of {', '.join(ADJOINTS)}.{nearest(str(adjoint), ADJOINTS)}"
        )
    return ADJOINTS[adjoint]()
