"""Named noise profiles: every sensor and robot error source of a trial, with units.

A profile is a frozen set of parameters; `ideal` turns every source off (the world without
error), `realistic` sets each source to the figure cited for it in docs/noise.md. A trial body
selects a profile by name and may override any parameter:
`{"profile": "realistic", "depth_sigma_scale": 0.5}`. `to_body()` gives the stored form, which
`profile_from_body` reads back to an equal profile.

Pure: standard library only.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import asdict, dataclass, fields, replace
from types import MappingProxyType
from typing import Any

from planner.enums import ProfileName
from planner.errors import InvalidValue, UnknownNoiseParameter, UnknownNoiseProfile

__all__ = [
    "DEFAULT_PROFILE",
    "IDEAL",
    "PARAMETERS",
    "PROFILES",
    "REALISTIC",
    "SOURCE_MAGNITUDES",
    "NoiseProfile",
    "UnknownNoiseParameter",
    "UnknownNoiseProfile",
    "profile_from_body",
]


@dataclass(frozen=True, slots=True)
class NoiseProfile:
    """Every error source of a trial. σ are standard deviations of zero-mean Gaussians.

    Depth (per frame, Kinect-class structured light): axial σ_z(z) = depth_sigma_scale ·
    (depth_axial_a_m + depth_axial_b_per_m · (z − depth_axial_z0_m)²) m; the sampling grid
    jittered by depth_lateral_px per pixel; pixels within depth_edge_width_px of a jump larger
    than depth_edge_jump_m between neighbours read as missing.
    RGB (per frame): Gaussian sensor noise of rgb_sigma_levels (8-bit levels); per trial a
    lighting gain 1 + N(0, lighting_gain_sigma) and offset N(0, lighting_offset_sigma_levels).
    Per trial: the believed head camera pose off the true one by camera_position_sigma_m per
    axis and camera_rotation_sigma_rad about each axis; joint-encoder offsets of
    joint_encoder_offset_sigma_rad per joint; the tool on its stand shifted by
    tool_position_jitter_m per table axis and turned by tool_yaw_jitter_rad.
    Per reading: the forearm load cell's force off the true one by wrist_force_sigma_n per axis.
    """

    name: str
    depth_sigma_scale: float
    depth_axial_a_m: float
    depth_axial_b_per_m: float
    depth_axial_z0_m: float
    depth_lateral_px: float
    depth_edge_jump_m: float
    depth_edge_width_px: int
    rgb_sigma_levels: float
    lighting_gain_sigma: float
    lighting_offset_sigma_levels: float
    camera_position_sigma_m: float
    camera_rotation_sigma_rad: float
    joint_encoder_offset_sigma_rad: float
    tool_position_jitter_m: float
    tool_yaw_jitter_rad: float
    wrist_force_sigma_n: float

    def __post_init__(self) -> None:
        for key in PARAMETERS:
            value = getattr(self, key)
            if key in _WHOLE:
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise InvalidValue(key, value, "a whole number >= 0")
            elif key in _POSITIVE:
                if not _is_number(value) or not value > 0.0:
                    raise InvalidValue(key, value, "a finite number > 0")
            elif not _is_number(value) or value < 0.0:
                raise InvalidValue(key, value, "a finite number >= 0")

    def to_body(self) -> dict[str, Any]:
        """The stored form: {"profile": name, every parameter: value}."""
        body = asdict(self)
        return {"profile": body.pop("name"), **body}

    def is_ideal(self) -> bool:
        """True when every error source is off."""
        return all(getattr(self, key) == 0 for key in SOURCE_MAGNITUDES)


def _is_number(value: object) -> bool:
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:  # an int too large for a float is not a usable parameter
        return False


#: Every parameter a body may override, in declaration order.
PARAMETERS: tuple[str, ...] = tuple(f.name for f in fields(NoiseProfile) if f.name != "name")
_WHOLE = frozenset({"depth_edge_width_px"})
# Shape parameters of the models (not on/off switches) that must stay strictly positive.
_POSITIVE = frozenset({"depth_edge_jump_m"})
#: The parameters that switch a source on when non-zero; the rest shape a source's model.
SOURCE_MAGNITUDES: tuple[str, ...] = (
    "depth_sigma_scale",
    "depth_lateral_px",
    "depth_edge_width_px",
    "rgb_sigma_levels",
    "lighting_gain_sigma",
    "lighting_offset_sigma_levels",
    "camera_position_sigma_m",
    "camera_rotation_sigma_rad",
    "joint_encoder_offset_sigma_rad",
    "tool_position_jitter_m",
    "tool_yaw_jitter_rad",
    "wrist_force_sigma_n",
)

# Nguyen, Izadi, Lovell 2012: the axial model's shape, kept in `ideal` too so that one
# override (depth_sigma_scale) turns the published model on.
_NGUYEN_A_M = 0.0012
_NGUYEN_B_PER_M = 0.0019
_NGUYEN_Z0_M = 0.4
_EDGE_JUMP_M = 0.02

REALISTIC = NoiseProfile(
    name=ProfileName.REALISTIC,
    depth_sigma_scale=1.0,
    depth_axial_a_m=_NGUYEN_A_M,
    depth_axial_b_per_m=_NGUYEN_B_PER_M,
    depth_axial_z0_m=_NGUYEN_Z0_M,
    depth_lateral_px=0.8,
    depth_edge_jump_m=_EDGE_JUMP_M,
    depth_edge_width_px=1,
    rgb_sigma_levels=2.0,
    lighting_gain_sigma=0.05,
    lighting_offset_sigma_levels=3.0,
    camera_position_sigma_m=0.002,
    camera_rotation_sigma_rad=math.radians(0.2),
    joint_encoder_offset_sigma_rad=0.002,
    tool_position_jitter_m=0.002,
    tool_yaw_jitter_rad=math.radians(1.0),
    # ATI Mini45 six-axis load cell (SI-580-20 calibration): force resolution 1/4 N per axis
    # (docs/noise.md).
    wrist_force_sigma_n=0.25,
)

IDEAL = replace(REALISTIC, name=ProfileName.IDEAL, **dict.fromkeys(SOURCE_MAGNITUDES, 0))

PROFILES: Mapping[str, NoiseProfile] = MappingProxyType(
    {ProfileName.IDEAL: IDEAL, ProfileName.REALISTIC: REALISTIC}
)
#: The profile of a body that names none: the world without error.
DEFAULT_PROFILE = ProfileName.IDEAL
#: The profile of the CLIs and the experiments when none is given: the uncertain world.
TOOLS_PROFILE = ProfileName.REALISTIC


def profile_from_body(
    body: Mapping[str, Any], other_keys: Collection[str] = (), field_prefix: str = "noise"
) -> NoiseProfile:
    """The profile a trial body selects, with its overrides applied.

    body: {"profile": name (default DEFAULT_PROFILE), parameter: number, ...}. Keys in
    other_keys belong to the same body but not to the profile (a trial's injected offsets) and
    are skipped. Raises UnknownNoiseProfile, UnknownNoiseParameter or InvalidValue, each naming
    the field as f"{field_prefix}.{key}" and the valid choices.
    """
    if not isinstance(body, Mapping):
        raise InvalidValue(field_prefix, body, "an object")
    name = body.get("profile", DEFAULT_PROFILE)
    if not isinstance(name, str) or name not in PROFILES:
        raise UnknownNoiseProfile(str(name), PROFILES, field=f"{field_prefix}.profile")
    overrides: dict[str, Any] = {}
    for key, value in body.items():
        if key == "profile" or key in other_keys:
            continue
        if key not in PARAMETERS:
            raise UnknownNoiseParameter(
                str(key), ("profile", *PARAMETERS, *other_keys), field=f"{field_prefix}.{key}"
            )
        if not _is_number(value):
            raise InvalidValue(f"{field_prefix}.{key}", value, "a finite number")
        # JSON clients may send a whole number as 1.0.
        if key in _WHOLE and float(value).is_integer():
            value = int(value)
        overrides[key] = value
    try:
        return replace(PROFILES[ProfileName(name)], **overrides)
    except InvalidValue as exc:
        raise InvalidValue(f"{field_prefix}.{exc.field}", exc.value, exc.expected) from None
