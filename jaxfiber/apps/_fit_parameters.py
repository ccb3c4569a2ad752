r"""Fitted parameters: their names, the map from them to the model's log-parameters, and back to a scene.

A fit optimises $\theta = \log p$ for its parameters $p$ (stiffnesses in force/length or force·length, moduli in
force/length², the load scale $s_F$ dimensionless). The model's log-parameters are one row per elastic term
present, its log-stiffness, then, when the model has loads on chosen beads, one row `"loads"`, $\log s_F$ (the
factor on the loads as the model holds them). Each row is affine in $\theta$: $\log k = \text{offset} + M\theta$,
with $M$ a 0/1 matrix and the offset either the row's fixed value (no fitted parameter sets it: the term's $\log k$,
or $\log 1 = 0$ for the loads) or $\log c(a)$, the PSM factor of `jaxfiber.dynamics.PSM_FACTORS`
($k = c(a)\,E$ or $c(a)\,G$; docs/physics.md §1.2). The table of parameters (units, aliases, scene keys) is
`jaxfiber.dynamics._parameters`. Host-side NumPy.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._misc import nearest
from ..dynamics import PSM_FACTORS
from ..dynamics._parameters import (
    ALIASES,
    EFFECT_KEY,
    ELASTIC_TERMS,
    LOAD_KEYS,
    LOAD_PARAMETER,
    LOAD_TERM,
    MODULUS_TERMS,
    PARAMETERS,
    STIFFNESS_KEY,
    STIFFNESS_TERM,
)

N_SLOTS = 4
"""Length of the optimised vector $\\theta$ (at most k_s, k_b, k_t and the load scale at once): fitted log-parameters
first, the rest held at 0 with zero gradient, so every parameter subset of one model structure shares one compiled
optimizer step."""

_CLASHES = (
    ("youngs_modulus", "stretch_stiffness"),
    ("youngs_modulus", "bend_stiffness"),
    ("shear_modulus", "twist_stiffness"),
)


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
                f"(or k_s, k_b, k_t, E, G, s_F).{nearest(p, allowed)}"
            )
        if name in names:
            raise ValueError(f"Fit parameter {name!r} is given twice.")
        names.append(name)
    if not names:
        raise ValueError("Give at least one parameter to fit, e.g. params=('bend_stiffness',).")
    for a, b in _CLASHES:
        if a in names and b in names:
            raise ValueError(f"`{a}` and `{b}` both set {b.replace('_', ' ')}; fit one of them.")
    return tuple(names)


def elastic_terms(model) -> dict[str, int]:
    """Elastic term name → its index in `model.energies`, for the terms present, in `ELASTIC_TERMS` order."""
    index = {e.name: i for i, e in enumerate(model.energies) if e.name in ELASTIC_TERMS}
    return {t: index[t] for t in ELASTIC_TERMS if t in index}


def model_rows(model) -> tuple[str, ...]:
    """Names of the model's log-parameters, in the order of the fit's objective: the elastic terms present (of
    `ELASTIC_TERMS`), then `"loads"` if the model has loads on chosen beads."""
    return tuple(elastic_terms(model)) + ((LOAD_TERM,) if model.loads is not None else ())


def check_scalar_stiffness(model, term_index: dict[str, int]) -> None:
    """Raise `ValueError` if an elastic term has a per-bond stiffness (fits need one scalar per term)."""
    for t, i in term_index.items():
        shape = model.energies[i].stiffness.shape
        if shape != ():
            raise ValueError(f"The {t} stiffness is per bond (shape {shape}); fits need a scalar.")


def parameter_map(names, model, scene, term_index):
    """Initial values (physical units), and the affine map from theta to the model's log-parameters
    (`model_rows`): log-stiffness of each elastic term, then the log load scale if the model has loads.

    Returns:
        `(initial, matrix, offset)`: `{name: value}`, `(n_rows, N_SLOTS)` and `(n_rows,)` NumPy arrays.

    Raises:
        ValueError: a parameter whose elastic term, or whose loads, the model lacks.
    """
    a = float(model.bead_radius)
    rows = list(model_rows(model))
    stiffness = {t: float(model.energies[i].stiffness) for t, i in term_index.items()}
    matrix = np.zeros((len(rows), N_SLOTS))
    offset = np.array([math.log(stiffness[t]) if t in stiffness else 0.0 for t in rows])
    initial = {}
    factors = {term: factor(a) for term, factor in PSM_FACTORS.items()}
    for j, name in enumerate(names):
        if name == LOAD_PARAMETER:
            if LOAD_TERM not in rows:
                raise ValueError(_missing_loads(scene))
            matrix[rows.index(LOAD_TERM), j] = 1.0
            initial[name] = 1.0  # the loads as the scene (or model) gives them
            continue
        if name in STIFFNESS_TERM:
            t = STIFFNESS_TERM[name]
            if t not in term_index:
                raise ValueError(_missing_term(name, t, scene))
            matrix[rows.index(t), j] = 1.0
            offset[rows.index(t)] = 0.0
            initial[name] = stiffness[t]
            continue
        present = [t for t in MODULUS_TERMS[name] if t in term_index]
        if not present:
            raise ValueError(_missing_term(name, MODULUS_TERMS[name][0], scene))
        initial[name] = _initial_modulus(name, scene, stiffness, present, factors)
        for t in present:
            matrix[rows.index(t), j] = 1.0
            offset[rows.index(t)] = math.log(factors[t])
    return initial, matrix, offset


def _initial_modulus(name, scene, stiffness, present, factors) -> float:
    """A modulus' starting value (force/length²): the scene's if it gives moduli, else from the stiffness it sets
    (the bending stiffness for E: the one a bending fit is about)."""
    key = PARAMETERS[name][2]
    if scene is not None and scene[key] is not None and scene["fiber.youngs_modulus"] is not None:
        return float(scene[key])
    t = "bend" if "bend" in present else present[0]
    return stiffness[t] / factors[t]


def _missing_term(name, term, scene) -> str:
    if scene is not None:
        return f"`{name}` cannot be fitted: the scene has {EFFECT_KEY[term]} = false, so its model has no {term} term."
    return f"`{name}` cannot be fitted: the model has no {term} term (built with that stiffness None)."


def _missing_loads(scene) -> str:
    where = "the scene has no [loads]" if scene is not None else "the model has no loads (`loads=None`)"
    return (
        f"`{LOAD_PARAMETER}` cannot be fitted: {where}; give loads.beads with loads.force or loads.torque "
        "(`jaxfiber.energy.bead_loads` for a model)."
    )


def fitted_values(names, theta) -> dict[str, float]:
    """`{name: exp(theta_j)}`: the physical values (see `PARAMETERS` for units) of fitted log-parameters `theta`."""
    return {n: float(np.exp(theta[j])) for j, n in enumerate(names)}


def fitted_stiffness(theta, matrix, offset, model, term_index) -> dict[str, float]:
    """Every elastic term's stiffness at fitted log-parameters `theta` `(p,)`; terms no fitted parameter touches
    keep their exact value."""
    p = len(theta)
    log_k = offset + matrix[:, :p] @ theta
    touched = matrix[:, :p].any(axis=1)
    return {
        t: float(np.exp(log_k[j])) if touched[j] else float(model.energies[term_index[t]].stiffness)
        for j, t in enumerate(term_index)
    }


def fitted_load_scale(theta, matrix, offset, model) -> float | None:
    """The load scale $s_F$ (dimensionless) at fitted log-parameters `theta` `(p,)`: 1 when it is not fitted,
    `None` when the model has no loads."""
    if model.loads is None:
        return None
    return float(np.exp(offset[-1] + matrix[-1, : len(theta)] @ theta))


def with_load_scale(model, scale):
    """The model with its loads on chosen beads multiplied by `scale` (dimensionless; `BeadLoads.scaled`); the model
    itself if it has none."""
    if model.loads is None:
        return model
    return eqx.tree_at(lambda m: m.loads, model, model.loads.scaled(scale))


def with_stiffness(model, term_index, stiffness: dict[str, float]):
    """The model with each elastic term's stiffness (force/length or force·length) replaced (`eqx.tree_at`)."""
    indices = tuple(term_index.values())
    return eqx.tree_at(
        lambda m: tuple(m.energies[i].stiffness for i in indices),
        model,
        tuple(jnp.asarray(stiffness[t], model.energies[i].stiffness.dtype) for t, i in term_index.items()),
    )


def fitted_scene(scene, values: dict, stiffness: dict, load_scale: float | None = None):
    """The scene with the fitted values, keeping the scene's way of giving elasticity where it can.

    Args:
        scene: the scene the fit started from.
        values: the fitted parameters (physical units, see `PARAMETERS`).
        stiffness: every elastic term's stiffness at them (force/length or force·length).
        load_scale: the fitted load scale (dimensionless): `loads.force` and `loads.torque` are multiplied by it;
            `None` or 1 leaves them.
    """
    changes = _elastic_changes(scene, values, stiffness)
    if load_scale is not None and LOAD_PARAMETER in values:
        for key in LOAD_KEYS:
            if scene[key] is not None:
                changes[key] = tuple(tuple(float(v) * load_scale for v in row) for row in scene[key])
    return scene.replace(**changes)


def _elastic_changes(scene, values: dict, stiffness: dict) -> dict:
    """The scene keys that carry the fitted elasticity."""
    moduli = scene["fiber.youngs_modulus"] is not None
    fits_moduli = any(n in values for n in MODULUS_TERMS)
    fits_stiff = any(n in values for n in STIFFNESS_TERM)
    if moduli and not fits_stiff:
        return {PARAMETERS[n][2]: float(values[n]) for n in MODULUS_TERMS if n in values}
    if fits_moduli and not fits_stiff and "youngs_modulus" in values:
        # a stiffness scene fitted by E: write it as moduli, G from k_t so the torsion is unchanged
        changes = {STIFFNESS_KEY[t]: None for t in ELASTIC_TERMS}
        changes["fiber.youngs_modulus"] = float(values["youngs_modulus"])
        if "shear_modulus" in values:
            changes["fiber.shear_modulus"] = float(values["shear_modulus"])
        elif "twist" in stiffness:
            twist_factor = PSM_FACTORS["twist"](scene["fiber.bead_radius"])
            changes["fiber.shear_modulus"] = float(stiffness["twist"] / twist_factor)
        return changes
    # stiffness form: every stiffness of the fitted model written out
    changes = {"fiber.youngs_modulus": None, "fiber.shear_modulus": None}
    changes.update({STIFFNESS_KEY[t]: float(k) for t, k in stiffness.items()})
    return changes
