"""Schemas of aspects and what is stored per aspect: its observation, J_v and calibration."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from planner.contract.common import B64, Count, Finite, Label, Length, Name, Offset, Out, Strict


class AspectIn(Strict):
    name: Name
    epsilon_radius_m: Length
    roa_radius_m: Length
    appearance: Label

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "name": "hand-beside-tool",
                    "epsilon_radius_m": 0.002,
                    "roa_radius_m": 0.015,
                    "appearance": "hand-beside",
                }
            ]
        }
    )


class AspectPatch(Strict):
    epsilon_radius_m: Length | None = None
    roa_radius_m: Length | None = None
    appearance: Label | None = None


class AspectOut(Out):
    name: str
    epsilon_radius_m: float
    roa_radius_m: float
    appearance: str
    has_observation: bool
    has_calibration: bool


class Intrinsics(Strict):
    fx: Annotated[float, Field(gt=0.0, le=1e6)]
    fy: Annotated[float, Field(gt=0.0, le=1e6)]
    cx: Annotated[float, Field(ge=-1e6, le=1e6)]
    cy: Annotated[float, Field(ge=-1e6, le=1e6)]


class HandPose(Strict):
    x_m: Offset
    y_m: Offset
    z_m: Offset


Keypoint = Annotated[list[Finite], Field(min_length=6, max_length=6)]
Pixels = Annotated[int, Field(ge=1, le=8192)]


class ObservationIn(Strict):
    """A stored observation: keypoints (N, 6) [x_px, y_px, size_px, angle_deg, response, octave],
    descriptors (N, 32) uint8 for orb or (N, 128) float32 for sift, an RGB PNG (H, W, 3), and a
    depth buffer (H, W) little-endian float32 metres, all base64."""

    width: Pixels
    height: Pixels
    intrinsics: Intrinsics
    descriptor_kind: Literal["orb", "sift"]
    keypoints: Annotated[list[Keypoint], Field(max_length=100_000)]
    descriptors_b64: B64
    rgb_png_b64: B64
    depth_b64: B64
    joint_positions: Annotated[list[Finite], Field(min_length=7, max_length=7)] | None = None
    hand_pose_truth: HandPose | None = None


class ObservationOut(BaseModel):
    width: int
    height: int
    intrinsics: dict[str, float]
    descriptor_kind: str
    keypoints: list[list[float]]
    descriptors_b64: str
    rgb_png_b64: str
    depth_b64: str
    joint_positions: list[float] | None
    hand_pose_truth: dict[str, float] | None


MAX_JACOBIAN_ROWS = 20_000
Matrix = Annotated[
    list[Annotated[list[Finite], Field(min_length=1, max_length=256)]],
    # rows: (x, y, angle[, depth]) per target keypoint, so up to 4 x 5000 keypoints.
    Field(min_length=1, max_length=MAX_JACOBIAN_ROWS),
]


class JacobianValues(Strict):
    rows: Annotated[int, Field(ge=1, le=MAX_JACOBIAN_ROWS)]
    cols: Annotated[int, Field(ge=1, le=256)]
    values: Matrix


class JacobianIn(JacobianValues):
    runs: Count = 0


class JacobianOut(Out):
    rows: int
    cols: int
    values: list[list[float]]
    runs: int


ARM_JOINTS = 7
GN_ROWS_PER_KEYPOINT = 4  # probe-gn's J_v has (x, y, angle, depth) rows per target keypoint
Epsilon = Annotated[float, Field(gt=0.0, le=1e9)]


class CalibrationJacobian(JacobianValues):
    """probe-gn's J_v: (4 T, 7), T the aspect's target keypoints."""

    rows: Annotated[int, Field(ge=GN_ROWS_PER_KEYPOINT, le=MAX_JACOBIAN_ROWS, multiple_of=4)]
    cols: Literal[7]


class CalibrationIn(Strict):
    """What the servo needs to funnel into the aspect, measured at model build time:
    `static_keypoints` are indices in [0, T), T = jacobian.rows / 4."""

    jacobian: CalibrationJacobian
    static_keypoints: Annotated[list[Annotated[int, Field(ge=0)]], Field(max_length=5000)]
    epsilon_residual_px: Epsilon
    epsilon_potential: Epsilon

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "jacobian": {
                        "rows": 8,
                        "cols": 7,
                        "values": [[0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]] * 8,
                    },
                    "static_keypoints": [1],
                    "epsilon_residual_px": 1.5,
                    "epsilon_potential": 0.02,
                }
            ]
        }
    )


class CalibrationOut(Out):
    aspect: str
    jacobian: JacobianValues
    static_keypoints: list[int]
    epsilon_residual_px: float
    epsilon_potential: float
    updated_at: datetime
