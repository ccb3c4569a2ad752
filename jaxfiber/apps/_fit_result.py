"""What a fit returns: `FitResult`, its text summary and its HDF5 file (`jaxfiber.io.write_fit`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..dynamics._parameters import PARAMETERS
from ..io import write_fit


@dataclasses.dataclass(frozen=True)
class FitResult:
    """What a fit did.

    Attributes:
        parameters: names of the fitted parameters (canonical, e.g. `"bend_stiffness"`).
        values: fitted value of each (physical units: force/length, force·length or force/length², see
            `PARAMETERS`). initial_values: where it started (same units).
        final_loss: loss at `values` (dimensionless, see the table of `jaxfiber.apps.fit`); with noisy data it stays
            near the noise level. final_rms: the root-mean-square residual in physical units (length, or 1/length
            for curvature).
        loss_history, grad_norm_history: `(n,)` loss (dimensionless) and gradient norm (with respect to the
            log-parameters, dimensionless) at every iterate, the initial point first (n = iterations + 1).
        parameter_history: `(n, n_params)` physical values at every iterate (units of `values`).
        converged: whether the tolerance was met (see `fit`). status: why the fit stopped, in words.
        iterations: optimizer updates taken.
        scene: the scene with the fitted values (a `Scene` fit), else `None`. model: the fitted model.
        loss, optimizer, learning_rate, tolerance, adjoint: the settings used (learning rate per unit log-parameter).
        n_traces: traces of the fit's compiled programs during this call (objective + optimizer step, counted by
            `eqx.debug.get_num_traces`); 0 when an earlier fit of the same structure compiled them.
        wall_time: seconds (compilation included). first_iteration_time: seconds of the first iterate (mostly
            compilation).
        target_source: the target's file, if it came from one.
    """

    parameters: tuple
    values: dict
    initial_values: dict
    final_loss: float
    final_rms: float
    loss_history: np.ndarray
    grad_norm_history: np.ndarray
    parameter_history: np.ndarray
    converged: bool
    status: str
    iterations: int
    scene: object
    model: object
    loss: str
    optimizer: str
    learning_rate: float | None
    tolerance: float
    adjoint: str
    n_traces: int
    wall_time: float
    first_iteration_time: float
    target_source: str | None = None

    def summary(self) -> str:
        """A few lines: settings, outcome, fitted values with their units, final loss, wall time (seconds)."""
        vals = ", ".join(
            f"{p} = {self.values[p]:.6g} (from {self.initial_values[p]:.6g}) {PARAMETERS[p][0]}"
            for p in self.parameters
        )
        return "\n".join(
            [
                f"jaxfiber fit: {self.optimizer}, loss {self.loss!r}, {self.iterations} iterations, "
                f"{'converged' if self.converged else 'not converged'} ({self.status})",
                f"  {vals}",
                f"  final loss {self.final_loss:.6g} (rms residual {self.final_rms:.4g}), "
                f"|grad| {self.grad_norm_history[-1]:.3g}",
                f"  wall time {self.wall_time:.1f} s (first iterate {self.first_iteration_time:.1f} s)",
            ]
        )

    def save(self, path, *, force: bool = False) -> None:
        """Write the history, fitted values and fitted scene (TOML attribute) to HDF5 (`jaxfiber.io.write_fit`).

        Raises:
            FileExistsError: `path` exists and `force` is false.
        """
        write_fit(self, path, force=force)
