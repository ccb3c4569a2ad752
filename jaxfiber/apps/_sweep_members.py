r"""The members of a parameter sweep: a `vary` mapping → member values → member scenes → member problems.

`vary` maps scene keys to lists of values. The members are the outer product of the lists (C order, the first key
slowest) or, with `zip=True`, the i-th values of every key. Each member's scene is the base scene with that
member's values; its `Problem` comes from `jaxfiber.scene.build`. All members must share one compiled program,
so a key that changes the model's structure (an effect, the hydrodynamics level, the number of beads, the
integrator settings) is refused with a `ValueError` that names it.

Besides scene keys, `vary` accepts the keys of `SWEEP_ALIASES`: `fiber.initial.angle` (rad), the fiber axis at
that angle from $e_x$ in the x–y (shear) plane, i.e. `fiber.initial.direction = (cos φ, sin φ, 0)`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence

import numpy as np

from .._misc import nearest
from ..integrate import Problem
from ..scene import SCENE_KEYS, Scene, build
from ._batch import batch_difference

SWEEP_ALIASES = {
    "fiber.initial.angle": "rad; the fiber axis at this angle from e_x in the x–y plane: "
    "fiber.initial.direction = (cos φ, sin φ, 0)",
}
"""Keys `vary` accepts besides scene keys, with their meaning."""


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
    """The scene changes of one varied key's value (an alias becomes the scene key it stands for)."""
    if key == "fiber.initial.angle":
        return {"fiber.initial.direction": (math.cos(value), math.sin(value), 0.0)}
    return {key: value}


def _member_changes(keys, values) -> dict:
    changes = {}
    for k, v in zip(keys, values, strict=True):
        changes.update(_changes(k, v))
    return changes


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


def grid_values(keys, vary: Mapping) -> dict:
    """Key → the listed values (canonical types), as NumPy arrays."""
    return {k: np.asarray([_canonical_value(k, v) for v in vary[k]]) for k in keys}


def member_scenes(scene: Scene, keys, members) -> list[Scene]:
    """Each member's scene (`scene` with that member's values), validated; errors name the member."""
    out = []
    for i, values in enumerate(members):
        try:
            out.append(scene.replace(**_member_changes(keys, values)))
        except ValueError as e:
            shown = ", ".join(f"{k} = {v!r}" for k, v in _zip(keys, values, strict=True))
            raise ValueError(f"Sweep member {i} ({shown}): {e}") from None
    return out


def check_compatible(scene: Scene, keys, members, problems: Sequence[Problem]) -> None:
    """Raise a `ValueError` naming the varied key that changes the compiled program, if any."""
    first = problems[0]
    for j in range(1, len(problems)):
        why = batch_difference(first, problems[j])
        if why is None:
            continue
        culprits = []
        for i, k in enumerate(keys):  # which key alone changes the structure?
            if members[j][i] == members[0][i]:
                continue
            changes = _member_changes(keys, members[0])
            changes.update(_changes(k, members[j][i]))
            try:
                alone = build(scene.replace(**changes))
            except ValueError:
                continue
            if batch_difference(first, alone) is not None:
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


def sweep_members(scene: Scene, vary: Mapping, *, zip: bool = False):
    """Expand, build and check the members of a sweep.

    Returns:
        `(keys, shape, values, scenes, problems)`: the varied keys, the grid shape, key → `(M,)` (or `(M, 3)`)
        value of every member, the member scenes and their `Problem`s (of one structure).

    Raises:
        TypeError: `scene` is not a `Scene`. ValueError: an unknown key, an invalid member (named) or a key that
            changes the compiled program (named).
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a Scene (see load_scene), got {type(scene).__name__}.")
    keys, members, shape = expand_vary(vary, zip=zip)
    scenes = member_scenes(scene, keys, members)
    values = {k: np.asarray([m[i] for m in members]) for i, k in enumerate(keys)}
    problems = _one_solver([build(s) for s in scenes])
    check_compatible(scene, keys, members, problems)
    return keys, shape, values, scenes, problems


def _one_solver(problems: list[Problem]) -> list[Problem]:
    """Members whose `"auto"` solver resolved differently all run the stiff path (one program for the sweep; the
    stiff path is accurate at every stiffness, the explicit one only affordable for the soft members)."""
    picked = {p.options.solver for p in problems if p.options.choice}
    if len(picked) < 2 or "stiff" not in picked:
        return problems
    note = "; the sweep runs every member on 'stiff' (its stiffest members need it)"
    return [
        p.replace(options=dataclasses.replace(p.options, solver="stiff", choice=p.options.choice + note))
        if p.options.choice
        else p
        for p in problems
    ]
