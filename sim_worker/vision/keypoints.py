"""Keypoints with descriptors from the head camera, with the paper's depth filter.

The paper uses SURF (Fast-Hessian + SURF descriptors); SURF is non-free and absent from
OpenCV's free build, so ORB (binary, (N, 32) uint8) and SIFT ((N, 128) float32) are offered.

Depth filter: a keypoint is kept when its depth lies in depth_range_m and, when a background
depth image is given, when it is nearer than the background along its pixel ray by margin_m.
The background is the table plane's depth per pixel computed from the head camera's pose
(`Scene.table_depth_m`): the table height and the head pose are things the robot knows, the test
is exact for a plane (no empty-table render to keep in sync with object offsets), and it rejects
the table and everything beyond it (floor) at once. The same foreground test is also given to
the detector as a mask, so the feature budget goes to the hand and the tool, not the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import cv2
import numpy as np

from sim_worker.errors import InvalidArgument, UnknownChoice

DescriptorKind = Literal["orb", "sift"]
DESCRIPTOR_KINDS: tuple[str, ...] = ("orb", "sift")
DEFAULT_MAX_FEATURES = 500
DEFAULT_DEPTH_RANGE_M = (0.2, 2.0)
DEFAULT_MARGIN_M = 0.008

# ORB at 320x240: parts are 10-60 px across, so a 31 px patch (OpenCV's default) loses most of
# them to the border test; 19 px keeps the descriptor informative and the parts detectable.
ORB_PATCH_PX = 19
ORB_FAST_THRESHOLD = 12


@dataclass(frozen=True, slots=True)
class Keypoints:
    """N keypoints. xy_px (N, 2) float32; size_px, angle_deg, response, depth_m (N,) float32;
    octave (N,) int32; descriptors (N, 32) uint8 for orb or (N, 128) float32 for sift."""

    kind: str
    xy_px: np.ndarray
    size_px: np.ndarray
    angle_deg: np.ndarray
    response: np.ndarray
    octave: np.ndarray
    depth_m: np.ndarray
    descriptors: np.ndarray

    def __len__(self) -> int:
        return int(self.xy_px.shape[0])

    def rows(self) -> np.ndarray:
        """(N, 6) float64 rows [x_px, y_px, size_px, angle_deg, response, octave] (contract)."""
        return np.column_stack(
            [self.xy_px, self.size_px, self.angle_deg, self.response, self.octave]
        ).astype(np.float64)

    def subset(self, index: np.ndarray) -> Keypoints:
        """The keypoints selected by a boolean mask or index array."""
        return Keypoints(
            kind=self.kind,
            xy_px=self.xy_px[index],
            size_px=self.size_px[index],
            angle_deg=self.angle_deg[index],
            response=self.response[index],
            octave=self.octave[index],
            depth_m=self.depth_m[index],
            descriptors=self.descriptors[index],
        )


def descriptor_shape(kind: str) -> tuple[int, np.dtype]:
    """Columns and dtype of one descriptor row for `kind`."""
    if kind == "orb":
        return 32, np.dtype(np.uint8)
    if kind == "sift":
        return 128, np.dtype(np.float32)
    raise _unknown_kind(kind)


def _unknown_kind(kind: str) -> UnknownChoice:
    hint = ""
    if kind.lower() == "surf":
        hint = "SURF, the paper's detector, is non-free and not in OpenCV's free build"
    return UnknownChoice("kind", kind, DESCRIPTOR_KINDS, hint)


@lru_cache(maxsize=8)
def detector(kind: str, max_features: int) -> cv2.Feature2D:
    """The cv2 detector for (kind, max_features), created once per process and reused."""
    if kind == "orb":
        return cv2.ORB.create(
            nfeatures=max_features,
            scaleFactor=1.2,
            nlevels=6,
            edgeThreshold=ORB_PATCH_PX,
            patchSize=ORB_PATCH_PX,
            fastThreshold=ORB_FAST_THRESHOLD,
        )
    if kind == "sift":
        return cv2.SIFT.create(nfeatures=max_features)
    raise _unknown_kind(kind)


def empty_keypoints(kind: str) -> Keypoints:
    cols, dtype = descriptor_shape(kind)
    f = np.zeros(0, np.float32)
    return Keypoints(
        kind, np.zeros((0, 2), np.float32), f, f, f, np.zeros(0, np.int32), f,
        np.zeros((0, cols), dtype),
    )  # fmt: skip


def foreground_mask(
    depth_m: np.ndarray,
    depth_range_m: tuple[float, float] = DEFAULT_DEPTH_RANGE_M,
    background_depth_m: np.ndarray | None = None,
    margin_m: float = DEFAULT_MARGIN_M,
) -> np.ndarray:
    """(H, W) bool: pixels inside depth_range_m and nearer than the background by margin_m."""
    near, far = depth_range_m
    keep = (depth_m > near) & (depth_m < far)
    if background_depth_m is not None:
        keep &= depth_m < background_depth_m - margin_m
    return keep


def detect(
    rgb: np.ndarray,
    depth: np.ndarray,
    kind: str = "orb",
    max_features: int = DEFAULT_MAX_FEATURES,
    depth_range_m: tuple[float, float] = DEFAULT_DEPTH_RANGE_M,
    background_depth_m: np.ndarray | None = None,
    margin_m: float = DEFAULT_MARGIN_M,
) -> Keypoints:
    """Detect and describe keypoints in rgb (H, W, 3) uint8, keeping the foreground only.

    depth: (H, W) float32 z-depth, metres. background_depth_m: (H, W) depth of the background
    (the table plane, `Scene.table_depth_m()`), or None to filter by depth_range_m alone.
    """
    if kind not in DESCRIPTOR_KINDS:
        raise _unknown_kind(kind)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InvalidArgument("rgb", f"{rgb.dtype} {rgb.shape}", "(H, W, 3) uint8")
    if depth.shape != rgb.shape[:2]:
        raise InvalidArgument("depth.shape", depth.shape, f"{rgb.shape[:2]} (the rgb's H, W)")
    if not 0.0 <= depth_range_m[0] < depth_range_m[1]:
        raise InvalidArgument("depth_range_m", depth_range_m, "(near, far) with 0 <= near < far")
    if background_depth_m is not None and background_depth_m.shape != depth.shape:
        raise InvalidArgument(
            "background_depth_m.shape", background_depth_m.shape, f"{depth.shape}"
        )
    keep = foreground_mask(depth, depth_range_m, background_depth_m, margin_m)
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    cv_kps, desc = detector(kind, int(max_features)).detectAndCompute(
        gray, keep.astype(np.uint8) * 255
    )
    if not cv_kps or desc is None:
        return empty_keypoints(kind)
    xy = np.asarray(cv2.KeyPoint.convert(cv_kps), np.float32).reshape(-1, 2)
    h, w = depth.shape
    cols = np.clip(np.rint(xy[:, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.rint(xy[:, 1]).astype(int), 0, h - 1)
    # The detector's mask tests the keypoint's own pixel only at full resolution; re-test the
    # rounded centre so no keypoint carries a table or background depth.
    inside = keep[rows, cols]
    _, dtype = descriptor_shape(kind)
    kps = Keypoints(
        kind=kind,
        xy_px=xy,
        size_px=np.array([k.size for k in cv_kps], np.float32),
        angle_deg=np.array([k.angle for k in cv_kps], np.float32),
        response=np.array([k.response for k in cv_kps], np.float32),
        octave=np.array([k.octave for k in cv_kps], np.int32),
        depth_m=depth[rows, cols].astype(np.float32),
        descriptors=np.ascontiguousarray(desc, dtype=dtype),
    )
    return kps.subset(inside)
