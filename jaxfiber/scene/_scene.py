"""Scenes: a TOML file saying what to simulate → a validated, immutable `Scene` → model and state.

```toml
[fiber]
n_beads = 10
bead_radius = 1.0
youngs_modulus = 1000.0
[flow]
type = "simple_shear"
rate = 1.0
[time]
duration = 60.0
save_interval = 0.5
```

Every key, its unit and default is in `SCENE_KEYS` (`jaxfiber scene --keys`). Unknown keys and bad
values raise `ValueError` naming the key, the value and what is allowed. A `Scene` never changes;
`scene.replace(**{"flow.rate": 2.0})` returns a new, re-validated one. `to_toml()` writes the fully
resolved scene (defaults filled in), which is what output files store.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import json
import pathlib
import tomllib
import types
import warnings
from collections.abc import Mapping

from .._misc import nearest
from ._build import build as build
from ._keys import (
    RENAMED_KEYS,
    SCENE_KEYS,
    SECTIONS,
    bad_value,
    coerce,
    section_members,
    split_key,
)
from ._rules import RULES

BUNDLED_SCENES = (
    "default",
    "rigid_shear",
    "flexible_shear",
    "sedimenting",
    "helical",
    "relaxation",
    "cantilever",
    "tethered_rigid",
    "clamped_flow",
)
"""Scene files shipped in `jaxfiber/scene/scenes/`; `load_scene` accepts these names as well as paths."""

META_KEYS = ("name", "output.path")
"""Keys that describe a run rather than its physics; ignored when a run is resumed."""


def _flatten(d, section: str = "", out: dict | None = None) -> dict:
    """Nested scene dict (dotted keys allowed) → `{dotted key: raw value}`; unknown keys raise."""
    out = {} if out is None else out
    for k, v in d.items():
        if not isinstance(k, str):
            raise ValueError(f"Scene keys must be strings, got {k!r} in section [{section}].")
        full = f"{section}.{k}" if section else k
        if full in RENAMED_KEYS:
            warnings.warn(
                f"Scene key `{full}` is deprecated; it is now `{RENAMED_KEYS[full]}` (one name per elastic term: "
                "stretch, bend, twist). The old name still works for now.",
                DeprecationWarning,
                stacklevel=3,
            )
            full = RENAMED_KEYS[full]
            k = full.rpartition(".")[2] if section else full
        # walk dotted names component by component so the first unknown part is the one reported
        parts = full.split(".")
        for i in range(len(section.split(".")) if section else 0, len(parts)):
            head = ".".join(parts[: i + 1])
            if head not in SECTIONS and head not in SCENE_KEYS:
                sec = ".".join(parts[:i])
                allowed = section_members(sec)
                where = f"in section [{sec}]" if sec else "at the top level"
                raise ValueError(
                    f"Unknown scene key `{parts[i]}` {where}; allowed: {', '.join(allowed)}."
                    + nearest(parts[i], allowed)
                )
            if head in SCENE_KEYS and i < len(parts) - 1:
                raise ValueError(f"Scene key `{head}` is a value, not a section.")
        if full in SCENE_KEYS:
            if isinstance(v, Mapping):
                raise bad_value(full, v, SCENE_KEYS[full].allowed() + ", not a table")
            if full in out:
                raise ValueError(f"Scene key `{full}` is given twice.")
            out[full] = v
        else:
            if not isinstance(v, Mapping):
                raise ValueError(f"`{full}` is a section: give a table ([{full}]) of keys, got {v!r}.")
            _flatten(v, full, out)
    return out


def _resolve(given: Mapping, source: str | None) -> dict:
    """Validated, canonical values for every key (`None` = absent), after every cross-key rule (`_rules.RULES`)."""
    v = {k: coerce(k, x) for k, x in given.items() if x is not None}
    r = {k: v.get(k, spec.default) for k, spec in SCENE_KEYS.items()}
    if r["name"] is None:
        r["name"] = pathlib.Path(source).stem if source else "scene"
    for rule in RULES:
        rule(v, r)
    return r


def _toml_value(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int | float):
        return repr(x)
    if isinstance(x, str):
        return json.dumps(x, ensure_ascii=False)
    return "[" + ", ".join(_toml_value(e) for e in x) + "]"


def _plain(x):
    return [_plain(e) for e in x] if isinstance(x, tuple) else x


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """A validated scene. Immutable: change it with `replace` / `with_value`, which return new
    scenes.

    Index by dotted key: `scene["flow.rate"]` (resolved value; `None` where a key is absent).

    Attributes:
        given: the keys set explicitly (dotted key → value).
        values: every key, resolved (defaults filled in, `None` = absent).
        source: the file it came from, if any.
    """

    given: Mapping
    values: Mapping
    source: str | None = None

    @classmethod
    def _make(cls, given: Mapping, source: str | None = None) -> Scene:
        given = {k: coerce(k, x) for k, x in given.items() if x is not None}
        return cls(types.MappingProxyType(given), types.MappingProxyType(_resolve(given, source)), source)

    def __getitem__(self, key: str):
        if key not in self.values:
            raise KeyError(f"No scene key {key!r}.{nearest(key, self.values)}")
        return self.values[key]

    @property
    def name(self) -> str:
        return self.values["name"]

    def section(self, name: str) -> dict:
        """The resolved keys of one section (`"fiber"`, `"flow"`, ...) that are set."""
        return {split_key(k)[1]: x for k, x in self.values.items() if split_key(k)[0] == name and x is not None}

    def replace(self, **changes) -> Scene:
        """A new scene with some keys changed, by dotted key: `scene.replace(**{"flow.rate": 2.0})`.

        A value of `None` removes the key (back to its default / absent).
        """
        for k in changes:
            if k not in SCENE_KEYS:
                raise ValueError(f"Unknown scene key `{k}`.{nearest(k, SCENE_KEYS)}")
        return Scene._make({**self.given, **changes}, self.source)

    def with_value(self, key: str, value) -> Scene:
        """`replace` for a single key."""
        return self.replace(**{key: value})

    def to_dict(self) -> dict:
        """Nested plain dict (TOML-shaped) of the resolved scene, absent keys left out."""
        out: dict = {}
        for k, x in self.values.items():
            if x is None:
                continue
            node = out
            *heads, last = k.split(".")
            for h in heads:
                node = node.setdefault(h, {})
            node[last] = _plain(x)
        return out

    def to_toml(self) -> str:
        """The resolved scene as TOML text (every default written out), with units as comments."""
        lines = [f"# jaxfiber scene {self.name!r} (every key, unit and default: `jaxfiber scene --keys`)"]
        for section in SECTIONS:
            keys = [k for k in SCENE_KEYS if split_key(k)[0] == section and self.values[k] is not None]
            if not keys:
                continue
            if section:
                lines.append(f"\n[{section}]")
            for k in keys:
                unit = SCENE_KEYS[k].unit
                comment = f"  # {unit}" if unit != "-" else ""
                lines.append(f"{split_key(k)[1]} = {_toml_value(self.values[k])}{comment}")
        return "\n".join(lines) + "\n"

    def physics_differences(self, other: Scene) -> list[str]:
        """Keys whose resolved values differ, ignoring `META_KEYS` (name, output path)."""
        return [k for k in SCENE_KEYS if k not in META_KEYS and self.values[k] != other.values[k]]

    def __eq__(self, other):
        return isinstance(other, Scene) and dict(self.values) == dict(other.values)

    def __hash__(self):
        return hash(tuple(self.values.items()))

    def __repr__(self):
        src = f", source={self.source!r}" if self.source else ""
        return f"Scene({self.name!r}, {self['fiber.model']}, n_beads={self['fiber.n_beads']}{src})"


def scene_from_dict(d: Mapping, *, source: str | None = None) -> Scene:
    """Validate a nested (TOML-shaped) dict; dotted keys such as `{"flow.rate": 2.0}` work too."""
    if not isinstance(d, Mapping):
        raise ValueError(f"A scene must be a table of sections, got {type(d).__name__}.")
    return Scene._make(_flatten(d), source)


def scene_from_toml(text: str, *, source: str | None = None) -> Scene:
    """Parse and validate TOML scene text."""
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"not valid TOML: {e}") from None
    return scene_from_dict(d, source=source)


def _bundled(name: str):
    return importlib.resources.files("jaxfiber.scene") / "scenes" / f"{name}.toml"


def load_scene(path) -> Scene:
    """Read a scene file; a bundled scene name (`BUNDLED_SCENES`, e.g. `"rigid_shear"`) works too.

    Raises:
        FileNotFoundError: no such file (and no bundled scene of that name).
        ValueError: invalid TOML or scene, with the file name in the message.
    """
    p = pathlib.Path(path)
    if not p.exists() and str(path) in BUNDLED_SCENES:
        text, source = _bundled(str(path)).read_text(encoding="utf-8"), str(path)
    elif not p.is_file():
        raise FileNotFoundError(
            f"No scene file {str(path)!r}; bundled scenes: {', '.join(BUNDLED_SCENES)}."
            + nearest(str(path), BUNDLED_SCENES)
        )
    else:
        try:
            text, source = p.read_text(encoding="utf-8"), str(p)
        except UnicodeDecodeError as e:
            raise ValueError(
                f"{p}: not a text scene file (byte {e.start} is not UTF-8); a scene is a TOML text file."
            ) from None
    try:
        return scene_from_toml(text, source=source)
    except ValueError as e:
        raise ValueError(f"{source}: {e}") from None


def default_scene() -> Scene:
    """The default scene (`jaxfiber/scene/scenes/default.toml`): a flexible 10-bead fiber in shear."""
    return load_scene("default")
