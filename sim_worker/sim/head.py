"""The head's pan/tilt/zoom kinematics: where the head camera is and how wide it sees (pure maths).

The head turns about a neck pivot at the head sphere's centre: pan about the world's vertical
axis, then tilt about the panned horizontal axis (positive tilt looks further down). At
(0, 0) the camera is exactly where the scene file puts it. The same function gives the true
camera pose (true joints) and the one the robot believes (its head encoders, then its
camera calibration error). The camera's lens zooms: a zoom z narrows the field of view so that
the focal length in pixels is z times the scene file's; the robot reads z from its zoom encoder.
"""

from __future__ import annotations

import math

import numpy as np

from sim_worker.errors import InvalidArgument, SceneError
from sim_worker.robots import TORSO_ROBOT, library_robot
from sim_worker.sim.camera import Intrinsics, intrinsics_from_fovy

# The torso's head, as its robot spec (sim_worker/robots/library/torso/robot.yaml) gives it.
_TORSO_HEAD = library_robot(TORSO_ROBOT).spec.head
if _TORSO_HEAD.pivot_m is None:
    raise SceneError("the torso's robot spec has no head.pivot_m (its head has no joints)")
#: The neck pivot (world m): the centre of the head sphere in tool_stand.xml.
HEAD_PIVOT_M = np.array(_TORSO_HEAD.pivot_m)
#: Joint ranges (rad) of pan (left positive) and tilt (down positive).
PAN_RANGE_RAD = (_TORSO_HEAD.pan_range_rad[0], _TORSO_HEAD.pan_range_rad[1])
TILT_RANGE_RAD = (_TORSO_HEAD.tilt_range_rad[0], _TORSO_HEAD.tilt_range_rad[1])
#: The lens's zoom range: focal-length multiples of the scene file's camera (1 = its fovy).
ZOOM_RANGE = (_TORSO_HEAD.zoom_range[0], _TORSO_HEAD.zoom_range[1])
HEAD_PIVOT_M.setflags(write=False)


def check_head(pan_rad: float, tilt_rad: float) -> tuple[float, float]:
    """(pan, tilt) as floats, or InvalidArgument naming the joint and its range."""
    for name, value, (low, high) in (
        ("pan_rad", pan_rad, PAN_RANGE_RAD),
        ("tilt_rad", tilt_rad, TILT_RANGE_RAD),
    ):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InvalidArgument(name, value, f"an angle in [{low}, {high}] rad")
        if not (math.isfinite(value) and low <= value <= high):
            raise InvalidArgument(name, value, f"an angle in [{low}, {high}] rad")
    return float(pan_rad), float(tilt_rad)


def check_zoom(zoom: float) -> float:
    """The zoom as a float, or InvalidArgument naming `zoom` and its range."""
    low, high = ZOOM_RANGE
    if isinstance(zoom, bool) or not isinstance(zoom, int | float):
        raise InvalidArgument("zoom", zoom, f"a focal-length multiple in [{low}, {high}]")
    if not (math.isfinite(zoom) and low <= zoom <= high):
        raise InvalidArgument("zoom", zoom, f"a focal-length multiple in [{low}, {high}]")
    return float(zoom)


def zoomed_fovy_deg(fovy_deg: float, zoom: float) -> float:
    """The vertical field of view (degrees) at `zoom` of a lens whose fovy at zoom 1 is
    fovy_deg: tan(fovy / 2) shrinks by the zoom. Zoom 1 returns fovy_deg itself."""
    if zoom == 1.0:
        return fovy_deg
    half = math.atan(math.tan(math.radians(fovy_deg) / 2.0) / zoom)
    return math.degrees(2.0 * half)


def zoomed_intrinsics(fovy_deg: float, zoom: float, width_px: int, height_px: int) -> Intrinsics:
    """The intrinsics at `zoom` of a lens whose fovy at zoom 1 is fovy_deg."""
    return intrinsics_from_fovy(zoomed_fovy_deg(fovy_deg, zoom), width_px, height_px)


def head_rotation(pan_rad: float, tilt_rad: float) -> np.ndarray:
    """World rotation (3, 3) of the head: Rz(pan) @ Ry(tilt) (tilt about the world y axis at
    zero pan, so a positive tilt turns the forward axis down)."""
    cp, sp = math.cos(pan_rad), math.sin(pan_rad)
    ct, st = math.cos(tilt_rad), math.sin(tilt_rad)
    rz = np.array([[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    return rz @ ry


def camera_frame(
    rest_position_m: np.ndarray, rest_rotation: np.ndarray, pan_rad: float, tilt_rad: float
) -> tuple[np.ndarray, np.ndarray]:
    """The camera's position (3,) m and rotation (3, 3) (any camera frame convention: the head
    rotation is applied on the left) for head angles, from its pose at rest (0, 0)."""
    turn = head_rotation(pan_rad, tilt_rad)
    position = HEAD_PIVOT_M + turn @ (np.asarray(rest_position_m, float) - HEAD_PIVOT_M)
    return position, turn @ np.asarray(rest_rotation, float)
