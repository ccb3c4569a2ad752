"""Tiny scenes shared by the scene, I/O and CLI tests (N ≤ 3, free drain: quick to compile)."""

import copy
import math

TINY = {
    "name": "tiny",
    "fiber": {
        "n_beads": 3,
        "bead_radius": 1.0,
        "youngs_modulus": 100.0,
        "initial": {"direction": [math.cos(0.3), math.sin(0.3), 0.0]},
    },
    "flow": {"type": "simple_shear", "rate": 1.0},
    "hydrodynamics": {"level": "free_drain"},
    "time": {
        "duration": 2.0,
        "save_interval": 0.25,
        "segment_saves": 3,
    },  # 8 intervals: segments 3 + 3 + 2
}

TINY_RIGID = {
    "name": "tiny_rigid",
    "fiber": {
        "model": "rigid",
        "n_beads": 3,
        "initial": {"direction": [math.cos(0.3), math.sin(0.3), 0.0]},
    },
    "flow": {"type": "simple_shear"},
    "hydrodynamics": {"level": "free_drain"},
    "effects": {"body_force": [0.0, -1.0, 0.0]},
    "time": {"duration": 1.0, "save_interval": 0.25, "segment_saves": 3},
}


def tiny(**changes):
    """A deep copy of `TINY` with nested changes, e.g. `tiny(integrator={"max_steps": 3})`."""
    d = copy.deepcopy(TINY)
    for section, values in changes.items():
        d.setdefault(section, {}).update(values)
    return d


def toml_of(d) -> str:
    """Minimal TOML writer for the test dicts (top-level scalars, sections, nested sections)."""
    import json

    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list | tuple):
            return "[" + ", ".join(val(e) for e in v) + "]"
        return repr(v)

    lines = [f"{k} = {val(v)}" for k, v in d.items() if not isinstance(v, dict)]

    def table(name, t):
        lines.append(f"[{name}]")
        lines.extend(f"{k} = {val(v)}" for k, v in t.items() if not isinstance(v, dict))
        for k, v in t.items():
            if isinstance(v, dict):
                table(f"{name}.{k}", v)

    for k, v in d.items():
        if isinstance(v, dict):
            table(k, v)
    return "\n".join(lines) + "\n"
