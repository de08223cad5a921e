"""MJCF of an object spec (planner.objects.ObjectSpec) for the scene's two worlds.

The object is written as MJCF text spliced into tool_stand.xml, so it takes the scene file's
defaults exactly as a hand-written body would. The ideal world gets the visible parts only, in a
body fixed to the stand's mocap carrier; the contact world gets every part in a free top-level
body: colliding parts with the tool's collision bits, friction and mass, visual-only parts with
no mass and no contacts, hidden parts (visible: false) in a group the camera does not draw.
Textures and meshes travel as MJCF assets named "<object>-<name>.<ext>".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import cv2
import numpy as np

from planner.objects import ObjectSpec
from planner.objects.png import PngRefused, check_header
from planner.objects.spec import PartSpec
from sim_worker.errors import SceneError
from sim_worker.sim.contact_world import (
    CONTACT_SOLIMP,
    CONTACT_SOLREF,
    HIDDEN_GROUP,
    ROLLING_FRICTION_M,
    TOOL_CONAFFINITY,
    TOOL_CONDIM,
    TOOL_CONTYPE,
    TORSIONAL_FRICTION_M,
    WORLD_CONAFFINITY,
    WORLD_CONTYPE,
)
from sim_worker.sim.textures import blob_texture, png_bytes
from sim_worker.sim.worlds import World

#: The stand's post top, in the stand's (mocap carrier's) frame: an object on the stand has its
#: origin there; one on the table at the carrier's origin, on the table top.
STAND_TOP_Z_M = 0.10
TOOL_JOINT = "tool_free"
TOOL_TIP_SITE = "tool_tip"
HANDLE_SITE = "handle"


@dataclass(frozen=True, slots=True)
class ObjectMjcf:
    """MJCF fragments of the scene's objects: <asset> children, <worldbody> children inside
    the stand's carrier body (`carried`) and at the top level (`top`), and the asset files."""

    assets_xml: str
    carried_xml: str
    top_xml: str
    files: dict[str, bytes]


def _num(x: float) -> str:
    return repr(float(x))


def _nums(xs: list[float] | tuple[float, ...] | np.ndarray) -> str:
    return " ".join(_num(x) for x in xs)


def _asset_name(obj: ObjectSpec, name: str) -> str:
    return f"{obj.name}-{name}"


def _texture_png(obj: ObjectSpec, name: str) -> bytes:
    texture = obj.textures[name]
    if texture.image is not None:
        data = texture.image.data
        try:  # the spec checked it; a decoder never sees an unchecked header (a bomb)
            check_header(data)
        except PngRefused as exc:
            raise SceneError(f"object {obj.name!r}: textures.{name}.image: {exc}") from None
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            raise SceneError(f"object {obj.name!r}: textures.{name}.image is not a readable PNG")
        return data
    assert texture.seed is not None and texture.base_rgb is not None  # the spec checks it
    rgb = (int(texture.base_rgb[0]), int(texture.base_rgb[1]), int(texture.base_rgb[2]))
    return png_bytes(blob_texture(texture.seed, rgb))


def _assets(obj: ObjectSpec, files: dict[str, bytes]) -> list[str]:
    lines = []
    for name, texture in obj.textures.items():
        asset = _asset_name(obj, name)
        files[f"{asset}.png"] = _texture_png(obj, name)
        lines.append(f'<texture name="{asset}" type="cube" file="{asset}.png"/>')
        lines.append(
            f'<material name="{asset}" texture="{asset}" specular="{_num(texture.specular)}"/>'
        )
    for part in obj.parts:
        if part.mesh is not None:
            asset = _asset_name(obj, part.name)
            file = f"{asset}.{part.mesh.suffix}"
            files[file] = part.mesh.data
            lines.append(f'<mesh name="{asset}" file="{file}" scale="{_nums(part.mesh_scale)}"/>')
    return lines


def _uniform_density(obj: ObjectSpec, volumes: dict[str, float]) -> float:
    """The density of the colliding parts that give none: they share what the others leave."""
    colliding = [p for p in obj.parts if p.collides]
    dense = sum(p.density_kg_m3 * volumes[p.name] for p in colliding if p.density_kg_m3)
    rest = sum(volumes[p.name] for p in colliding if p.density_kg_m3 is None)
    if rest <= 0.0:
        return 0.0
    left = obj.mass_kg - dense
    if left <= 0.0:
        raise SceneError(
            f"object {obj.name!r}: mass_kg {obj.mass_kg} is less than the parts with a "
            f"density_kg_m3 already weigh ({dense:.4g} kg)"
        )
    return left / rest


def _geom(
    obj: ObjectSpec,
    part: PartSpec,
    world: World,
    name: str,
    density: float,
    bits: tuple[int, int],
) -> str:
    attrs = [f"name={quoteattr(name)}", f'type="{part.type}"']
    if part.type == "mesh":
        attrs.append(f'mesh="{_asset_name(obj, part.name)}"')
    else:
        attrs.append(f'size="{_nums(part.size_m)}"')
    if part.fromto_m is not None:
        attrs.append(f'fromto="{_nums(part.fromto_m)}"')
    else:
        if any(part.pos_m):
            attrs.append(f'pos="{_nums(part.pos_m)}"')
        if list(part.quat) != [1.0, 0.0, 0.0, 0.0]:
            attrs.append(f'quat="{_nums(part.quat)}"')
    if part.texture is not None:
        attrs.append(f'material="{_asset_name(obj, part.texture)}"')
    elif part.rgba is not None:
        attrs.append(f'rgba="{_nums(part.rgba)}"')
    if not part.visible:
        attrs.append(f'group="{HIDDEN_GROUP}" rgba="0 0 0 0"')
    if world == World.CONTACT:
        if part.collides:
            friction = part.friction if part.friction is not None else obj.friction
            attrs.append(
                f'contype="{bits[0]}" conaffinity="{bits[1]}" condim="{TOOL_CONDIM}" '
                f'friction="{_num(friction)} {_num(TORSIONAL_FRICTION_M)} '
                f'{_num(ROLLING_FRICTION_M)}" solref="{_nums(CONTACT_SOLREF)}" '
                f'solimp="{_nums(CONTACT_SOLIMP)}"'
            )
            own = part.density_kg_m3 if part.density_kg_m3 is not None else density
            attrs.append(f'density="{_num(own)}"')
        else:  # drawn only: its mass and contacts are the colliding parts'
            attrs.append('density="0"')
    return "<geom " + " ".join(attrs) + "/>"


def _part_volumes(obj: ObjectSpec) -> dict[str, float]:
    volumes = {}
    for part in obj.parts:
        volume = part.volume_m3()
        if volume is None:  # a mesh: its volume from MuJoCo's own mesh processing
            volume = mesh_volume_m3(obj, part)
        volumes[part.name] = volume
    return volumes


def mesh_volume_m3(obj: ObjectSpec, part: PartSpec) -> float:
    """The volume of a mesh part as MuJoCo computes it (scaled), m³."""
    import mujoco

    assert part.mesh is not None
    file = f"m.{part.mesh.suffix}"
    xml = (
        f'<mujoco><asset><mesh name="m" file="{file}" scale="{_nums(part.mesh_scale)}"/></asset>'
        '<worldbody><body><freejoint/><geom type="mesh" mesh="m" density="1"/></body>'
        "</worldbody></mujoco>"
    )
    try:
        model = mujoco.MjModel.from_xml_string(xml, assets={file: part.mesh.data})
    except ValueError as exc:
        raise SceneError(f"object {obj.name!r}: parts.{part.name}.mesh: {exc}") from exc
    return float(model.body_mass[1])


def _body(obj: ObjectSpec, world: World, name_geoms: bool, bits: tuple[int, int]) -> list[str]:
    volumes = _part_volumes(obj) if world == World.CONTACT else {}
    density = _uniform_density(obj, volumes) if world == World.CONTACT else 0.0
    lines = []
    for part in obj.parts:
        if world == World.IDEAL and not part.visible:
            continue
        name = part.name if name_geoms else f"{obj.name}/{part.name}"
        lines.append(_geom(obj, part, world, name, density, bits))
    return lines


def _peg_bottom_z_m(obj: ObjectSpec) -> float:
    peg = obj.part(obj.stand_peg) if obj.stand_peg else None
    if peg is None:
        return 0.0
    return float(peg.pos_m[2] - peg.size_m[2])


def object_mjcf(
    obj: ObjectSpec,
    world: World,
    carrier_pos_m: tuple[float, float, float],
    extras: tuple[tuple[ObjectSpec, tuple[float, float, float]], ...] = (),
) -> ObjectMjcf:
    """The MJCF of the scene's object `obj` (the one the hand demonstrates on, held by the
    stand's carrier at carrier_pos_m) and of `extras`, each fixed at its (x, y, yaw) on the
    table, in `world`."""
    files: dict[str, bytes] = {}
    assets = _assets(obj, files)
    origin_z = STAND_TOP_Z_M if obj.rests_on == "stand" else 0.0
    sites = [f'<site name="{HANDLE_SITE}" pos="{_nums(obj.grasp_site_m)}"/>']
    geoms = _body(obj, world, True, (TOOL_CONTYPE, TOOL_CONAFFINITY))
    carried, top = "", ""
    if world == World.IDEAL:
        carried = "\n".join(
            [f'<body name="{obj.name}" pos="0 0 {_num(origin_z)}">', *geoms, *sites, "</body>"]
        )
    else:
        pos = (carrier_pos_m[0], carrier_pos_m[1], carrier_pos_m[2] + origin_z)
        tip = [f'<site name="{TOOL_TIP_SITE}" pos="0 0 {_num(_peg_bottom_z_m(obj))}"/>']
        top = "\n".join(
            [
                f'<body name="{obj.name}" pos="{_nums(pos)}">',
                f'<freejoint name="{TOOL_JOINT}"/>',
                *geoms,
                *sites,
                *tip,
                "</body>",
            ]
        )
    extra_lines = []
    for extra, (x, y, yaw) in extras:
        if extra.name == obj.name:
            raise SceneError(f"extra object {extra.name!r} has the scene object's name")
        if extra.rests_on != "table":
            raise SceneError(f"extra object {extra.name!r}: only objects resting on the table")
        assets += _assets(extra, files)
        z = carrier_pos_m[2]
        quat = (math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0))
        body = _body(extra, world, False, (WORLD_CONTYPE, WORLD_CONAFFINITY))
        extra_lines += [
            f'<body name="{extra.name}" pos="{_nums((x, y, z))}" quat="{_nums(quat)}">',
            *body,
            "</body>",
        ]
    return ObjectMjcf("\n".join(assets), carried, "\n".join([top, *extra_lines]), files)
