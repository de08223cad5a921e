"""The Observation of an aspect and its conversion to and from the contract's body
(planner.contract.ObservationIn: keypoints [x_px, y_px, size_px, angle_deg, response, octave],
descriptors uint8 (N, 32) orb or float32 (N, 128) sift little-endian, an RGB PNG (H, W, 3),
depth float32 (H, W) metres little-endian, all base64).

hand_pose_truth is the ground-truth hand grasp site minus the screwdriver handle site (world
axes, metres): for evaluation, never for control.
"""

from __future__ import annotations

import base64
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from pydantic import ValidationError

from planner.contract import HandPose, ObservationIn, ObservationOut
from planner.contract import Intrinsics as ContractIntrinsics
from sim_worker.errors import InvalidArgument
from sim_worker.sim.camera import Intrinsics
from sim_worker.vision.keypoints import Keypoints, descriptor_shape, detect


@dataclass(frozen=True, slots=True)
class Observation:
    """Everything the robot sensed at one moment.

    rgb (H, W, 3) uint8; depth_m (H, W) float32 z-depth metres; keypoints (the depth-filtered
    ones, with descriptors); joint_positions (7,) rad or None; hand_pose_truth_m (3,) m or None.
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    intrinsics: Intrinsics
    keypoints: Keypoints
    joint_positions: np.ndarray | None = None
    hand_pose_truth_m: np.ndarray | None = None

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    def to_contract(self) -> ObservationIn:
        """The contract's observation body (`PUT /models/{id}/aspects/{aspect}/observation`)."""
        kps = self.keypoints
        truth = self.hand_pose_truth_m
        return ObservationIn(
            width=self.width,
            height=self.height,
            intrinsics=ContractIntrinsics(**self.intrinsics.as_dict()),
            descriptor_kind=kps.kind,  # type: ignore[arg-type]  # a DESCRIPTOR_KINDS member
            keypoints=kps.rows().tolist(),
            descriptors_b64=_b64(
                np.ascontiguousarray(kps.descriptors)
                .astype(descriptor_shape(kps.kind)[1].newbyteorder("<"), copy=False)
                .tobytes()
            ),
            rgb_png_b64=_b64(rgb_png(self.rgb)),
            depth_b64=_b64(np.ascontiguousarray(self.depth_m, "<f4").tobytes()),
            joint_positions=None
            if self.joint_positions is None
            else [float(v) for v in self.joint_positions],
            hand_pose_truth=None
            if truth is None
            else HandPose(x_m=float(truth[0]), y_m=float(truth[1]), z_m=float(truth[2])),
        )

    def to_body(self) -> dict[str, Any]:
        """The contract's observation body as JSON."""
        return self.to_contract().model_dump(mode="json")

    @classmethod
    def from_body(cls, body: ObservationIn | ObservationOut | Mapping[str, Any]) -> Observation:
        """Parse a contract observation body; the model checks the fields, this the contents
        (buffer sizes, image shape). InvalidArgument names the field."""
        obs = _validated(body)
        width, height = obs.width, obs.height
        i = obs.intrinsics
        intr = Intrinsics(fx=i.fx, fy=i.fy, cx=i.cx, cy=i.cy, width=width, height=height)
        kind = str(obs.descriptor_kind)
        rows = np.asarray(obs.keypoints, np.float64)
        if rows.size == 0:
            rows = rows.reshape(0, 6)
        n = rows.shape[0]
        cols, dtype = descriptor_shape(kind)
        raw = _unb64(obs.descriptors_b64, "descriptors_b64")
        if len(raw) != n * cols * dtype.itemsize:
            raise InvalidArgument(
                "descriptors_b64", f"{len(raw)} bytes", f"{n} x {cols} {dtype.name} values"
            )
        descriptors = np.frombuffer(raw, dtype.newbyteorder("<")).astype(dtype).reshape(n, cols)
        rgb = rgb_from_png(_unb64(obs.rgb_png_b64, "rgb_png_b64"))
        if rgb.shape != (height, width, 3):
            raise InvalidArgument("rgb_png_b64", f"image {rgb.shape}", f"({height}, {width}, 3)")
        raw_depth = _unb64(obs.depth_b64, "depth_b64")
        if len(raw_depth) != width * height * 4:
            raise InvalidArgument(
                "depth_b64", f"{len(raw_depth)} bytes", f"{height} x {width} float32"
            )
        depth = np.frombuffer(raw_depth, "<f4").astype(np.float32).reshape(height, width)
        xy = rows[:, :2].astype(np.float32)
        c = np.clip(np.rint(xy[:, 0]).astype(int), 0, width - 1)
        r = np.clip(np.rint(xy[:, 1]).astype(int), 0, height - 1)
        keypoints = Keypoints(
            kind=kind,
            xy_px=xy,
            size_px=rows[:, 2].astype(np.float32),
            angle_deg=rows[:, 3].astype(np.float32),
            response=rows[:, 4].astype(np.float32),
            octave=rows[:, 5].astype(np.int32),
            depth_m=depth[r, c].astype(np.float32),
            descriptors=descriptors,
        )
        joints = None if obs.joint_positions is None else np.asarray(obs.joint_positions, float)
        t = obs.hand_pose_truth
        truth_m = None if t is None else np.array([t.x_m, t.y_m, t.z_m])
        return cls(rgb, depth, intr, keypoints, joints, truth_m)


def observe(
    scene: Any,
    kind: str = "orb",
    max_features: int = 500,
    with_truth: bool = True,
) -> Observation:
    """Render the head camera of a Scene and detect depth-filtered keypoints."""
    rgb, depth = scene.render_rgbd()
    kps = detect(rgb, depth, kind, max_features, background_depth_m=scene.table_depth_m())
    return Observation(
        rgb=rgb,
        depth_m=depth,
        intrinsics=scene.intrinsics,
        keypoints=kps,
        joint_positions=scene.joint_positions(),
        hand_pose_truth_m=scene.hand_relative_to_tool_m() if with_truth else None,
    )


def rgb_png(rgb: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 RGB image."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover
        raise InvalidArgument("rgb", rgb.shape, "an (H, W, 3) uint8 image")
    return bytes(buf.tobytes())


def rgb_from_png(data: bytes) -> np.ndarray:
    """(H, W, 3) uint8 RGB from PNG bytes."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise InvalidArgument("rgb_png_b64", f"{len(data)} bytes", "a PNG image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def _validated(body: ObservationIn | ObservationOut | Mapping[str, Any]) -> ObservationIn:
    """The body as the contract's model; a field it refuses raises InvalidArgument naming it."""
    if isinstance(body, ObservationIn):
        return body
    raw = body.model_dump() if isinstance(body, ObservationOut) else dict(body)
    try:
        return ObservationIn.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(p) for p in first["loc"]) or "(body)"
        shown = first.get("input")
        raise InvalidArgument(field, str(shown)[:40], first["msg"]) from None


def _unb64(value: str, key: str) -> bytes:
    try:
        return base64.b64decode(value, validate=True)
    except (ValueError, TypeError) as exc:
        raise InvalidArgument(key, f"{str(value)[:20]}...", "base64 text") from exc
