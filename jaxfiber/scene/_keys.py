"""The scene schema: every key a scene file may hold, with its type, unit, default and meaning.

`SCENE_KEYS` is the single table behind validation (`_scene.py`), `jaxfiber scene --keys` and the
README's key table. Units are those of any consistent set (length, time, force), e.g. µm, s, pN.
"""

from __future__ import annotations

import dataclasses
import math

from .._misc import nearest
from ..integrate import SOLVERS

FLOW_TYPES = (
    "simple_shear",
    "planar_extension",
    "uniaxial_extension",
    "quiescent",
    "velocity_gradient",
)
FLOWS_WITH_RATE = ("simple_shear", "planar_extension", "uniaxial_extension")
LOAD_PROFILES = ("constant", "steps", "sine")
END_HOLDS = ("free", "tethered", "pinned", "clamped")
"""Ways an end bead can be held: free, centre held (tethered), centre and one hinge axis (pinned), centre and
orientation (clamped)."""
ELASTIC_KEYS = (
    ("effects.stretch", "fiber.stretch_stiffness"),
    ("effects.bend", "fiber.bend_stiffness"),
    ("effects.twist", "fiber.twist_stiffness"),
)
"""Each elastic effect and the stiffness that sets it when the moduli are not given."""

RENAMED_KEYS = {"effects.bending": "effects.bend", "effects.torsion": "effects.twist"}
"""Old scene keys still accepted (with a `DeprecationWarning`) → their names now: one vocabulary per elastic term
(class `Stretch`/`Bend`/`Twist`, term and dataset `stretch`/`bend`/`twist`, key `effects.<term>`,
parameter `<term>_stiffness`)."""


@dataclasses.dataclass(frozen=True)
class Key:
    """One scene key.

    Attributes:
        kind: `"bool"`, `"int"`, `"float"`, `"str"`, `"choice"`, `"vec3"` (3 numbers), `"mat3"`
            (3×3 numbers), `"ints"` (a list of integers), `"floats"` (a list of numbers) or `"vec3s"` (one 3-vector
            or a list of them).
        unit: physical unit, `"-"` when dimensionless.
        doc: one-line meaning (also printed by `jaxfiber scene --keys`).
        default: value when the key is absent; `None` means absent/off (or required, see `doc`).
        choices: allowed values of a `"choice"` key.
        minimum: lower bound of a number; `exclusive` makes it strict.
    """

    kind: str
    unit: str
    doc: str
    default: object = None
    choices: tuple = ()
    minimum: float | None = None
    exclusive: bool = False

    def allowed(self) -> str:
        """What values are allowed, in words."""
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            return "a string"
        if self.kind == "vec3":
            return "a list of 3 finite numbers"
        if self.kind == "mat3":
            return "a 3×3 list of lists of finite numbers"
        if self.kind == "ints":
            return "a non-empty list of integers"
        if self.kind == "floats":
            return "a list of finite numbers"
        if self.kind == "vec3s":
            return "a list of 3 finite numbers, or a non-empty list of such lists"
        what = "an integer" if self.kind == "int" else "a finite number"
        if self.minimum is not None:
            what += f" {'>' if self.exclusive else '≥'} {self.minimum:g}"
        return what


_POS = dict(minimum=0.0, exclusive=True)
_NONNEG = dict(minimum=0.0)

SCENE_KEYS: dict[str, Key] = {
    "name": Key("str", "-", "Scene name shown in summaries (default: the file name without .toml)."),
    # --- the fiber
    # ------------------------------------------------------------------------------------------
    "fiber.model": Key("choice", "-", "Flexible bead chain or rigid body.", "flexible", ("flexible", "rigid")),
    "fiber.n_beads": Key("int", "-", "Number of beads N.", 10, minimum=1),
    "fiber.bead_radius": Key("float", "length", "Bead radius a.", 1.0, **_POS),
    "fiber.gap": Key(
        "float",
        "length",
        "Surface gap between neighbours; bond rest length = 2a + gap.",
        0.0,
        **_NONNEG,
    ),
    "fiber.youngs_modulus": Key(
        "float",
        "force/length²",
        "Young's modulus E; with shear_modulus gives k_s, k_b, k_t (PSM). "
        "Give the moduli or the stiffnesses, not both.",
        **_POS,
    ),
    "fiber.shear_modulus": Key(
        "float", "force/length²", "Shear modulus G (default E/(2(1+ν)) = E/2.6, Poisson ratio ν = 0.3).", **_POS
    ),
    "fiber.stretch_stiffness": Key("float", "force/length", "Bond stretching stiffness k_s.", **_POS),
    "fiber.bend_stiffness": Key("float", "force·length", "Bending stiffness k_b.", **_POS),
    "fiber.twist_stiffness": Key("float", "force·length", "Twisting stiffness k_t.", **_POS),
    "fiber.rest_shape": Key("choice", "-", "Stress-free shape.", "straight", ("straight", "helix")),
    "fiber.helix_radius": Key("float", "length", "Helix radius (rest_shape = 'helix' only).", **_POS),
    "fiber.helix_pitch": Key("float", "length", "Helix pitch, rise per turn (rest_shape = 'helix' only).", **_POS),
    # --- where the fiber starts
    # -----------------------------------------------------------------------------
    "fiber.initial.center": Key("vec3", "length", "Centre (mean bead position) at t = 0.", (0.0, 0.0, 0.0)),
    "fiber.initial.direction": Key(
        "vec3",
        "-",
        "Direction the fiber axis points along (normalised; helix: its axis).",
        (1.0, 0.0, 0.0),
    ),
    "fiber.initial.rotation_angle": Key("float", "rad", "Rotation of the fiber about `direction`.", 0.0),
    "fiber.initial.bend_curvature": Key(
        "float",
        "1/length",
        "Start from a planar arc of this curvature instead of the rest shape (flexible, "
        "straight rest shape); the arc bends towards R·e_y, R the rotation taking e_x to "
        "`direction`.",
    ),
    # --- fluid and flow
    # -------------------------------------------------------------------------------------
    "fluid.viscosity": Key("float", "force·time/length²", "Viscosity η.", 1.0, **_POS),
    "flow.type": Key("choice", "-", "Imposed linear flow.", "simple_shear", FLOW_TYPES),
    "flow.rate": Key(
        "float",
        "1/time",
        "Shear or extension rate (default 1; not for quiescent / velocity_gradient). "
        "Simple shear u = rate·y·e_x; planar u = rate·(x, −y, 0); uniaxial "
        "u = rate·(x, −y/2, −z/2).",
    ),
    "flow.velocity_gradient": Key("mat3", "1/time", "L_ij = ∂u_i/∂x_j, traceless (type = 'velocity_gradient' only)."),
    "hydrodynamics.level": Key(
        "choice",
        "-",
        "Free drain (no interactions), FT (6N RPY) or FTS (11N Stokesian dynamics).",
        "fts",
        ("free_drain", "ft", "fts"),
    ),
    # --- which physical effects are on (off = absent from the compiled program)
    # -----------------------------
    "effects.stretch": Key("bool", "-", "Bond stretching (flexible).", True),
    "effects.bend": Key("bool", "-", "Bending energy (the `Bend` term, flexible).", True),
    "effects.twist": Key("bool", "-", "Twisting energy (the `Twist` term, flexible).", True),
    "effects.non_slip": Key("bool", "-", "Exact non-slip constraint between neighbours (flexible).", True),
    "effects.excluded_volume": Key("bool", "-", "Soft repulsion of non-neighbours closer than 2a (flexible).", False),
    "effects.excluded_volume_stiffness": Key(
        "float",
        "force/length",
        "Excluded-volume stiffness (required when excluded_volume is on).",
        **_POS,
    ),
    "effects.body_force": Key("vec3", "force", "Constant force on every bead, e.g. gravity (absent = off)."),
    "effects.non_slip_relaxation_rate": Key(
        "float", "1/time", "Drift correction rate of the non-slip constraint.", 1.0, **_NONNEG
    ),
    # --- loads on chosen beads and held ends (absent = none; `free` ends)
    # -----------------------------------
    "loads.beads": Key(
        "ints",
        "-",
        "Loaded beads: indices from 0 (first) or negative from the end (-1 the last); with a force or torque.",
    ),
    "loads.force": Key(
        "vec3s", "force", "Force on each loaded bead, lab frame: one [x, y, z] for all of them or one per bead."
    ),
    "loads.torque": Key(
        "vec3s", "force·length", "Torque on each loaded bead, lab frame: one [x, y, z] for all or one per bead."
    ),
    "loads.profile": Key(
        "choice",
        "-",
        "Time dependence s(t) of the loads: constant (s = 1), steps (piecewise constant) or "
        "sine (s = sin(2π·frequency·t + phase)).",
        "constant",
        LOAD_PROFILES,
    ),
    "loads.step_times": Key("floats", "time", "Switching times, increasing (profile = 'steps')."),
    "loads.step_factors": Key(
        "floats", "-", "s(t) before the first switch, then after each: one more than step_times (profile = 'steps')."
    ),
    "loads.frequency": Key("float", "1/time", "Frequency f of a sine profile (profile = 'sine').", **_POS),
    "loads.phase": Key("float", "rad", "Phase of a sine profile (default 0; profile = 'sine')."),
    "ends.first": Key("choice", "-", "How the first bead is held.", "free", END_HOLDS),
    "ends.last": Key("choice", "-", "How the last bead is held.", "free", END_HOLDS),
    "ends.first_axis": Key(
        "vec3", "-", "Hinge axis of a pinned first end, lab frame (default [0, 0, 1]; ends.first = 'pinned' only)."
    ),
    "ends.last_axis": Key(
        "vec3", "-", "Hinge axis of a pinned last end, lab frame (default [0, 0, 1]; ends.last = 'pinned' only)."
    ),
    "ends.relaxation_rate": Key("float", "1/time", "Drift correction rate of the end constraints.", 1.0, **_NONNEG),
    # --- time integration
    # -----------------------------------------------------------------------------------
    "integrator.solver": Key(
        "choice",
        "-",
        "ODE solver; `auto` picks `stiff` when the estimated elastic relaxation rate exceeds 1000× the flow rate "
        "(the run summary and the file's `solver_choice` say why), else `tsit5`.",
        "auto",
        tuple(SOLVERS),
    ),
    "integrator.rtol": Key("float", "-", "Relative tolerance (adaptive solvers).", 1e-6, **_POS),
    "integrator.atol": Key(
        "float",
        "length",
        "Absolute tolerance (adaptive solvers), on positions and on quaternions (1).",
        1e-8,
        **_POS,
    ),
    "integrator.dt0": Key(
        "float",
        "time",
        "Initial step (adaptive; default: automatic) or the constant step (fixed-step solvers: required).",
        **_POS,
    ),
    "integrator.max_steps": Key("int", "-", "Most solver steps per output segment.", 100_000, minimum=1),
    "time.duration": Key("float", "time", "Simulated time (required; a whole number of save intervals).", **_POS),
    "time.save_interval": Key("float", "time", "Time between saved states (required).", **_POS),
    "time.segment_saves": Key(
        "int",
        "-",
        "Saves per output segment: one solver call, written and flushed at once.",
        10,
        minimum=1,
    ),
    "output.path": Key("str", "-", "HDF5 output file (relative to the working directory).", "jaxfiber_out.h5"),
}

SECTIONS = (
    "",
    "fiber",
    "fiber.initial",
    "fluid",
    "flow",
    "hydrodynamics",
    "effects",
    "loads",
    "ends",
    "integrator",
    "time",
    "output",
)


def split_key(dotted: str) -> tuple[str, str]:
    """`"fiber.initial.center"` → `("fiber.initial", "center")`; top-level keys: section `""`."""
    section, _, name = dotted.rpartition(".")
    return section, name


def section_members(section: str) -> list[str]:
    """Key names and sub-section names allowed directly inside `section`."""
    names = [split_key(k)[1] for k in SCENE_KEYS if split_key(k)[0] == section]
    subs = [s.rpartition(".")[2] for s in SECTIONS if s and s.rpartition(".")[0] == section]
    return names + subs


def _fmt_value(value) -> str:
    return repr(value) if not isinstance(value, bool) else str(value).lower()


def bad_value(key: str, value, allowed: str) -> ValueError:
    """The error for a key whose value is not allowed."""
    unit = SCENE_KEYS[key].unit if key in SCENE_KEYS else "-"
    unit_txt = f" ({unit})" if unit != "-" else ""
    return ValueError(f"Scene key `{key}` = {_fmt_value(value)} is not allowed: must be {allowed}{unit_txt}.")


def _finite_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def coerce(key: str, value):
    """Check `value` against the schema of `key`; return it in canonical form (floats, tuples)."""
    spec = SCENE_KEYS[key]
    kind = spec.kind
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad_value(key, value, spec.allowed())
        return value
    if kind in ("str", "choice"):
        if not isinstance(value, str):
            raise bad_value(key, value, spec.allowed())
        if kind == "choice" and value not in spec.choices:
            raise ValueError(str(bad_value(key, value, spec.allowed())) + nearest(value, spec.choices))
        return value
    if kind == "vec3":
        if not (isinstance(value, list | tuple) and len(value) == 3 and all(_finite_number(v) for v in value)):
            raise bad_value(key, value, spec.allowed())
        return tuple(float(v) for v in value)
    if kind == "mat3":
        ok = isinstance(value, list | tuple) and len(value) == 3
        ok = ok and all(isinstance(r, list | tuple) and len(r) == 3 for r in value)
        if not (ok and all(_finite_number(v) for r in value for v in r)):
            raise bad_value(key, value, spec.allowed())
        return tuple(tuple(float(v) for v in r) for r in value)
    if kind in ("ints", "floats", "vec3s"):
        return _coerce_list(key, value, spec)
    if kind == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            raise bad_value(key, value, spec.allowed())
    elif not _finite_number(value):
        raise bad_value(key, value, spec.allowed())
    if spec.minimum is not None:
        if value < spec.minimum or (spec.exclusive and value == spec.minimum):
            raise bad_value(key, value, spec.allowed())
    return int(value) if kind == "int" else float(value)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_vec3(v) -> bool:
    return isinstance(v, list | tuple) and len(v) == 3 and all(_finite_number(x) for x in v)


def _coerce_list(key: str, value, spec: Key):
    """The list kinds: `ints` → tuple of int, `floats` → tuple of float, `vec3s` → tuple of 3-tuples (one vector
    becomes a list of one)."""
    if not isinstance(value, list | tuple):
        raise bad_value(key, value, spec.allowed())
    if spec.kind == "ints":
        if not value or not all(_is_int(v) for v in value):
            raise bad_value(key, value, spec.allowed())
        return tuple(int(v) for v in value)
    if spec.kind == "floats":
        if not all(_finite_number(v) for v in value):
            raise bad_value(key, value, spec.allowed())
        return tuple(float(v) for v in value)
    vectors = [value] if _is_vec3(value) else value
    if not vectors or not all(_is_vec3(v) for v in vectors):
        raise bad_value(key, value, spec.allowed())
    return tuple(tuple(float(x) for x in v) for v in vectors)


def keys_table(markdown: bool = False) -> str:
    """The key/unit/default table as aligned text (`jaxfiber scene --keys`) or Markdown (README)."""

    def default(spec):
        if spec.default is None:
            return "—"
        if isinstance(spec.default, tuple):
            return "[" + ", ".join(f"{v:g}" for v in spec.default) + "]"
        return _fmt_value(spec.default) if not isinstance(spec.default, float) else f"{spec.default:g}"

    rows = [(k, SCENE_KEYS[k].unit, default(SCENE_KEYS[k]), SCENE_KEYS[k].doc) for k in SCENE_KEYS]
    if markdown:
        lines = ["| key | unit | default | meaning |", "|---|---|---|---|"]
        lines += [f"| `{k}` | {u} | {d} | {doc} |" for k, u, d, doc in rows]
        return "\n".join(lines)
    wk = max(len(r[0]) for r in rows)
    wu = max(len(r[1]) for r in rows)
    wd = max(len(r[2]) for r in rows)
    head = f"{'key':<{wk}}  {'unit':<{wu}}  {'default':<{wd}}  meaning"
    return "\n".join([head, "-" * len(head)] + [f"{k:<{wk}}  {u:<{wu}}  {d:<{wd}}  {doc}" for k, u, d, doc in rows])
