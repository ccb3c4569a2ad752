"""Scenes: the TOML description of a simulation, its key schema and validation, and `build(scene)`."""

from ._build import build as build
from ._keys import SCENE_KEYS as SCENE_KEYS, keys_table as keys_table
from ._scene import (
    BUNDLED_SCENES as BUNDLED_SCENES,
    Scene as Scene,
    default_scene as default_scene,
    load_scene as load_scene,
    scene_from_dict as scene_from_dict,
    scene_from_toml as scene_from_toml,
)
