"""Index lookups in the scene's MjModel: an object's id by name, or SceneError naming it."""

from __future__ import annotations

import mujoco

from sim_worker.errors import SceneError

SCENE_XML = "tool_stand.xml"


def object_id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    """The id of the `kind` object called `name` in model (SceneError when it has none)."""
    index = int(mujoco.mj_name2id(model, kind, name))
    if index < 0:
        raise SceneError(f"{SCENE_XML} has no {kind.name.removeprefix('mjOBJ_').lower()} {name!r}")
    return index
