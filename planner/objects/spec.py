"""Object and demonstration specs (pydantic v2) and their self-contained wire form.

An `ObjectSpec` says what an object is (its parts as MuJoCo primitives or meshes, textures, mass,
friction, how it rests in the scene, the grasp site demonstrations are relative to); a
`DemonstrationSpec` says how its model is demonstrated (aspects in order, each a hand pose
relative to the grasp site, each edge's slide controller, ε, RoA and ε_u).

Files (a mesh, a texture image) are held inline: `InlineFile` carries the bytes as base64 with
their sha256, so a spec's wire form (`object_to_wire`, what `POST /models` carries in `object`)
never names a path. Lengths are metres, masses kilograms, angles radians, object frame: origin on
the surface the object rests on (the stand's post top or the table top), z up, x forward.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import math
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from planner.enums import MANUAL_CONTROLLERS, SLIDE_CONTROLLERS, Controller
from planner.objects.png import check_header
from planner.objects.spec_errors import SpecError as SpecError  # re-exported
from planner.objects.spec_errors import spec_error_from

#: The largest inlined file (decoded), bytes: a mesh or texture of an object, not a scan.
MAX_FILE_BYTES = 2 * 1024 * 1024
#: Its base64 text, chars (checked before decoding it).
MAX_FILE_B64_CHARS = 4 * (MAX_FILE_BYTES // 3 + 1)
#: The texture pixels of one object, all its images together: a worker holds each as a cube map
#: (six faces) in each world, so its peak RSS stays under 1 GB only below this
#: (docs/decisions/0040-bounded-work-per-request.md has the measurements).
MAX_TEXTURE_PIXELS = 2 * 2048 * 2048
#: The longest free-text description of an object, chars.
MAX_DESCRIPTION_CHARS = 10_000
MESH_FORMATS = ("stl", "obj")
IMAGE_FORMATS = ("png",)
PART_TYPES = ("box", "sphere", "cylinder", "capsule", "ellipsoid", "mesh")
REST_SURFACES = ("stand", "table")
#: Declared and part-density masses may differ by this fraction (rounding of a declared mass).
MASS_TOLERANCE = 0.02
#: A topple's push must move the hand at least this far across the table, m.
TOPPLE_MIN_PUSH_M = 0.01
NAME_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,62}$"

Name = Annotated[str, Field(pattern=NAME_PATTERN)]
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0.0)]
NonNegative = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0)]
Vec3 = Annotated[list[Number], Field(min_length=3, max_length=3)]


def _one_of(allowed: tuple[Controller, ...]) -> AfterValidator:
    def check(controller: Controller) -> Controller:
        if controller not in allowed:
            raise ValueError("one of " + ", ".join(allowed))
        return controller

    return AfterValidator(check)


# Controllers parse from their YAML strings; each field takes its own subset.
SlideControllerField = Annotated[Controller, Field(strict=False), _one_of(SLIDE_CONTROLLERS)]
ManualControllerField = Annotated[Controller, Field(strict=False), _one_of(MANUAL_CONTROLLERS)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class InlineFile(_Strict):
    """A file carried inside a spec: its name (no directories), bytes as base64, their sha256."""

    file: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")]
    sha256: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    data_base64: Annotated[str, Field(max_length=MAX_FILE_B64_CHARS)]

    @model_validator(mode="after")
    def _check(self) -> InlineFile:
        try:
            data = base64.b64decode(self.data_base64, validate=True)
        except (binascii.Error, ValueError) as exc:
            raise ValueError(f"data_base64 is not base64: {exc}") from exc
        if len(data) > MAX_FILE_BYTES:
            raise ValueError(f"{self.file} is {len(data)} bytes; at most {MAX_FILE_BYTES}")
        if not data:
            raise ValueError(f"{self.file} is empty")
        digest = hashlib.sha256(data).hexdigest()
        if digest != self.sha256:
            raise ValueError(f"sha256 of {self.file} is {digest}, not the declared {self.sha256}")
        return self

    @property
    def data(self) -> bytes:
        return base64.b64decode(self.data_base64)

    @property
    def suffix(self) -> str:
        return self.file.rsplit(".", 1)[-1].lower() if "." in self.file else ""

    @classmethod
    def of(cls, file: str, data: bytes) -> InlineFile:
        return cls(
            file=file,
            sha256=hashlib.sha256(data).hexdigest(),
            data_base64=base64.b64encode(data).decode("ascii"),
        )


class TextureSpec(_Strict):
    """A generated pattern (`pattern` + `seed` + `base_rgb`) or a PNG image, drawn on a cube
    map over every face of the parts that use it."""

    pattern: Literal["blobs"] | None = None
    seed: Annotated[int, Field(strict=True, ge=0, lt=2**32)] | None = None
    base_rgb: (
        Annotated[
            list[Annotated[int, Field(strict=True, ge=0, le=255)]],
            Field(min_length=3, max_length=3),
        ]
        | None
    ) = None
    image: InlineFile | None = None
    specular: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0, le=1.0)] = 0.1

    @model_validator(mode="after")
    def _one_source(self) -> TextureSpec:
        generated = self.pattern is not None
        if generated == (self.image is not None):
            raise ValueError("give either pattern (with seed and base_rgb) or image, not both")
        if generated and (self.seed is None or self.base_rgb is None):
            raise ValueError("a generated pattern needs seed and base_rgb")
        if not generated and (self.seed is not None or self.base_rgb is not None):
            raise ValueError("seed and base_rgb belong to a generated pattern, not an image")
        if self.image is not None:
            if self.image.suffix not in IMAGE_FORMATS:
                raise ValueError(f"image {self.image.file!r}: formats {', '.join(IMAGE_FORMATS)}")
            self.image_pixels()  # the same caps as observations, from the header
        return self

    def image_pixels(self) -> int:
        """The image's pixels as its header declares them (0 for a generated pattern)."""
        if self.image is None:
            return 0
        header = check_header(self.image.data)
        return header.width_px * header.height_px


# MuJoCo's size parameters per primitive (half-sizes and radii, m).
_SIZE_COUNTS = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "ellipsoid": 3, "mesh": 0}


class PartSpec(_Strict):
    """One geom of the object, in the object frame.

    size_m: MuJoCo's size (box and ellipsoid: 3 half-sizes; sphere: radius; cylinder and
    capsule: radius and half-length, or only the radius with fromto_m); a mesh has none (its
    vertices are metres, times mesh_scale). visible: drawn by the camera. collides: touches the
    world in the contact world and carries mass; a part that does not collide is visual only.
    A part that is not visible exists only in the contact world (e.g. a hidden peg).
    """

    name: Name
    type: Literal["box", "sphere", "cylinder", "capsule", "ellipsoid", "mesh"]
    size_m: list[Positive] = Field(default_factory=list)
    fromto_m: Annotated[list[Number], Field(min_length=6, max_length=6)] | None = None
    pos_m: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    quat: Annotated[list[Number], Field(min_length=4, max_length=4)] = Field(
        default_factory=lambda: [1.0, 0.0, 0.0, 0.0]
    )
    mesh: InlineFile | None = None
    mesh_scale: Annotated[list[Positive], Field(min_length=3, max_length=3)] = Field(
        default_factory=lambda: [1.0, 1.0, 1.0]
    )
    texture: Name | None = None
    rgba: (
        Annotated[
            list[Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0, le=1.0)]],
            Field(min_length=4, max_length=4),
        ]
        | None
    ) = None
    visible: bool = True
    collides: bool = True
    density_kg_m3: Positive | None = None
    friction: Positive | None = None

    @model_validator(mode="after")
    def _shape(self) -> PartSpec:
        if self.type == "mesh":
            if self.mesh is None:
                raise ValueError("a mesh part needs mesh (an STL or OBJ file beside the spec)")
            if self.mesh.suffix not in MESH_FORMATS:
                raise ValueError(f"mesh {self.mesh.file!r}: formats {', '.join(MESH_FORMATS)}")
            if self.size_m or self.fromto_m is not None:
                raise ValueError("a mesh part takes mesh_scale, not size_m or fromto_m")
        else:
            if self.mesh is not None:
                raise ValueError(f"mesh belongs to type mesh, not {self.type}")
            count = _SIZE_COUNTS[self.type]
            if self.fromto_m is not None:
                if self.type not in ("cylinder", "capsule"):
                    raise ValueError("fromto_m is for cylinders and capsules")
                count = 1
                a, b = self.fromto_m[:3], self.fromto_m[3:]
                if math.dist(a, b) <= 0.0:
                    raise ValueError("fromto_m's two ends coincide (zero length)")
            if len(self.size_m) != count:
                raise ValueError(
                    f"size_m of a {self.type}{' with fromto_m' if self.fromto_m else ''} has "
                    f"{count} positive number(s); got {len(self.size_m)}"
                )
        if math.sqrt(sum(q * q for q in self.quat)) <= 1e-9:
            raise ValueError("quat is zero; give a rotation (w, x, y, z)")
        if not (self.visible or self.collides):
            raise ValueError("a part that neither is visible nor collides does nothing")
        if self.texture is not None and self.rgba is not None:
            raise ValueError("give texture or rgba, not both")
        return self

    def volume_m3(self) -> float | None:
        """The primitive's volume (None for a mesh: the worker computes it from the mesh)."""
        s = self.size_m
        if self.type == "box":
            return 8.0 * s[0] * s[1] * s[2]
        if self.type == "sphere":
            return 4.0 / 3.0 * math.pi * s[0] ** 3
        if self.type == "ellipsoid":
            return 4.0 / 3.0 * math.pi * s[0] * s[1] * s[2]
        if self.type in ("cylinder", "capsule"):
            half = math.dist(self.fromto_m[:3], self.fromto_m[3:]) / 2 if self.fromto_m else s[1]
            body = math.pi * s[0] ** 2 * 2.0 * half
            return body + (4.0 / 3.0 * math.pi * s[0] ** 3 if self.type == "capsule" else 0.0)
        return None


class ObjectSpec(_Strict):
    """An object: its parts, textures, mass and friction, and how it rests in the scene.

    rests_on "stand": the object frame's origin is on the stand's post top and `stand_peg` names
    the colliding box part that sits in the stand's socket (the socket is sized from it);
    "table": the origin is on the table top, and the object stands on its parts.
    mass_kg: the mass of the colliding parts; parts without density_kg_m3 share what the parts
    with one leave, in proportion to their volume (when every colliding part gives a density
    they must add up to mass_kg within MASS_TOLERANCE). friction: sliding friction of the
    colliding parts (a part's own friction overrides it). grasp_site_m: the point the
    demonstration's hand poses are relative to.
    """

    name: Name
    description: Annotated[str, Field(max_length=MAX_DESCRIPTION_CHARS)] = ""
    rests_on: Literal["stand", "table"]
    parts: Annotated[list[PartSpec], Field(min_length=1, max_length=64)]
    textures: Annotated[dict[Name, TextureSpec], Field(max_length=64)] = Field(default_factory=dict)
    mass_kg: Positive
    friction: Positive
    grasp_site_m: Vec3
    stand_peg: Name | None = None

    @model_validator(mode="after")
    def _consistent(self) -> ObjectSpec:
        names = [p.name for p in self.parts]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"parts: duplicate names {', '.join(duplicates)}")
        for part in self.parts:
            if part.texture is not None and part.texture not in self.textures:
                known = ", ".join(sorted(self.textures)) or "(none)"
                raise ValueError(
                    f"part {part.name!r}: unknown texture {part.texture!r}; known: {known}"
                )
        pixels = sum(t.image_pixels() for t in self.textures.values())
        if pixels > MAX_TEXTURE_PIXELS:
            raise ValueError(
                f"textures: {pixels} image pixels in all; at most {MAX_TEXTURE_PIXELS}"
            )
        if not any(p.visible for p in self.parts):
            raise ValueError("parts: at least one part must be visible")
        colliding = [p for p in self.parts if p.collides]
        if not colliding:
            raise ValueError("parts: at least one part must collide (and carry the mass)")
        if self.rests_on == "stand":
            if self.stand_peg is None:
                raise ValueError("an object on the stand names its stand_peg (a box part)")
            peg = next((p for p in self.parts if p.name == self.stand_peg), None)
            if peg is None or peg.type != "box" or not peg.collides:
                raise ValueError(
                    f"stand_peg {self.stand_peg!r} is not a colliding box part; "
                    f"parts: {', '.join(names)}"
                )
        elif self.stand_peg is not None:
            raise ValueError("stand_peg is for objects resting on the stand")
        volumes = [p.volume_m3() for p in colliding]
        if all(p.density_kg_m3 is not None for p in colliding) and None not in volumes:
            declared = sum(
                float(p.density_kg_m3 or 0.0) * float(v or 0.0)
                for p, v in zip(colliding, volumes, strict=True)
            )
            if abs(declared - self.mass_kg) > MASS_TOLERANCE * self.mass_kg:
                raise ValueError(
                    f"mass_kg {self.mass_kg} but the parts' densities give {declared:.4g} kg"
                )
        return self

    def part(self, name: str) -> PartSpec:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(name)


class HandPose(_Strict):
    """The hand's grasp site relative to the object's grasp site, in the object's axes (m), and
    its orientation relative to the grasp orientation (roll, pitch, yaw about x, y, z, rad)."""

    position_m: Vec3
    rotation_rpy_rad: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])


class HeadView(_Strict):
    """A head viewpoint: pan (left positive) and tilt (down positive), rad, within the head's
    joint ranges, and the lens's zoom (focal-length multiple of the default field of view,
    1 = the default) within its range (sim_worker.sim.head)."""

    pan_rad: Annotated[float, Field(strict=True, ge=-0.6, le=0.6, allow_inf_nan=False)] = 0.0
    tilt_rad: Annotated[float, Field(strict=True, ge=-0.4, le=0.4, allow_inf_nan=False)] = 0.0
    zoom: Annotated[float, Field(strict=True, ge=1.0, le=20.0, allow_inf_nan=False)] = 1.0

    def is_default(self) -> bool:
        """The default view: head at (0, 0), lens at zoom 1."""
        return (self.pan_rad, self.tilt_rad, self.zoom) == (0.0, 0.0, 1.0)


class AspectSpec(_Strict):
    """One demonstrated aspect. hand "park": the arm parked, out of view (the first aspect,
    whose cloud centre a relative_to_cloud_centre slide starts from). approach: how the
    demonstrator reaches the pose from the previous aspect's ("direct": one reach;
    "straight": a straight line of `waypoints` reaches)."""

    name: Name
    appearance: Name | None = None
    hand: Literal["park"] | HandPose
    epsilon_radius_m: Positive
    roa_radius_m: NonNegative
    approach: Literal["direct", "straight"] = "direct"
    waypoints: Annotated[int, Field(strict=True, ge=1, le=100)] = 10
    head: HeadView | None = None


class EdgeSpec(_Strict):
    """The slide from one aspect to the next: its action name, controller and ε_u (m)."""

    action: Name
    controller: SlideControllerField
    error_bound_m: Positive


class ViewSpec(_Strict):
    """An information-gathering aspect: the first (parked) aspect seen from another head
    viewpoint, reached by `action` (the head-viewpoint controller) from the first aspect and
    from every other view. appearance: the label the model's sensor model gives it (default
    the aspect's name); error_bound_m: ε_u of the look edges."""

    name: Name
    appearance: Name | None = None
    action: Name
    head: HeadView
    epsilon_radius_m: Positive = 0.002
    error_bound_m: Positive = 0.01


class FollowSpec(_Strict):
    """An aspect after a manual action: the hand's grasp site at `position_m` in the object's
    own frame as the action left it (it turns with the object; the demonstrator reads that
    pose), at the grasp orientation, reached by `action`. The first follows the manual aspect
    by a relative_to_cloud_centre slide (the arm parked, the moved object alone in view), each
    later one the previous by a relative_to_hand slide. A funnel aspect named `<goal>-<suffix>`
    (e.g. pregrasp-toppled) serves the trial goal `<goal>` where the goal itself is out of reach
    (planner.objects.goals)."""

    name: Name
    appearance: Name | None = None
    position_m: Vec3
    action: Name
    controller: SlideControllerField
    epsilon_radius_m: Positive = 0.002
    roa_radius_m: NonNegative = 0.0
    error_bound_m: Positive = 0.015


class ManualSpec(_Strict):
    """A manual information-gathering action on the object, from the first (parked) aspect,
    run by its controller from the parked arm: the hand reaches `approach_m`, then `start_m`,
    pushes by `push_m` in `waypoints` straight steps through contacts and parks again; `name` is
    the aspect it leaves (the object alone, moved). controller "push": targets relative to the
    object's cloud centre; the pushed object still stands, so the pushed aspect leads on to the
    second aspect by the first edge's cloud-centre slide. controller "topple": targets relative
    to the cloud's top centre, `start_m` at or below the top and `push_m` across the table (its
    horizontal part at least TOPPLE_MIN_PUSH_M), so it tips the object over; the chain's slides
    do not lead on from a toppled object (they are for the standing one): `then` is the
    topple's own chain of aspects from where the object lies."""

    name: Name
    appearance: Name | None = None
    action: Name
    controller: ManualControllerField = Controller.PUSH
    approach_m: Vec3
    start_m: Vec3
    push_m: Vec3
    waypoints: Annotated[int, Field(strict=True, ge=1, le=100)] = 10
    epsilon_radius_m: Positive = 0.002
    error_bound_m: Positive = 0.015
    then: Annotated[list[FollowSpec], Field(max_length=4)] = Field(default_factory=list)

    @field_validator("start_m")
    @classmethod
    def _topple_start(cls, start_m: list[float], info: ValidationInfo) -> list[float]:
        if info.data.get("controller") == Controller.TOPPLE and start_m[2] > 0.0:
            raise ValueError("a topple pushes at or below the object's top (dz <= 0)")
        return start_m

    @field_validator("push_m")
    @classmethod
    def _topple_push(cls, push_m: list[float], info: ValidationInfo) -> list[float]:
        if (
            info.data.get("controller") == Controller.TOPPLE
            and math.hypot(push_m[0], push_m[1]) < TOPPLE_MIN_PUSH_M
        ):
            raise ValueError(
                f"a topple pushes across the table by at least {TOPPLE_MIN_PUSH_M} m horizontally"
            )
        return push_m

    @field_validator("then")
    @classmethod
    def _chain(cls, then: list[FollowSpec], info: ValidationInfo) -> list[FollowSpec]:
        if then and info.data.get("controller") != Controller.TOPPLE:
            raise ValueError(
                "only a topple leads on by its own chain (a pushed object still stands and "
                "leads on by the demonstration's first edge)"
            )
        for i, follow in enumerate(then):
            wanted = Controller.RELATIVE_TO_CLOUD_CENTRE if i == 0 else Controller.RELATIVE_TO_HAND
            if follow.controller != wanted:
                where = "from the manual aspect" if i == 0 else f"from then.{i - 1}"
                raise ValueError(
                    f"then.{i}.controller is {str(follow.controller)!r}; {str(wanted)!r} {where}"
                )
        if then and then[-1].roa_radius_m <= 0.0:
            raise ValueError(
                f"then.{len(then) - 1}.roa_radius_m: the chain ends in a funnel aspect "
                "(a region of attraction > 0)"
            )
        return then

    def follow_names(self) -> list[str]:
        return [f.name for f in self.then]

    def follow_actions(self) -> list[str]:
        return [f.action for f in self.then]


class FunnelSpec(_Strict):
    """The funnel action every aspect with a region of attraction converges with."""

    action: Name = "servo"
    controller: Literal[Controller.VISUAL_SERVO] = Controller.VISUAL_SERVO


class DemonstrationSpec(_Strict):
    """A demonstration: aspects in order; edges[i] slides from aspects[i] to aspects[i + 1]."""

    aspects: Annotated[list[AspectSpec], Field(min_length=2, max_length=16)]
    edges: list[EdgeSpec]
    funnel: FunnelSpec = Field(default_factory=FunnelSpec)
    motor_resources: Annotated[list[Name], Field(min_length=1)] = Field(
        default_factory=lambda: ["right_arm"]
    )
    #: Head viewpoints of the first aspect, and the action that turns the head back to it.
    views: Annotated[list[ViewSpec], Field(max_length=8)] = Field(default_factory=list)
    home_view_action: Name = "look-ahead"
    #: Manual actions on the object from the first aspect (after the views when both exist).
    manual: Annotated[list[ManualSpec], Field(max_length=4)] = Field(default_factory=list)

    @model_validator(mode="after")
    def _consistent(self) -> DemonstrationSpec:
        if len(self.edges) != len(self.aspects) - 1:
            raise ValueError(
                f"edges: {len(self.edges)} given; {len(self.aspects) - 1} needed, one from each "
                "aspect to the next"
            )
        names = [a.name for a in self.aspects]
        if len(set(names)) != len(names):
            raise ValueError("aspects: names must be unique")
        actions = [e.action for e in self.edges] + [self.funnel.action]
        if len(set(actions)) != len(actions):
            raise ValueError("edges: action names must be unique and differ from the funnel's")
        if self.views:
            view_names = [v.name for v in self.views]
            if len(set(view_names + names)) != len(view_names) + len(names):
                raise ValueError("views: names must be unique and differ from the aspects'")
            looks = [v.action for v in self.views] + [self.home_view_action]
            if len(set(looks)) != len(looks) or set(looks) & set(actions):
                raise ValueError(
                    "views: actions (and home_view_action) must be unique and differ from the "
                    "edges' and the funnel's"
                )
            for i, v in enumerate(self.views):
                if v.head.is_default():
                    raise ValueError(f"views.{i}.head: the default viewpoint is the first aspect")
        if self.manual:
            taken = names + [v.name for v in self.views]
            manual_names = [n for m in self.manual for n in [m.name, *m.follow_names()]]
            if len(set(manual_names + taken)) != len(manual_names) + len(taken):
                raise ValueError(
                    "manual: names must be unique and differ from the aspects' and views'"
                )
            used = actions + [v.action for v in self.views] + [self.home_view_action]
            manual_actions = [a for m in self.manual for a in [m.action, *m.follow_actions()]]
            if len(set(manual_actions)) != len(manual_actions) or set(manual_actions) & set(used):
                raise ValueError(
                    "manual: actions must be unique and differ from every other action"
                )
            pushes = any(m.controller == Controller.PUSH for m in self.manual)
            if pushes and (
                not self.edges or self.edges[0].controller != Controller.RELATIVE_TO_CLOUD_CENTRE
            ):
                raise ValueError(
                    "manual: the first edge must be a relative_to_cloud_centre slide (it leads on "
                    "from the pushed object)"
                )
        if self.aspects[0].hand != "park":
            raise ValueError("aspects.0.hand: the first aspect is the parked arm ('park')")
        for i, aspect in enumerate(self.aspects[1:], start=1):
            if aspect.hand == "park":
                raise ValueError(f"aspects.{i}.hand: only the first aspect parks the arm")
        for i, edge in enumerate(self.edges):
            if (
                edge.controller == Controller.RELATIVE_TO_CLOUD_CENTRE
                and self.aspects[i].hand != "park"
            ):
                raise ValueError(
                    f"edges.{i}.controller: relative_to_cloud_centre starts from the parked "
                    "aspect, whose cloud is the object alone"
                )
        return self

    @field_validator("aspects")
    @classmethod
    def _head_default(cls, aspects: list[AspectSpec]) -> list[AspectSpec]:
        for a in aspects:
            if a.head is not None and not a.head.is_default():
                raise ValueError(f"aspect {a.name!r}: head actions do not exist yet")
        return aspects


def object_from_wire(body: Any, source: str = "object") -> ObjectSpec:
    """An ObjectSpec from its wire form (a JSON object); SpecError names `source` and the field."""
    try:
        return ObjectSpec.model_validate(body)
    except ValidationError as exc:
        raise spec_error_from(exc, source) from None


def object_to_wire(spec: ObjectSpec) -> dict[str, Any]:
    """The self-contained JSON form of an object (files inlined): `POST /models`' `object`."""
    return spec.model_dump(mode="json", exclude_none=True)


def demonstration_from_wire(body: Any, source: str = "demonstration") -> DemonstrationSpec:
    try:
        return DemonstrationSpec.model_validate(body)
    except ValidationError as exc:
        raise spec_error_from(exc, source) from None


def demonstration_to_wire(spec: DemonstrationSpec) -> dict[str, Any]:
    return spec.model_dump(mode="json", exclude_none=True)
