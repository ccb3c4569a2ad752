"""A `Problem`: everything a solve needs, typed (what `jaxfiber.scene.build` returns and the applications consume)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ._simulate import Solution, simulate


@dataclasses.dataclass(frozen=True)
class IntegratorOptions:
    """How to integrate (scene section `[integrator]`).

    Attributes:
        solver: a name of `SOLVERS`.
        rtol, atol: tolerances of the adaptive step-size controller (relative; state units).
        dt0: initial (adaptive) or constant (fixed-step) step, time units; `None` lets diffrax choose.
        max_steps: the most solver steps a run may take.
        choice: why the solver was picked when the scene asked for `"auto"` (`SolverChoice.reason`), else `""`.
    """

    solver: str = "tsit5"
    rtol: float = 1e-6
    atol: float = 1e-8
    dt0: float | None = None
    max_steps: int = 100_000
    choice: str = ""

    def as_kwargs(self) -> dict:
        """The keyword arguments of `simulate`."""
        kwargs = dataclasses.asdict(self)
        del kwargs["choice"]
        return kwargs


@dataclasses.dataclass(frozen=True)
class Problem:
    """A model, its initial state, the save times and the integrator options.

    Attributes:
        model: a `FlexibleFiber` or `RigidFiber` (effects that are off are absent from it).
        y0: the initial `FiberState` / `RigidState`.
        save_times: `(n_save,)` NumPy float64 save times (time units), from the start to the end of the run.
        options: `IntegratorOptions`.
    """

    model: object
    y0: object
    save_times: np.ndarray
    options: IntegratorOptions = IntegratorOptions()

    def replace(self, **changes) -> Problem:
        """A copy with some fields replaced (e.g. another model of the same structure)."""
        return dataclasses.replace(self, **changes)

    def simulate(self, **overrides) -> Solution:
        """`simulate(model, y0, save_times, **options)`, with `overrides` of any `simulate` keyword."""
        return simulate(self.model, self.y0, self.save_times, **{**self.options.as_kwargs(), **overrides})
