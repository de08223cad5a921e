"""The scene's world assembly: tool_stand.xml with the object spliced in, its MjModel, and the
fixtures (the stand's carrier and the table) resolved in that model.

The object comes from an object spec (planner.objects; default: the library's screwdriver),
spliced into the MJCF (object_mjcf.py), with optional extra objects fixed on the table. The
contact world is the same MJCF edited with mujoco.MjSpec (contact_world.py). World frame: X
forward, Y left, Z up, metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

from planner.objects import ObjectSpec, load_object
from sim_worker.errors import SceneError
from sim_worker.sim.contact_world import contact_spec, peg_socket_m
from sim_worker.sim.lookup import SCENE_XML, object_id
from sim_worker.sim.object_mjcf import HANDLE_SITE, object_mjcf
from sim_worker.sim.robot_body import TORSO, RobotDescription
from sim_worker.sim.textures import texture_assets
from sim_worker.sim.worlds import World, check_world

TOOL_BODY = "tool_stand"
TABLE_GEOM = "table_top"
DEFAULT_OBJECT = "screwdriver"
#: An extra object's place on the table: world (x, y) m and yaw rad.
Placement = tuple[float, float, float]


def socket_of(obj: ObjectSpec) -> tuple[float, float, float] | None:
    """The stand's socket for obj's peg (see peg_socket_m); None when obj rests on the table."""
    if obj.rests_on != "stand" or obj.stand_peg is None:
        return None
    peg = obj.part(obj.stand_peg)
    half = (peg.size_m[0], peg.size_m[1], peg.size_m[2])
    return peg_socket_m(half, peg.pos_m[2])


def scene_xml(
    world: World, obj: ObjectSpec, extras: Sequence[tuple[ObjectSpec, Placement]] = ()
) -> tuple[str, dict[str, bytes]]:
    """The scene's MJCF with `obj` (and `extras`) spliced in, and its asset files."""
    xml = resources.files("sim_worker.sim.assets").joinpath(SCENE_XML).read_text(encoding="utf-8")
    carrier = (0.6, 0.0, 0.70)  # the stand's pos in SCENE_XML
    fragments = object_mjcf(obj, world, carrier, tuple(extras))
    if obj.rests_on == "table":
        head, rest = xml.split("<!-- stand -->", 1)
        xml = head + rest.split("<!-- /stand -->", 1)[1]
    for marker, text in (
        ("<!-- object assets -->", fragments.assets_xml),
        ("<!-- carried object -->", fragments.carried_xml),
        ("<!-- top-level objects -->", fragments.top_xml),
    ):
        if marker not in xml:
            raise SceneError(f"{SCENE_XML} has no {marker} marker")
        xml = xml.replace(marker, text)
    return xml, {**texture_assets(), **fragments.files}


def load_model(
    world: str = World.IDEAL,
    obj: ObjectSpec | None = None,
    extras: Sequence[tuple[ObjectSpec, Placement]] = (),
    robot: RobotDescription = TORSO,
) -> mujoco.MjModel:
    """The scene's MjModel for `world` with the object `obj` (default: the library's
    screwdriver) and `extras` fixed on the table, with their generated textures; `robot` names
    the robot's parts the contact world edits."""
    world = check_world(world)
    obj = load_object(DEFAULT_OBJECT) if obj is None else obj
    xml, assets = scene_xml(world, obj, extras)
    try:
        if world == World.IDEAL:
            return mujoco.MjModel.from_xml_string(xml, assets=assets)
        spec = mujoco.MjSpec.from_string(xml, assets=assets)
        return contact_spec(spec, socket_of(obj), robot).compile()
    except ValueError as exc:
        raise SceneError(
            f"cannot load {SCENE_XML} with {obj.name!r} ({world} world): {exc}"
        ) from exc


def yaw_quat(yaw_rad: float) -> np.ndarray:
    """Unit quaternion (4,) w, x, y, z of a turn by yaw_rad about the world's z axis."""
    return np.array([math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)])


@dataclass(frozen=True, slots=True, eq=False)
class Fixtures:
    """The world's fixed parts in one MjModel: the object's handle site, the stand's mocap
    carrier and its nominal pose (pos (3,) m, quat (4,)), and the table top's height (m) and
    (x, y) bounds ((2,), (2,)) m."""

    handle_site_id: int
    tool_mocap_id: int
    tool_nominal_pos_m: np.ndarray
    tool_nominal_quat: np.ndarray
    table_top_z_m: float
    table_xy_bounds_m: tuple[np.ndarray, np.ndarray]

    @classmethod
    def resolve(cls, model: mujoco.MjModel) -> Fixtures:
        m = model
        tool_body = object_id(m, mujoco.mjtObj.mjOBJ_BODY, TOOL_BODY)
        table = object_id(m, mujoco.mjtObj.mjOBJ_GEOM, TABLE_GEOM)
        table_pos = m.geom_pos[table] + m.body_pos[m.geom_bodyid[table]]
        half = m.geom_size[table][:2]
        return cls(
            handle_site_id=object_id(m, mujoco.mjtObj.mjOBJ_SITE, HANDLE_SITE),
            tool_mocap_id=int(m.body_mocapid[tool_body]),
            tool_nominal_pos_m=m.body_pos[tool_body].copy(),
            tool_nominal_quat=m.body_quat[tool_body].copy(),
            table_top_z_m=float(table_pos[2] + m.geom_size[table][2]),
            table_xy_bounds_m=(table_pos[:2] - half, table_pos[:2] + half),
        )

    def place_stand(self, data: mujoco.MjData, shift_m: np.ndarray, yaw_rad: float) -> None:
        """Put the stand's carrier at its nominal place moved by shift_m (dx, dy) m and turned
        by yaw_rad about its vertical axis (the turn only when non-zero)."""
        data.mocap_pos[self.tool_mocap_id] = self.tool_nominal_pos_m + np.array(
            [shift_m[0], shift_m[1], 0.0]
        )
        if yaw_rad != 0.0:
            quat = np.empty(4)
            mujoco.mju_mulQuat(quat, yaw_quat(yaw_rad), self.tool_nominal_quat)
            data.mocap_quat[self.tool_mocap_id] = quat
