"""Cross-key rules of a scene, one small function each.

Each rule takes the keys the scene gives (`given`, dotted key → coerced value) and the resolved values being built
(`values`, every key; defaults filled in, `None` = absent), raises `ValueError` naming the keys that conflict and
what would be valid, and may complete `values` (a default that depends on other keys). `RULES` runs them in order.
"""

from __future__ import annotations

import math

import numpy as np

from ..dynamics import shear_modulus
from ..integrate import SOLVERS
from ._build import rest_body_positions
from ._keys import ELASTIC_KEYS, FLOWS_WITH_RATE, SCENE_KEYS, bad_value

MODULI = ("fiber.youngs_modulus", "fiber.shear_modulus")
STIFFNESSES = tuple(k for _, k in ELASTIC_KEYS)


def conflict(message: str) -> ValueError:
    return ValueError(f"Inconsistent scene: {message}.")


def _flexible(values) -> bool:
    return values["fiber.model"] == "flexible"


def _bond(values) -> float:
    """Bond rest length 2a + gap (length)."""
    return 2 * values["fiber.bead_radius"] + values["fiber.gap"]


def rigid_has_no_elasticity(given, values):
    """Moduli, stiffnesses, an initial bend and excluded volume are for flexible fibers only."""
    if _flexible(values):
        return
    for k in (*MODULI, *STIFFNESSES, "fiber.initial.bend_curvature", "effects.excluded_volume_stiffness"):
        if k in given:
            raise conflict(f"`{k}` is for fiber.model = 'flexible' only, but the model is 'rigid'")
    if values["effects.excluded_volume"]:
        raise conflict("effects.excluded_volume is for fiber.model = 'flexible' only")


def moduli_or_stiffnesses(given, values):
    """Either the moduli (E, optionally G; G defaults to E/(2(1+ν))) or the stiffnesses, not both."""
    if not _flexible(values):
        return
    moduli = [k for k in MODULI if k in given]
    stiff = [k for k in STIFFNESSES if k in given]
    if moduli and stiff:
        raise conflict(
            f"both `{moduli[0]}` and `{stiff[0]}` are given; give either the moduli "
            "(youngs_modulus, shear_modulus) or the stiffnesses (stretch_stiffness, "
            "bend_stiffness, twist_stiffness)"
        )
    if "fiber.shear_modulus" in given and "fiber.youngs_modulus" not in given:
        raise conflict("`fiber.shear_modulus` is given without `fiber.youngs_modulus`")
    if moduli and values["fiber.shear_modulus"] is None:
        values["fiber.shear_modulus"] = shear_modulus(values["fiber.youngs_modulus"])


def elastic_effects_have_stiffness(given, values):
    """Without moduli, each elastic effect that is on needs its stiffness, and one that is off takes none."""
    if not _flexible(values) or any(k in given for k in MODULI):
        return
    for effect, key in ELASTIC_KEYS:
        if values[effect] and key not in given and values["fiber.n_beads"] > 1:
            raise conflict(
                f"{effect} is on, so the scene needs fiber.youngs_modulus (and optionally "
                f"fiber.shear_modulus) or `{key}`; or set {effect} = false"
            )
        if not values[effect] and key in given:
            raise conflict(f"`{key}` is given but {effect} = false")


def excluded_volume_has_stiffness(given, values):
    """Excluded volume on needs its stiffness; off takes none."""
    if not _flexible(values):
        return
    on = values["effects.excluded_volume"]
    if on and "effects.excluded_volume_stiffness" not in given:
        raise conflict("effects.excluded_volume = true needs `effects.excluded_volume_stiffness`")
    if not on and "effects.excluded_volume_stiffness" in given:
        raise conflict("`effects.excluded_volume_stiffness` is given but effects.excluded_volume = false")


def helix_rest_shape(given, values):
    """A helix needs its radius and pitch, wide enough to hold beads 2a + gap apart; a straight one takes neither."""
    helix_keys = [k for k in ("fiber.helix_radius", "fiber.helix_pitch") if k in given]
    if values["fiber.rest_shape"] != "helix":
        if helix_keys:
            raise conflict(f"`{helix_keys[0]}` is given but fiber.rest_shape = 'straight' (use 'helix')")
        return
    for k in ("fiber.helix_radius", "fiber.helix_pitch"):
        if k not in given:
            raise conflict(f"fiber.rest_shape = 'helix' needs `{k}`")
    radius, pitch, bond = values["fiber.helix_radius"], values["fiber.helix_pitch"], _bond(values)
    reach = math.hypot(2 * radius, pitch / 2)  # the longest chord half a turn can span
    if values["fiber.n_beads"] > 1 and reach <= bond:
        raise conflict(
            f"a helix of radius {radius:g} and pitch {pitch:g} cannot hold beads {bond:g} "
            "apart (2a + gap): "
            f"need √((2·helix_radius)² + (helix_pitch/2)²) > {bond:g}"
        )


def placement_direction(given, values):
    """The initial direction is a non-zero vector, stored normalised (resolving twice changes nothing)."""
    d = np.asarray(values["fiber.initial.direction"])
    if np.linalg.norm(d) == 0:
        raise bad_value("fiber.initial.direction", list(values["fiber.initial.direction"]), "a non-zero vector")
    if abs(np.linalg.norm(d) - 1) > 1e-14:
        values["fiber.initial.direction"] = tuple(float(x) for x in d / np.linalg.norm(d))


def arc_curvature(given, values):
    """An initial arc needs a straight rest shape and a curvature at which the beads fit on it."""
    kappa = values["fiber.initial.bend_curvature"]
    if kappa is None or kappa == 0:
        return
    if values["fiber.rest_shape"] != "straight":
        raise conflict("`fiber.initial.bend_curvature` needs fiber.rest_shape = 'straight'")
    n, bond = values["fiber.n_beads"], _bond(values)
    if abs(kappa) * bond / 2 >= 1 or n * 2 * math.asin(abs(kappa) * bond / 2) > 2 * math.pi + 1e-12:
        limit = 2 * math.sin(math.pi / n) / bond
        raise bad_value(
            "fiber.initial.bend_curvature",
            kappa,
            f"|curvature| ≤ {limit:.6g} so that {n} beads {bond:g} apart fit on the arc without overlapping",
        )


def helix_beads_do_not_overlap(given, values):
    """Non-neighbouring beads of a helical rest shape stay at least 2a apart."""
    n = values["fiber.n_beads"]
    if values["fiber.rest_shape"] != "helix" or n <= 2:
        return
    x = rest_body_positions(values)
    dist = np.linalg.norm(x[:, None] - x[None], axis=-1)[np.abs(np.subtract.outer(range(n), range(n))) >= 2]
    if dist.min() < 2 * values["fiber.bead_radius"] * (1 - 1e-9):
        raise conflict(
            f"beads of the helix (radius {values['fiber.helix_radius']:g}, pitch "
            f"{values['fiber.helix_pitch']:g}) overlap: closest non-neighbours are "
            f"{dist.min():.4g} apart, less than 2a; raise the pitch"
        )


def flow_rate_or_gradient(given, values):
    """Flows with a rate take `flow.rate` (default 1/time); `velocity_gradient` takes a traceless 3×3 matrix."""
    kind = values["flow.type"]
    if kind in FLOWS_WITH_RATE:
        values["flow.rate"] = 1.0 if values["flow.rate"] is None else values["flow.rate"]
        if "flow.velocity_gradient" in given:
            raise conflict(f"`flow.velocity_gradient` is given but flow.type = {kind!r} (use 'velocity_gradient')")
        return
    if "flow.rate" in given:
        raise conflict(f"`flow.rate` is given but flow.type = {kind!r} takes no rate")
    if kind != "velocity_gradient":
        if "flow.velocity_gradient" in given:
            raise conflict("`flow.velocity_gradient` is given but flow.type = 'quiescent'")
        return
    if "flow.velocity_gradient" not in given:
        raise conflict("flow.type = 'velocity_gradient' needs `flow.velocity_gradient` (3×3, 1/time)")
    L = np.asarray(values["flow.velocity_gradient"])
    if abs(np.trace(L)) > 1e-10 * max(np.abs(L).max(), 1e-300):
        raise bad_value(
            "flow.velocity_gradient",
            [list(row) for row in values["flow.velocity_gradient"]],
            f"traceless (incompressible flow), but the trace is {np.trace(L):.6g}",
        )


def loads_have_beads_and_values(given, values):
    """Loaded beads need a force or a torque (and these need beads); indices lie in the chain, each once; a list of
    vectors has one per loaded bead."""
    beads = values["loads.beads"]
    present = [k for k in ("loads.force", "loads.torque") if values[k] is not None]
    if beads is None:
        if present:
            raise conflict(f"`{present[0]}` is given without `loads.beads` (the loaded bead indices)")
        return
    if not present:
        raise conflict("`loads.beads` is given without `loads.force` (force) or `loads.torque` (force·length)")
    n = values["fiber.n_beads"]
    for b in beads:
        if not -n <= b < n:
            raise bad_value("loads.beads", list(beads), f"bead indices from {-n} to {n - 1} ({n} beads)")
    if len({b % n for b in beads}) != len(beads):
        raise bad_value("loads.beads", list(beads), "each bead once (a negative index counts from the end)")
    for k in present:
        if len(values[k]) not in (1, len(beads)):
            raise bad_value(
                k, [list(v) for v in values[k]], f"one vector for all loaded beads or one per bead ({len(beads)})"
            )


def load_profile_keys(given, values):
    """A `steps` profile needs increasing `step_times` and one more `step_factors`; `sine` needs `frequency` (phase
    default 0); each profile's keys only with it, and a time-dependent profile only with loads."""
    profile = values["loads.profile"]
    own = {"steps": ("loads.step_times", "loads.step_factors"), "sine": ("loads.frequency", "loads.phase")}
    for other, keys in own.items():
        for k in keys:
            if other != profile and k in given:
                raise conflict(f"`{k}` is given but loads.profile = {profile!r} (use {other!r})")
    if profile != "constant" and values["loads.beads"] is None:
        raise conflict(f"loads.profile = {profile!r} is given without `loads.beads`")
    if profile == "sine":
        if values["loads.frequency"] is None:
            raise conflict("loads.profile = 'sine' needs `loads.frequency` (1/time)")
        values["loads.phase"] = 0.0 if values["loads.phase"] is None else values["loads.phase"]
    if profile == "steps":
        times, factors = values["loads.step_times"], values["loads.step_factors"]
        for k in own["steps"]:
            if values[k] is None:
                raise conflict(f"loads.profile = 'steps' needs `{k}`")
        if not times or any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise bad_value("loads.step_times", list(times), "a non-empty list of strictly increasing times")
        if len(factors) != len(times) + 1:
            raise bad_value(
                "loads.step_factors", list(factors), f"{len(times) + 1} factors (one more than loads.step_times)"
            )


def ends_fit_the_model(given, values):
    """Flexible fibers hold ends in any way (two held ends need 3 beads, one needs 2); a rigid fiber takes one
    tethered end, its pivot. A hinge axis is for a pinned end (default e_z), non-zero, stored normalised."""
    holds = {end: values[f"ends.{end}"] for end in ("first", "last")}
    held = [end for end, hold in holds.items() if hold != "free"]
    n = values["fiber.n_beads"]
    if not _flexible(values):
        if any(holds[end] != "tethered" for end in held) or len(held) > 1:
            raise conflict(
                f"a rigid fiber takes one tethered end (its pivot), got ends.first = {holds['first']!r}, "
                f"ends.last = {holds['last']!r}"
            )
    elif held and n < (3 if len(held) == 2 else 2):
        raise conflict(f"holding {' and '.join(held)} end(s) needs fiber.n_beads ≥ {3 if len(held) == 2 else 2}")
    for end, hold in holds.items():
        key = f"ends.{end}_axis"
        if hold != "pinned":
            if key in given:
                raise conflict(f"`{key}` is given but ends.{end} = {hold!r} (a hinge axis is for 'pinned')")
            continue
        axis = np.asarray(values[key] if values[key] is not None else (0.0, 0.0, 1.0), float)
        if np.linalg.norm(axis) == 0:
            raise bad_value(key, list(axis), "a non-zero vector")
        if abs(np.linalg.norm(axis) - 1) > 1e-14:
            axis = axis / np.linalg.norm(axis)
        values[key] = tuple(float(x) for x in axis)


def fixed_step_needs_dt0(given, values):
    """A fixed-step solver needs its constant step `integrator.dt0`."""
    solver = values["integrator.solver"]
    if not SOLVERS[solver].adaptive and values["integrator.dt0"] is None:
        raise conflict(f"integrator.solver = {solver!r} is a fixed-step solver and needs `integrator.dt0` (time)")


def save_times(given, values):
    """The duration and save interval are given, and the interval divides the duration."""
    for k in ("time.duration", "time.save_interval"):
        if values[k] is None:
            raise ValueError(f"Scene key `{k}` is required ({SCENE_KEYS[k].unit}).")
    duration, interval = values["time.duration"], values["time.save_interval"]
    if interval > duration:
        raise bad_value("time.save_interval", interval, f"≤ time.duration = {duration:g}")
    ratio = duration / interval
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise bad_value("time.save_interval", interval, f"a whole fraction of time.duration = {duration:g}")


def fixed_steps_fit_max_steps(given, values):
    """A segment of fixed steps fits in `integrator.max_steps`."""
    if SOLVERS[values["integrator.solver"]].adaptive:
        return
    per_segment = values["time.segment_saves"] * values["time.save_interval"] / values["integrator.dt0"]
    if per_segment > values["integrator.max_steps"]:
        raise conflict(
            f"{per_segment:.0f} fixed steps of dt0 = {values['integrator.dt0']:g} per segment "
            "exceed "
            f"integrator.max_steps = {values['integrator.max_steps']}"
        )


RULES = (
    rigid_has_no_elasticity,
    moduli_or_stiffnesses,
    elastic_effects_have_stiffness,
    excluded_volume_has_stiffness,
    helix_rest_shape,
    placement_direction,
    arc_curvature,
    helix_beads_do_not_overlap,
    flow_rate_or_gradient,
    loads_have_beads_and_values,
    load_profile_keys,
    ends_fit_the_model,
    fixed_step_needs_dt0,
    save_times,
    fixed_steps_fit_max_steps,
)
"""The rules in the order they are checked (the first that fails is reported)."""
