"""Fit files (`jaxfiber fit ... -o FIT.h5`), written once at the end of a fit.

Layout (n = iterations + 1 iterates, p = fitted parameters):

    loss (n,)               dimensionless loss at each iterate (initial point first)
    grad_norm (n,)          gradient norm with respect to the log-parameters (1 per unit log-parameter)
    parameters (n, p)       physical values at each iterate (attribute `names`, `units`)

Attributes: `parameter_names`, `fitted`, `initial`, `units` (JSON), `final_loss`, `final_rms`, `converged`,
`status`, `iterations`, `loss_kind`, `optimizer`, `learning_rate` (NaN = line search), `tolerance`, `adjoint`,
`wall_time` (s), `scene` (TOML of the fitted scene; empty when the fit was not given a scene), `target_source`,
`versions` (JSON), `dtype`, `created`.
"""

from __future__ import annotations

import json

import numpy as np

from ._common import create_or_refuse, decode_attrs, open_h5, stamp_provenance

_JSON_ATTRS = ("parameter_names", "fitted", "initial", "units", "versions")


def write_fit(result, path, *, force: bool = False) -> None:
    """Write a `FitResult` (history, fitted values, fitted scene as TOML) to `path`."""
    from ..dynamics._parameters import PARAMETERS

    with create_or_refuse(path, force=force) as f:
        stamp_provenance(f, str(np.asarray(result.parameter_history).dtype))
        f.create_dataset("loss", data=np.asarray(result.loss_history, float))
        f.create_dataset("grad_norm", data=np.asarray(result.grad_norm_history, float))
        ds = f.create_dataset("parameters", data=np.asarray(result.parameter_history, float))
        ds.attrs["names"] = json.dumps(list(result.parameters))
        ds.attrs["units"] = json.dumps({p: PARAMETERS[p][0] for p in result.parameters})
        f["loss"].attrs["unit"] = "1 (dimensionless, bead radius as the length unit)"
        f["grad_norm"].attrs["unit"] = "1 (per unit log-parameter)"
        f.attrs["parameter_names"] = json.dumps(list(result.parameters))
        f.attrs["fitted"] = json.dumps(result.values)
        f.attrs["initial"] = json.dumps(result.initial_values)
        f.attrs["units"] = json.dumps({p: PARAMETERS[p][0] for p in result.parameters})
        f.attrs["final_loss"] = result.final_loss
        f.attrs["final_rms"] = result.final_rms
        f.attrs["converged"] = bool(result.converged)
        f.attrs["status"] = result.status
        f.attrs["iterations"] = int(result.iterations)
        f.attrs["loss_kind"] = result.loss
        f.attrs["optimizer"] = result.optimizer
        f.attrs["learning_rate"] = float("nan") if result.learning_rate is None else float(result.learning_rate)
        f.attrs["tolerance"] = float(result.tolerance)
        f.attrs["adjoint"] = result.adjoint
        f.attrs["wall_time"] = float(result.wall_time)
        f.attrs["scene"] = result.scene.to_toml() if result.scene is not None else ""
        f.attrs["target_source"] = result.target_source or ""


def read_fit(path) -> dict:
    """Read a fit file: `{"loss", "grad_norm", "parameters", "attrs"}` (JSON attributes decoded)."""
    with open_h5(path, what="fit file") as f:
        return {
            "loss": f["loss"][:],
            "grad_norm": f["grad_norm"][:],
            "parameters": f["parameters"][:],
            "attrs": decode_attrs(f.attrs, _JSON_ATTRS),
        }
