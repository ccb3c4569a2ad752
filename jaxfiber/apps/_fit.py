r"""Fitting elastic parameters to observed fiber motion, by gradients through the whole diffrax solve.

A fit chooses some of the stiffnesses $k_s, k_b, k_t$ (or the moduli $E, G$, which set them through the PSM
relations $k_s = \pi a E/2$, $k_b = \pi a^3 E/8$, $k_t = \pi a^3 G/4$) so that a simulated shape measure matches a
target. Parameters are optimised in log space ($\theta = \log p$: positive, scale free). Gradients come from
`jax.value_and_grad` of the loss through `simulate` (adjoint `"recursive_checkpoint"` by default).

**Losses** (dimensionless; `a` = bead radius, the mean runs over every saved time and, for positions, every
bead and component):

| `loss` | compares | loss |
|---|---|---|
| `"positions"` | bead positions `(n_save, N, 3)` | $\langle \lvert x - \hat x\rvert^2\rangle / a^2$ per component |
| `"final_shape"` | the last saved positions `(N, 3)`, centroid removed (translation, not rotation) | same, one time |
| `"end_to_end"` | $\lvert x_N - x_1\rvert$ `(n_save,)` | $\langle (R - \hat R)^2\rangle / a^2$ |
| `"curvature"` | mean Menger curvature of the interior beads `(n_save,)` | $\langle (\kappa - \hat\kappa)^2\rangle a^2$ |

A target with independent noise of standard deviation $\sigma$ (length) per coordinate therefore ends a good
positions fit at a loss of about $(\sigma/a)^2$, not at zero: `FitResult.final_loss` reports what was reached.

**Compilation.** The model's parameters are replaced with `eqx.tree_at` (fitting selects leaves; it never
restructures the tree), so every iteration reuses one compiled program. The objective (loss and gradient with
respect to the log-stiffness of every elastic term present) is one module-level `eqx.filter_jit` program shared
by every fit of the same model structure, loss, target shape and integrator settings, whatever subset of
parameters is fitted (the map from fitted parameters to log-stiffnesses is linear and applied outside it). Adam
then updates on a tiny separate program; L-BFGS (`optax.lbfgs` with its zoom line search) is one program per
structure that holds the line search and, inside it, the objective (the rule of `optax.value_and_grad_from_state`
— reuse the value and gradient the line search stored, recompute them when they are not finite — is applied on
the host with the shared objective). `FitResult.n_traces` counts the traces of both during the fit.

Only this module imports optax.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._misc import nearest
from ..analysis._shapes import end_to_end_distance, mean_curvature
from ..dynamics import PSM_FACTORS
from ..dynamics._flexible import FlexibleFiber
from ..integrate import ADJOINTS, simulate

PARAMETERS = {
    "stretch_stiffness": ("force/length", "k_s", "fiber.stretch_stiffness"),
    "bend_stiffness": ("force·length", "k_b", "fiber.bend_stiffness"),
    "twist_stiffness": ("force·length", "k_t", "fiber.twist_stiffness"),
    "youngs_modulus": ("force/length²", "E", "fiber.youngs_modulus"),
    "shear_modulus": ("force/length²", "G", "fiber.shear_modulus"),
}
"""Fittable parameters: name → (unit, short alias, scene key)."""

ALIASES = {short: name for name, (_, short, _) in PARAMETERS.items()}
ALIASES.update({"k_s": "stretch_stiffness", "k_b": "bend_stiffness", "k_t": "twist_stiffness"})
ALIASES.update({"ks": "stretch_stiffness", "kb": "bend_stiffness", "kt": "twist_stiffness"})

LOSSES = ("positions", "final_shape", "end_to_end", "curvature")
OPTIMIZERS = ("adam", "lbfgs")

_TERMS = (
    "stretch",
    "bend",
    "twist",
)  # energy-term names of the three elastic stiffnesses, in log_k order
_TERM_OF = {"stretch_stiffness": "stretch", "bend_stiffness": "bend", "twist_stiffness": "twist"}
_EFFECT_OF = {"stretch": "effects.stretch", "bend": "effects.bend", "twist": "effects.twist"}
_STIFFNESS_KEY = {
    "stretch": "fiber.stretch_stiffness",
    "bend": "fiber.bend_stiffness",
    "twist": "fiber.twist_stiffness",
}

_N_SLOTS = 3
"""Length of the optimised vector: fitted log-parameters first, the rest held at 0 with zero gradient, so every
parameter subset of one model structure shares one compiled optimizer step."""

_TRACES = {"objective": 0, "adam": 0, "lbfgs": 0}
"""Trace counters of the module's jitted programs (tests assert one compilation per fit)."""


# ----------------------------------------------------------------------------------------------------------
# Shape measures (pure JAX; also applied to NumPy targets so target and prediction use the same formula)


def shape_measure(loss: str, positions):
    """What loss `loss` compares, from bead positions `(n_save, N, 3)`; see the module table."""
    if loss == "positions":
        return positions
    if loss == "final_shape":
        last = positions[-1]
        return last - jnp.mean(last, axis=0)
    if loss == "end_to_end":
        return end_to_end_distance(positions)
    if loss == "curvature":
        return mean_curvature(positions)
    raise ValueError(f"Unknown loss {loss!r}; choose one of {', '.join(LOSSES)}.{nearest(loss, LOSSES)}")


def _loss_scale(loss: str, bead_radius):
    """Factor that makes the mean squared residual dimensionless (bead radius as the length unit)."""
    return bead_radius**2 if loss == "curvature" else 1 / bead_radius**2


# ----------------------------------------------------------------------------------------------------------
# Parameters and targets (host side)


def canonical_parameters(params) -> tuple[str, ...]:
    """Parameter names (aliases such as `"k_b"`, `"E"` accepted; a comma-separated string too) → canonical names.

    Raises:
        ValueError: an unknown name (with a suggestion), a repeated one, or a combination that sets one stiffness
            twice (`youngs_modulus` with `stretch_stiffness` or `bend_stiffness`; `shear_modulus` with
            `twist_stiffness`).
    """
    if isinstance(params, str):
        params = [p.strip() for p in params.split(",") if p.strip()]
    names = []
    for p in params:
        if not isinstance(p, str):
            raise ValueError(f"Parameter names must be strings, got {p!r}.")
        name = ALIASES.get(p, p)
        if name not in PARAMETERS:
            allowed = list(PARAMETERS) + list(ALIASES)
            raise ValueError(
                f"Unknown fit parameter {p!r}; choose from {', '.join(PARAMETERS)} "
                f"(or k_s, k_b, k_t, E, G).{nearest(p, allowed)}"
            )
        if name in names:
            raise ValueError(f"Fit parameter {name!r} is given twice.")
        names.append(name)
    if not names:
        raise ValueError("Give at least one parameter to fit, e.g. params=('bend_stiffness',).")
    clashes = [
        ("youngs_modulus", "stretch_stiffness"),
        ("youngs_modulus", "bend_stiffness"),
        ("shear_modulus", "twist_stiffness"),
    ]
    for a, b in clashes:
        if a in names and b in names:
            raise ValueError(f"`{a}` and `{b}` both set {b.replace('_', ' ')}; fit one of them.")
    return tuple(names)


def load_target(path) -> dict:
    """Read a target from an HDF5 file written by `jaxfiber run`: `{"time": (n,), "positions": (n, N, 3)}`."""
    from ..io._files import read_output

    data = read_output(path)
    if "positions" not in data:
        raise ValueError(f"Target file {os.fspath(path)!r} has no `positions` dataset (is it a `jaxfiber run` file?).")
    return {"time": data.get("time"), "positions": data["positions"], "source": os.fspath(path)}


def _as_target_dict(target) -> dict:
    if isinstance(target, str | os.PathLike):
        return load_target(target)
    if isinstance(target, Mapping):
        return dict(target)
    return {"data": target}


def prepare_target(target, loss: str, save_times, n_beads: int) -> np.ndarray:
    """The target measure `loss` compares against, validated against the simulation's save times and beads.

    Args:
        target: an HDF5 path (`jaxfiber run` output), a dict with `"positions"` (or `"data"`, or the measure's
            name, e.g. `"end_to_end"`) and optionally `"time"`, or an array: positions `(n_save, N, 3)`, a final
            shape `(N, 3)`, or a measure series `(n_save,)`.
        loss: one of `LOSSES`.
        save_times: `(n_save,)` the simulation's save times (time).
        n_beads: N.

    Raises:
        ValueError: wrong shape, non-finite values, or save times that differ from the simulation's.
    """
    if loss not in LOSSES:
        raise ValueError(f"Unknown loss {loss!r}; choose one of {', '.join(LOSSES)}.{nearest(loss, LOSSES)}")
    d = _as_target_dict(target)
    where = f" (from {d['source']!r})" if d.get("source") else ""
    keys = [k for k in ("positions", "data", loss) if d.get(k) is not None]
    if not keys:
        raise ValueError(f"The target dict needs `positions` (or `{loss}`), got keys {sorted(d)}.")
    data = np.asarray(d[keys[0]], dtype=float)
    times = None if d.get("time") is None else np.asarray(d["time"], dtype=float)
    save_times = np.asarray(save_times, dtype=float)
    n_save = save_times.shape[0]
    bad = ~np.isfinite(data)
    if bad.any():
        first = np.unravel_index(np.argmax(bad), data.shape)
        raise ValueError(
            f"The target{where} holds {int(bad.sum())} non-finite values (first at index {tuple(map(int, first))}); "
            "a failed run stores non-finite states after the failure: fit to its finite part or rerun it."
        )
    trajectory = data.ndim == 3
    if trajectory and data.shape[1:] != (n_beads, 3):
        raise ValueError(
            f"Target positions{where} have shape {data.shape}: {data.shape[1]} beads, but the model has "
            f"{n_beads} (expected (n_save, {n_beads}, 3))."
        )
    if times is not None:
        if times.ndim != 1 or (data.ndim != 2 and times.shape[0] != data.shape[0]):
            raise ValueError(f"Target `time`{where} has shape {times.shape}, its data {data.shape}.")
        close = lambda a, b: a.shape == b.shape and np.allclose(a, b, rtol=1e-9, atol=1e-12 * max(1.0, abs(b[-1])))
        if loss == "final_shape":
            ok = times.size >= 1 and close(times[-1:], save_times[-1:])
        else:
            ok = close(times, save_times)
        if not ok:
            raise ValueError(
                f"The target's save times{where} ({_times_text(times)}) differ from the simulation's "
                f"({_times_text(save_times)}); set time.duration and time.save_interval to match the target."
            )
    if loss == "positions":
        if not trajectory:
            hint = " — a single shape: use loss='final_shape'" if data.shape == (n_beads, 3) else ""
            raise ValueError(
                f"loss='positions' needs a trajectory of shape ({n_save}, {n_beads}, 3), got {data.shape}{where}{hint}."
            )
        if data.shape[0] != n_save:
            raise ValueError(
                f"The target trajectory{where} has {data.shape[0]} saved states, the simulation saves {n_save} "
                f"({_times_text(save_times)}); set time.duration and time.save_interval to match."
            )
        return data
    if loss == "final_shape":
        if trajectory:
            data = data[-1]
        if data.shape != (n_beads, 3):
            raise ValueError(
                f"loss='final_shape' needs a shape ({n_beads}, 3) or a trajectory, got {data.shape}{where}."
            )
        return np.asarray(shape_measure("final_shape", jnp.asarray(data[None])))
    if loss == "curvature" and n_beads < 3:
        raise ValueError(f"loss='curvature' needs at least 3 beads, the model has {n_beads}.")
    if loss == "end_to_end" and n_beads < 2:
        raise ValueError("loss='end_to_end' needs at least 2 beads.")
    if trajectory:
        if data.shape[0] != n_save:
            raise ValueError(
                f"The target trajectory{where} has {data.shape[0]} saved states, the simulation saves {n_save} "
                f"({_times_text(save_times)})."
            )
        return np.asarray(shape_measure(loss, jnp.asarray(data)))
    if data.ndim != 1 or data.shape[0] != n_save:
        raise ValueError(
            f"loss={loss!r} needs a series of shape ({n_save},) (one value per save time) or a trajectory "
            f"({n_save}, {n_beads}, 3), got {data.shape}{where}."
        )
    return data


def _times_text(t) -> str:
    t = np.asarray(t)
    if t.size == 0:
        return "no times"
    step = f", every {t[1] - t[0]:g}" if t.size > 1 else ""
    return f"{t.size} times {t[0]:g} … {t[-1]:g}{step}"


# ----------------------------------------------------------------------------------------------------------
# The objective: one compiled program per (model structure, loss, target shape, integrator settings)


class _Problem(eqx.Module):
    """Everything the loss needs. Arrays are traced; the configuration is static (hashable)."""

    model: FlexibleFiber
    y0: object
    save_times: jax.Array
    target: jax.Array
    loss: str = eqx.field(static=True)
    term_indices: tuple = eqx.field(static=True)  # index in model.energies of each log_k entry
    solve_options: tuple = eqx.field(static=True)  # sorted (name, value) pairs of `simulate` options
    adjoint: str = eqx.field(static=True)

    def with_log_stiffness(self, log_k):
        """The model with each elastic term's stiffness set to exp(log_k) (leaves replaced, tree unchanged)."""
        where = lambda m: tuple(m.energies[i].stiffness for i in self.term_indices)
        values = tuple(
            jnp.exp(log_k[j]).astype(self.model.energies[i].stiffness.dtype) for j, i in enumerate(self.term_indices)
        )
        return eqx.tree_at(where, self.model, values)

    def loss_value(self, log_k):
        model = self.with_log_stiffness(log_k)
        sol = simulate(model, self.y0, self.save_times, adjoint=self.adjoint, **dict(self.solve_options))
        prediction = shape_measure(self.loss, sol.ys.positions)
        residual = prediction - self.target.astype(prediction.dtype)
        scale = _loss_scale(self.loss, model.bead_radius.astype(prediction.dtype))
        return jnp.mean(residual * residual) * scale


@eqx.filter_jit
def _objective(log_k, problem: _Problem):
    """(loss, d loss / d log_k) for the log-stiffness of every elastic term."""
    _TRACES["objective"] += 1
    return jax.value_and_grad(problem.loss_value)(log_k)


@eqx.filter_jit
def _adam_step(theta, state, grad, learning_rate):
    _TRACES["adam"] += 1
    opt = optax.adam(learning_rate)
    updates, state = opt.update(grad, state, theta)
    return optax.apply_updates(theta, updates), state


def _lbfgs(learning_rate):
    return optax.lbfgs(learning_rate=learning_rate)


@eqx.filter_jit
def _lbfgs_step(theta, state, value, grad, problem: _Problem, matrix, offset, learning_rate):
    """One L-BFGS update with optax's zoom line search; the line search evaluates the loss in the program."""
    _TRACES["lbfgs"] += 1
    opt = _lbfgs(learning_rate)
    fn = lambda th: problem.loss_value(offset + matrix @ th)
    updates, state = opt.update(grad, state, theta, value=value, grad=grad, value_fn=fn)
    return optax.apply_updates(theta, updates), state


def _strong(tree):
    """Every array leaf with a strong (not weak) dtype, so optimizer states keep one type (no retrace)."""
    return jax.tree.map(lambda a: jnp.asarray(a, dtype=a.dtype) if isinstance(a, jax.Array) else a, tree)


# ----------------------------------------------------------------------------------------------------------
# Fit driver


@dataclasses.dataclass(frozen=True)
class FitResult:
    """What a fit did.

    Attributes:
        parameters: names of the fitted parameters (canonical, e.g. `"bend_stiffness"`).
        values: fitted value of each (physical units, see `PARAMETERS`). initial_values: where it started.
        final_loss: loss at `values` (dimensionless, see the module table); with noisy data it stays near the
            noise level. final_rms: the root-mean-square residual in physical units (length, or 1/length for
            curvature).
        loss_history, grad_norm_history: `(n,)` loss and gradient norm (with respect to log-parameters) at every
            iterate, the initial point first (n = iterations + 1).
        parameter_history: `(n, n_params)` physical values at every iterate.
        converged: whether the tolerance was met (see `fit`). status: why the fit stopped, in words.
        iterations: optimizer updates taken.
        scene: the scene with the fitted values (a `Scene` fit), else `None`. model: the fitted model.
        loss, optimizer, learning_rate, tolerance, adjoint: the settings used.
        n_traces: traces of the fit's compiled programs during this call (objective + optimizer step); 0 when
            an earlier fit of the same structure compiled them.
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

    def save(self, path, *, force: bool = False):
        """Write the history, fitted values and fitted scene (TOML attribute) to HDF5 (see `_io.write_fit`)."""
        from ..io._files import write_fit

        write_fit(self, path, force=force)


class _FitProgress:
    """One text line per iteration on stderr (rewritten in place on a terminal)."""

    def __init__(self, enabled: bool, total: int, names, stream=None):
        self.enabled, self.total, self.names = enabled, total, names
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.perf_counter()
        if enabled:
            self._write("fit: compiling the loss and its gradient through the solve…")

    def _write(self, line: str):
        self.stream.write(("\r" + line.ljust(110)) if self.tty else line + "\n")
        self.stream.flush()

    def update(self, k: int, loss: float, grad_norm: float, values):
        if not self.enabled:
            return
        frac = k / self.total if self.total else 1.0
        bar = "#" * int(round(20 * frac))
        vals = " ".join(f"{PARAMETERS[n][1]}={v:.5g}" for n, v in zip(self.names, values, strict=True))
        el = time.perf_counter() - self.start
        self._write(
            f"fit [{bar:-<20}] {k:>4d}/{self.total}  loss {loss:.4e}  |grad| {grad_norm:.3e}  {vals}  ({el:.0f} s)"
        )

    def close(self, message: str):
        if self.enabled:
            if self.tty:
                self.stream.write("\n")
            self.stream.write(f"fit: {message}\n")
            self.stream.flush()


def _resolve_problem(scene_or_builder):
    """(model, y0, save_times, simulate kwargs, scene or None) from a Scene, a `build` tuple or a callable."""
    from ..scene._build import build
    from ..scene._scene import Scene

    scene = None
    obj = scene_or_builder
    if isinstance(obj, Scene):
        scene = obj
        obj = build(obj)
    elif callable(obj) and not isinstance(obj, tuple):
        obj = obj()
        if isinstance(obj, Scene):
            scene, obj = obj, build(obj)
    if not isinstance(obj, tuple) or len(obj) not in (3, 4):
        raise TypeError(
            "`scene_or_builder` must be a Scene, a (model, y0, save_times[, simulate kwargs]) tuple as `build` "
            f"returns, or a callable returning one; got {type(scene_or_builder).__name__}."
        )
    model, y0, save_times = obj[:3]
    kwargs = dict(obj[3]) if len(obj) == 4 else {}
    if not isinstance(model, FlexibleFiber):
        raise ValueError(f"Only flexible fibers have elastic parameters to fit, got a {type(model).__name__}.")
    return model, y0, np.asarray(save_times, dtype=float), kwargs, scene


def _parameter_map(names, model, scene, term_index):
    """Initial values, and the affine map log_k = offset + matrix @ theta (theta = log of fitted parameters)."""
    a = float(model.bead_radius)
    n_terms = len(term_index)
    terms = list(term_index)
    log_k0 = np.array([math.log(float(model.energies[term_index[t]].stiffness)) for t in terms])
    matrix = np.zeros((n_terms, _N_SLOTS))
    offset = log_k0.copy()
    initial = {}
    factors = {term: factor(a) for term, factor in PSM_FACTORS.items()}
    for j, name in enumerate(names):
        if name in _TERM_OF:
            t = _TERM_OF[name]
            if t not in term_index:
                raise ValueError(_missing_term(name, t, scene))
            matrix[terms.index(t), j] = 1.0
            offset[terms.index(t)] = 0.0
            initial[name] = float(model.energies[term_index[t]].stiffness)
            continue
        sets = ("stretch", "bend") if name == "youngs_modulus" else ("twist",)
        present = [t for t in sets if t in term_index]
        if not present:
            raise ValueError(_missing_term(name, sets[0], scene))
        if scene is not None and scene[PARAMETERS[name][2]] is not None and scene["fiber.youngs_modulus"] is not None:
            value = float(scene[PARAMETERS[name][2]])
        else:  # from the stiffness it sets (bending for E: the one a bending fit is about)
            t = "bend" if "bend" in present else present[0]
            value = float(model.energies[term_index[t]].stiffness) / factors[t]
        initial[name] = value
        for t in present:
            matrix[terms.index(t), j] = 1.0
            offset[terms.index(t)] = math.log(factors[t])
    return initial, matrix, offset


def _missing_term(name, term, scene):
    effect = _EFFECT_OF[term]
    if scene is not None:
        return f"`{name}` cannot be fitted: the scene has {effect} = false, so its model has no {term} term."
    return f"`{name}` cannot be fitted: the model has no {term} term (built with that stiffness None)."


def _fitted_scene(scene, values: dict, stiffness: dict):
    """The scene with the fitted values, keeping the scene's way of giving elasticity where it can."""
    a = scene["fiber.bead_radius"]
    moduli = scene["fiber.youngs_modulus"] is not None
    fits_moduli = any(n in values for n in ("youngs_modulus", "shear_modulus"))
    fits_stiff = any(n in values for n in _TERM_OF)
    changes = {}
    if moduli and not fits_stiff:
        for n in ("youngs_modulus", "shear_modulus"):
            if n in values:
                changes[PARAMETERS[n][2]] = float(values[n])
    elif fits_moduli and not fits_stiff and "youngs_modulus" in values:
        # a stiffness scene fitted by E: write it as moduli, G from k_t so the torsion is unchanged
        changes = {_STIFFNESS_KEY[t]: None for t in _TERMS}
        changes["fiber.youngs_modulus"] = float(values["youngs_modulus"])
        if "shear_modulus" in values:
            changes["fiber.shear_modulus"] = float(values["shear_modulus"])
        elif "twist" in stiffness:
            changes["fiber.shear_modulus"] = float(stiffness["twist"] / (math.pi * a**3 / 4))
    else:  # stiffness form: every stiffness of the fitted model written out
        changes = {"fiber.youngs_modulus": None, "fiber.shear_modulus": None}
        changes.update({_STIFFNESS_KEY[t]: float(k) for t, k in stiffness.items()})
    return scene.replace(**changes)


def fit(
    scene_or_builder,
    target,
    params: Sequence[str] | str = ("bend_stiffness",),
    *,
    loss: str = "positions",
    optimizer: str = "adam",
    learning_rate: float | None = None,
    max_iterations: int = 100,
    tolerance: float = 1e-6,
    adjoint: str = "recursive_checkpoint",
    progress: bool = True,
) -> FitResult:
    """Fit elastic parameters so that the simulated motion matches `target`.

    Args:
        scene_or_builder: a `Scene`, a `(model, y0, save_times[, simulate kwargs])` tuple as `build` returns, or a
            callable returning either. The parameters' initial values are the model's.
        target: what to match: an HDF5 file of `jaxfiber run` (datasets `time`, `positions`), a dict (`"positions"`
            or the measure, optional `"time"`), or an array (positions `(n_save, N, 3)`, a final shape `(N, 3)`,
            or a measure series `(n_save,)`). Its save times must be the simulation's.
        params: names from `PARAMETERS` (aliases `k_s`, `k_b`, `k_t`, `E`, `G`; or "k_b,k_t"). The moduli set the
            stiffnesses through the PSM relations (`youngs_modulus` sets $k_s$ and $k_b$).
        loss: one of `LOSSES` (module table).
        optimizer: `"adam"` (`optax.adam`, default learning rate 0.1 in log space) or `"lbfgs"` (`optax.lbfgs`
            with its zoom line search; `learning_rate` None lets the line search choose the step).
        max_iterations: most optimizer updates.
        tolerance: the fit has converged when the gradient norm with respect to the log-parameters is at most
            `tolerance`, or when an update lowered the loss by less than `tolerance` relative to it.
        adjoint: `"recursive_checkpoint"` (default), `"direct"` or `"backsolve"`; see the benchmark figures.
        progress: print one line per iteration (loss, gradient norm, values) on stderr.

    Returns:
        `FitResult`. A simulation that fails during the fit (non-finite loss) stops it with `converged=False`
        and the last good parameters.

    Raises:
        ValueError: unknown parameter / loss / optimizer / adjoint, a parameter whose term is absent, or a bad
            target (shape, non-finite values, save times).
    """
    started = time.perf_counter()
    names = canonical_parameters(params)
    if optimizer not in OPTIMIZERS:
        raise ValueError(
            f"Unknown optimizer {optimizer!r}; choose one of {', '.join(OPTIMIZERS)}.{nearest(optimizer, OPTIMIZERS)}"
        )
    if loss not in LOSSES:
        raise ValueError(f"Unknown loss {loss!r}; choose one of {', '.join(LOSSES)}.{nearest(loss, LOSSES)}")
    if adjoint not in ADJOINTS:
        raise ValueError(
            f"Unknown adjoint {adjoint!r}; choose one of {', '.join(ADJOINTS)}.{nearest(adjoint, ADJOINTS)}"
        )
    if int(max_iterations) < 0:
        raise ValueError(f"`max_iterations` must be ≥ 0, got {max_iterations}.")
    if not (tolerance >= 0 and math.isfinite(tolerance)):
        raise ValueError(f"`tolerance` must be a finite number ≥ 0, got {tolerance!r}.")
    model, y0, save_times, kwargs, scene = _resolve_problem(scene_or_builder)
    n_beads = int(y0.positions.shape[0])
    source = (
        target.get("source")
        if isinstance(target, Mapping)
        else (os.fspath(target) if isinstance(target, str | os.PathLike) else None)
    )
    target_data = prepare_target(target, loss, save_times, n_beads)

    term_index = {e.name: i for i, e in enumerate(model.energies) if e.name in _TERMS}
    term_index = {t: term_index[t] for t in _TERMS if t in term_index}
    for t, i in term_index.items():
        if model.energies[i].stiffness.shape != ():
            raise ValueError(
                f"The {t} stiffness is per bond (shape {model.energies[i].stiffness.shape}); fits need a scalar."
            )
    initial, matrix, offset = _parameter_map(names, model, scene, term_index)
    dtype = y0.positions.dtype
    problem = _Problem(
        model=model,
        y0=y0,
        save_times=jnp.asarray(save_times, dtype),
        target=jnp.asarray(target_data, dtype),
        loss=loss,
        term_indices=tuple(term_index.values()),
        solve_options=tuple(sorted(kwargs.items())),
        adjoint=adjoint,
    )
    lr = learning_rate if learning_rate is not None else (0.1 if optimizer == "adam" else None)
    p = len(names)
    theta = jnp.asarray(np.pad(np.log([initial[n] for n in names]), (0, _N_SLOTS - p)), dtype=dtype)
    matrix_j, offset_j = jnp.asarray(matrix, dtype), jnp.asarray(offset, dtype)
    traces0 = sum(_TRACES.values())
    bar = _FitProgress(progress, int(max_iterations), names)

    def evaluate(th):
        value, g_logk = _objective(offset_j + matrix_j @ th, problem)
        return value, matrix_j.T @ g_logk

    if optimizer == "adam":
        lr_arr = jnp.asarray(lr, dtype)
        state = _strong(optax.adam(lr_arr).init(theta))
    else:
        lr_arr = None if lr is None else jnp.asarray(lr, dtype)
        state = _strong(_lbfgs(lr_arr).init(theta))

    losses, gnorms, thetas = [], [], []
    value, grad = evaluate(theta)
    first_time = time.perf_counter() - started
    status, converged = "", False
    k = 0
    while True:
        v, gn = float(value), float(jnp.linalg.norm(grad))
        if not (math.isfinite(v) and math.isfinite(gn)):
            status = (
                f"the simulation failed (non-finite loss or gradient) at {_fmt_values(names, np.exp(np.asarray(theta)[:p]))}; "
                "stopped at the previous iterate (check the scene's max_steps / tolerances at those values)"
            )
            break
        losses.append(v)
        gnorms.append(gn)
        thetas.append(np.asarray(theta)[:p])
        bar.update(k, v, gn, np.exp(thetas[-1]))
        if gn <= tolerance:
            converged, status = True, f"gradient norm {gn:.3g} ≤ tolerance {tolerance:g}"
            break
        if k >= 1 and losses[-2] >= v and losses[-2] - v <= tolerance * max(abs(v), 1e-300):
            converged, status = (
                True,
                f"relative loss decrease {(losses[-2] - v) / max(v, 1e-300):.3g} ≤ tolerance {tolerance:g}",
            )
            break
        if k >= max_iterations:
            status = f"reached max_iterations = {max_iterations}"
            break
        if optimizer == "adam":
            theta, state = _adam_step(theta, state, grad, lr_arr)
            value, grad = evaluate(theta)
        else:
            theta, state = _lbfgs_step(theta, state, value, grad, problem, matrix_j, offset_j, lr_arr)
            value, grad = optax.tree.get(state, "value"), optax.tree.get(state, "grad")
            if not (bool(jnp.isfinite(value)) and bool(jnp.all(jnp.isfinite(grad)))):
                value, grad = evaluate(theta)  # value_and_grad_from_state's rule: recompute when not stored/finite
        k += 1
    if not losses:
        raise ValueError(
            f"The simulation fails at the initial parameters ({_fmt_values(names, [initial[n] for n in names])}): "
            "the loss is not finite. Check the scene runs (`jaxfiber run`) before fitting it."
        )
    theta_final = thetas[-1]
    values = {n: float(np.exp(theta_final[j])) for j, n in enumerate(names)}
    log_k = offset + matrix[:, :p] @ theta_final
    fitted_terms = matrix[:, :p].any(axis=1)  # terms no fitted parameter touches keep their exact value
    stiffness = {
        t: float(np.exp(log_k[j])) if fitted_terms[j] else float(model.energies[term_index[t]].stiffness)
        for j, t in enumerate(term_index)
    }
    fitted_model = eqx.tree_at(
        lambda m: tuple(m.energies[i].stiffness for i in term_index.values()),
        model,
        tuple(
            jnp.asarray(k, model.energies[i].stiffness.dtype)
            for k, i in zip(stiffness.values(), term_index.values(), strict=True)
        ),
    )
    fitted_scene = _fitted_scene(scene, values, stiffness) if scene is not None else None
    a = float(model.bead_radius)
    final_loss = losses[-1]
    rms = math.sqrt(final_loss) * (a if loss != "curvature" else 1 / a)
    result = FitResult(
        parameters=names,
        values=values,
        initial_values=initial,
        final_loss=final_loss,
        final_rms=rms,
        loss_history=np.asarray(losses),
        grad_norm_history=np.asarray(gnorms),
        parameter_history=np.exp(np.stack(thetas)),
        converged=converged,
        status=status,
        iterations=len(losses) - 1,
        scene=fitted_scene,
        model=fitted_model,
        loss=loss,
        optimizer=optimizer,
        learning_rate=lr,
        tolerance=float(tolerance),
        adjoint=adjoint,
        n_traces=sum(_TRACES.values()) - traces0,
        wall_time=time.perf_counter() - started,
        first_iteration_time=first_time,
        target_source=source,
    )
    bar.close(
        f"{'converged' if converged else 'stopped'}: {status}; {_fmt_values(names, values.values())}, "
        f"final loss {final_loss:.4g}"
    )
    return result


def _fmt_values(names, values) -> str:
    return ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, values, strict=True))


def trajectory_loss(
    scene_or_builder,
    target,
    log_stiffness=None,
    *,
    loss: str = "positions",
    adjoint: str = "recursive_checkpoint",
):
    """(loss, gradient) with respect to the log-stiffness of every elastic term present, in the order
    stretch, bend, twist — the fit's objective, for checks and custom optimizers.

    Args:
        log_stiffness: `(n_terms,)` log values; default: the model's.

    Returns:
        `(loss, grad, names)`: the dimensionless loss, its gradient `(n_terms,)`, and the term names.
    """
    model, y0, save_times, kwargs, _ = _resolve_problem(scene_or_builder)
    target_data = prepare_target(target, loss, save_times, y0.positions.shape[0])
    term_index = {e.name: i for i, e in enumerate(model.energies) if e.name in _TERMS}
    term_index = {t: term_index[t] for t in _TERMS if t in term_index}
    dtype = y0.positions.dtype
    problem = _Problem(
        model,
        y0,
        jnp.asarray(save_times, dtype),
        jnp.asarray(target_data, dtype),
        loss,
        tuple(term_index.values()),
        tuple(sorted(kwargs.items())),
        adjoint,
    )
    if log_stiffness is None:
        log_stiffness = [math.log(float(model.energies[i].stiffness)) for i in term_index.values()]
    value, grad = _objective(jnp.asarray(log_stiffness, dtype), problem)
    return value, grad, tuple(term_index)


# ----------------------------------------------------------------------------------------------------------
# Command line: `jaxfiber fit SCENE --target TARGET.h5 --params k_b,k_t -o FIT.h5`


def add_fit_parser(subparsers) -> None:
    """Add the `fit` subcommand to an `argparse` subparsers object."""
    p = subparsers.add_parser("fit", help="fit stiffnesses or moduli of a scene to a target trajectory")
    p.add_argument("scene", help="scene TOML file or bundled scene name (its values are the starting point)")
    p.add_argument(
        "--target",
        required=True,
        help="HDF5 file written by `jaxfiber run` (datasets time, positions)",
    )
    p.add_argument(
        "--params",
        default="bend_stiffness",
        help="comma-separated parameters: stretch_stiffness,bend_stiffness,twist_stiffness,"
        "youngs_modulus,shear_modulus or k_s,k_b,k_t,E,G (default: bend_stiffness)",
    )
    p.add_argument("--loss", default="positions", choices=LOSSES, help="what to compare (default: positions)")
    p.add_argument("--optimizer", default="adam", choices=OPTIMIZERS, help="default: adam")
    p.add_argument("--iterations", type=int, default=100, help="most optimizer updates (default: 100)")
    p.add_argument(
        "--learning-rate",
        type=float,
        default=None,
        help="adam: default 0.1 (log space); lbfgs: line search",
    )
    p.add_argument("--tolerance", type=float, default=1e-6, help="convergence tolerance (default: 1e-6)")
    p.add_argument("--adjoint", default="recursive_checkpoint", choices=tuple(ADJOINTS))
    p.add_argument("-o", "--output", default="fit.h5", help="HDF5 file for the fit history (default: fit.h5)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines and no summary")


def run_fit_command(args) -> int:
    """Run `jaxfiber fit` from parsed arguments; 0 when the fit converged, 1 when it did not."""
    from ..scene._scene import load_scene

    if os.path.exists(args.output) and not args.force:
        raise FileExistsError(f"Output file {args.output!r} already exists; pass --force to overwrite it.")
    scene = load_scene(args.scene)
    result = fit(
        scene,
        args.target,
        args.params,
        loss=args.loss,
        optimizer=args.optimizer,
        learning_rate=args.learning_rate,
        max_iterations=args.iterations,
        tolerance=args.tolerance,
        adjoint=args.adjoint,
        progress=not args.quiet,
    )
    result.save(args.output, force=True)
    if not args.quiet:
        print(result.summary())
        print(f"  output {args.output}")
    return 0 if result.converged else 1


__all__ = [
    "ALIASES",
    "FitResult",
    "LOSSES",
    "OPTIMIZERS",
    "PARAMETERS",
    "add_fit_parser",
    "canonical_parameters",
    "end_to_end_distance",
    "fit",
    "load_target",
    "mean_curvature",
    "prepare_target",
    "run_fit_command",
    "shape_measure",
    "trajectory_loss",
]
