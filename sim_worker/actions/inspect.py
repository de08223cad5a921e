"""The Fetch's inspect controller: the lifted object turned in front of the head camera.

Lifted, an object shows what its stand hid. The screwdriver, the awl and the chisel differ only
in their tips (a round shaft, a needle, a flat blade), and the two tins only in the label on the
face the grasp holds away from the camera. The hand takes the object to INSPECT_POINT_M, beside
the arm and half a metre from the head camera, turned about the vertical by each of
INSPECT_TURNS_RAD (from the frontal grasp). The head looks at the band, the object's lowest
part (BAND_BOTTOM_M to BAND_TOP_M above its origin, its foot: a tool's tip ends there, a tin
stands on it). One RGB-D frame is then read: the band's points are the depth back-projected by
the believed camera pose, within BAND_RADIUS_M of the axis the encoders put the object on. The
reading is their width across the view and their chromaticity (planner/inspection.py). The
object is still held when the wrist still carries more than half its weight. The hand then goes
back to where it lifted the object, turned as it was, and the head looks at the stand again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.inspection import BandView, Signature
from planner.objects import ObjectSpec
from sim_worker.actions.fetch_motion import GRAVITY_M_S2, Outcome, solve_pose, weight_load_n
from sim_worker.actions.grasp import yaw_rotation
from sim_worker.sim.camera import backproject, to_world
from sim_worker.sim.fetch_scene import HEAD_LOOK_TILT_RAD, FetchScene

#: Where the grasp site presents the object (m, world): beside the arm, so its links do not
#: hide the band, and near the head camera, so a needle spans pixels; within the arm's reach at
#: every turn for every library object (decision 0048).
INSPECT_POINT_M = (0.2, 0.2, 1.25)
#: The hand's turns about the vertical from the spec's grasp rotation (not from the object's
#: grasp, which turns the hand for the hex driver: the same turns then stay within reach for
#: every object). -90 deg shows the face the fingers closed on side-on (a tin's label); the
#: three turn a chisel's blade from edge-on towards face-on.
INSPECT_TURNS_RAD = tuple(math.radians(d) for d in (-90.0, -60.0, -30.0))
#: The band, in the object's frame (m above its foot): the tools' tips run from 5 mm below the
#: foot to 35 mm above it, where the handle begins. The top stays well short of the handle: the
#: believed hand and the tool's place in the grip are each off by millimetres, and a band
#: reaching the handle's rim reads the handle instead of the tip (decision 0048).
BAND_BOTTOM_M = -0.005
BAND_TOP_M = 0.02
#: The band's points lie within this of the believed axis (a tin's half-diagonal is 2.3 cm).
BAND_RADIUS_M = 0.04
#: Fewer points than this: the band is not measured (a needle a few pixels across gives a
#: handful; below that its width reads 0).
MIN_BAND_POINTS = 10
#: The width is the spread between these percentiles across the view: the outermost points
#: carry the depth's edge noise.
WIDTH_PERCENTILES = (3.0, 97.0)
INSPECT_SPEED_RAD_S = 0.5
#: The inspection's frames, px: the Carmine's VGA; at the QVGA of the other steps the awl's
#: needle shows fewer than MIN_BAND_POINTS at every turn (decision 0048).
INSPECT_WIDTH_PX, INSPECT_HEIGHT_PX = 640, 480
#: Held: the wrist carries more than this fraction of the object's weight above the open
#: hand's own load (lift's test allows the same half for the load cell's noise).
DROP_FRACTION = 0.5


@dataclass(frozen=True, slots=True)
class Inspection:
    """What an inspect did: its verdict, the signature read (None when a turn was out of
    reach), and the RGB frames (H, W, 3) uint8 it read them from, one per turn."""

    outcome: Outcome
    signature: Signature | None
    frames: tuple[np.ndarray, ...]


class InspectCamera:
    """The head camera at the inspection's VGA for a scene rendering at another size: inside
    `with`, the scene's renderer and intrinsics are the VGA ones (one renderer, made once, kept
    until close); outside, its own again, so the keypoint views stay at their resolution."""

    def __init__(self, scene: FetchScene) -> None:
        from sim_worker.sim.camera import intrinsics_from_fovy
        from sim_worker.sim.rendering import make_renderer

        self.scene = scene
        fovy = float(scene.model.cam_fovy[scene.camera_id])
        self.intrinsics = intrinsics_from_fovy(fovy, INSPECT_WIDTH_PX, INSPECT_HEIGHT_PX)
        self.renderer = make_renderer(scene.model, INSPECT_WIDTH_PX, INSPECT_HEIGHT_PX)
        self._kept: tuple[object, object] | None = None

    def __enter__(self) -> InspectCamera:
        s = self.scene
        self._kept = (s.renderer, s.intrinsics)
        s.renderer, s.intrinsics = self.renderer, self.intrinsics
        return self

    def __exit__(self, *_exc: object) -> None:
        assert self._kept is not None
        self.scene.renderer, self.scene.intrinsics = self._kept  # type: ignore[assignment]
        self._kept = None

    def close(self) -> None:
        self.renderer.close()


def believed_foot_m(scene: FetchScene, obj: ObjectSpec) -> np.ndarray:
    """Where the encoders put the held obj's foot (3,) m: its grasp site is at the hand's."""
    hand_m, _ = scene.believed_hand()
    return hand_m - np.asarray(obj.grasp_site_m, float)


def band_view(scene: FetchScene, obj: ObjectSpec, rgb: np.ndarray, depth: np.ndarray) -> BandView:
    """The band's reading in one RGB-D frame: its points (the believed camera's back-projected
    depth in the believed object frame), their width across the view and chromaticity."""
    foot_m = believed_foot_m(scene, obj)
    camera = scene.believed_camera()
    points = to_world(backproject(depth, scene.intrinsics), camera).reshape(-1, 3)
    rel = points - foot_m
    inside = (
        (depth.reshape(-1) > 0.0)
        & (rel[:, 2] > BAND_BOTTOM_M)
        & (rel[:, 2] < BAND_TOP_M)
        & (np.hypot(rel[:, 0], rel[:, 1]) < BAND_RADIUS_M)
    )
    count = int(np.count_nonzero(inside))
    if count < MIN_BAND_POINTS:
        return BandView(0.0, None, count)
    band = points[inside]
    view = band.mean(axis=0) - camera.position_m
    across = np.cross(view, (0.0, 0.0, 1.0))
    offsets = band @ (across / np.linalg.norm(across))
    lo, hi = np.percentile(offsets, WIDTH_PERCENTILES)
    colour = rgb.reshape(-1, 3)[inside].astype(np.float64).sum(axis=0)
    r, g, b = (float(c) for c in colour / max(float(colour.sum()), 1.0))
    return BandView(float(hi - lo), (r, g, b), count)


def look_at_band(scene: FetchScene, obj: ObjectSpec) -> None:
    """Turn the head so the believed band's centre is on the camera's axis (the pan and tilt
    from the camera's believed position, close enough: the band is 20 cm across the view)."""
    centre = believed_foot_m(scene, obj)
    centre[2] += 0.5 * (BAND_BOTTOM_M + BAND_TOP_M)
    dx, dy, dz = centre - scene.believed_camera().position_m
    scene.look(math.atan2(dy, dx), math.atan2(-dz, math.hypot(dx, dy)))


def held(scene: FetchScene, obj: ObjectSpec, empty_load_n: float) -> tuple[bool, float]:
    """Whether the wrist carries obj: its load above the open hand's (empty_load_n, N, read by
    grasp) is more than DROP_FRACTION of obj's weight; and that load rise, N."""
    rise_n = weight_load_n(scene) - empty_load_n
    return rise_n > DROP_FRACTION * obj.mass_kg * GRAVITY_M_S2, rise_n


def inspect(
    scene: FetchScene,
    obj: ObjectSpec,
    empty_load_n: float,
    turns_rad: tuple[float, ...] = INSPECT_TURNS_RAD,
) -> Inspection:
    """Turn the lifted obj in front of the head camera, read the band at each turn, and bring
    it back to where it was lifted; ok when the hand held obj before (else it does not move),
    reached every turn and holds it after (empty_load_n: the open hand's load, N)."""
    holding, rise_n = held(scene, obj, empty_load_n)
    if not holding:
        return Inspection(
            Outcome(False, "not holding the object: nothing to inspect", {"load_rise_n": rise_n}),
            None,
            (),
        )
    grasp_rotation = scene.hand_rotation.copy()
    frontal = scene.fetch.arm.grasp_rotation
    lifted_q = scene.encoders_rad()
    views: list[BandView] = []
    frames: list[np.ndarray] = []
    reason = ""
    for turn in turns_rad:
        scene.hand_rotation = yaw_rotation(turn) @ frontal
        q = solve_pose(scene, np.asarray(INSPECT_POINT_M, float), scene.encoders_rad())
        if q is None:
            reason = f"the inspect pose turned {math.degrees(turn):.0f} deg is out of reach"
            break
        scene.move_arm(q, INSPECT_SPEED_RAD_S)
        look_at_band(scene, obj)
        rgb, depth = scene.rgbd_frame()
        frames.append(rgb)
        views.append(band_view(scene, obj, rgb, depth))
    scene.hand_rotation = grasp_rotation
    scene.move_arm(lifted_q, INSPECT_SPEED_RAD_S)
    scene.look(0.0, HEAD_LOOK_TILT_RAD)
    holding, rise_n = held(scene, obj, empty_load_n)
    readings = {"load_rise_n": rise_n}
    readings.update({f"band_points_{i}": float(v.points) for i, v in enumerate(views)})
    signature = None if reason else Signature(tuple(turns_rad), tuple(views))
    if not holding:
        reason = "the wrist load fell: the object dropped during the inspection"
    # A band too thin to measure (width 0) is a reading, not a failure: the load says held.
    outcome = Outcome(not reason, reason or "inspected", readings)
    return Inspection(outcome, signature, tuple(frames))
