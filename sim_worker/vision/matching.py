"""Descriptor matching of the current keypoints to a target aspect's keypoints (OpenCV).

One `Matcher` per process and descriptor kind: the cv2.BFMatcher is created once (Hamming norm for
ORB's binary descriptors, L2 for SIFT) and reused for every frame.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from sim_worker.errors import InvalidArgument, UnknownChoice

DESCRIPTOR_KINDS = ("orb", "sift")

# Hamming distance (bits of 256) above which an ORB cross-checked match is rejected as chance.
ORB_MAX_HAMMING = 64.0


class Matches(NamedTuple):
    """Aligned index arrays: current keypoint current_index[k] matches target_index[k]."""

    current_index: np.ndarray  # (M,) int64 into the current keypoints
    target_index: np.ndarray  # (M,) int64 into the target keypoints
    distance: np.ndarray  # (M,) float32 descriptor distance (bits for ORB, L2 for SIFT)


def empty_matches() -> Matches:
    """No matches."""
    return Matches(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float32))


class Matcher:
    """A brute-force matcher created once.

    method "crosscheck" keeps mutual nearest neighbours (one cv2 call per frame, fastest);
    "ratio" keeps Lowe's ratio test best / second-best < `ratio`.
    """

    def __init__(
        self,
        kind: str = "orb",
        method: str = "crosscheck",
        ratio: float = 0.8,
        max_distance: float | None = None,
    ) -> None:
        if kind not in DESCRIPTOR_KINDS:
            raise UnknownChoice("descriptor_kind", kind, DESCRIPTOR_KINDS)
        if method not in ("crosscheck", "ratio"):
            raise UnknownChoice("matching.method", method, ("crosscheck", "ratio"))
        if not 0.0 < ratio <= 1.0:
            raise InvalidArgument("matching.ratio", ratio, "a number in (0, 1]")
        self.kind = kind
        self.method = method
        self.ratio = ratio
        self.max_distance = (
            max_distance
            if max_distance is not None
            else (ORB_MAX_HAMMING if kind == "orb" else None)
        )
        norm = cv2.NORM_HAMMING if kind == "orb" else cv2.NORM_L2
        self._norm = norm
        # BFMatcher's choice: integer distances for Hamming, float for L2
        self._distance_type = cv2.CV_32S if kind == "orb" else cv2.CV_32F
        self._matcher = cv2.BFMatcher(norm, crossCheck=(method == "crosscheck"))

    def _check(self, descriptors: np.ndarray, name: str) -> np.ndarray:
        dtype = np.uint8 if self.kind == "orb" else np.float32
        width = 32 if self.kind == "orb" else 128
        arr = np.ascontiguousarray(descriptors)
        if arr.size == 0:
            return arr.reshape(0, width).astype(dtype)
        if arr.ndim != 2 or arr.shape[1] != width or arr.dtype != dtype:
            raise InvalidArgument(
                name,
                f"{arr.dtype} {arr.shape}",
                f"{np.dtype(dtype).name} (N, {width}) for {self.kind}",
            )
        return arr

    def match(self, current_descriptors: np.ndarray, target_descriptors: np.ndarray) -> Matches:
        """Match current (N, d) to target (T, d) descriptors; each target keypoint used once."""
        cur = self._check(current_descriptors, "current_descriptors")
        tgt = self._check(target_descriptors, "target_descriptors")
        if cur.shape[0] == 0 or tgt.shape[0] == 0:
            return empty_matches()
        if self.method == "crosscheck":
            found = self._matcher.match(cur, tgt)
            q = np.fromiter((m.queryIdx for m in found), np.int64, len(found))
            t = np.fromiter((m.trainIdx for m in found), np.int64, len(found))
            d = np.fromiter((m.distance for m in found), np.float32, len(found))
        else:
            if tgt.shape[0] < 2:
                return empty_matches()
            # the two nearest per current keypoint as arrays: what BFMatcher.knnMatch computes
            # (it calls batchDistance so), without a DMatch object per neighbour
            dist, nearest = cv2.batchDistance(
                cur, tgt, self._distance_type, normType=self._norm, K=2
            )
            best = dist[:, 0].astype(np.float64)
            good = best < self.ratio * dist[:, 1].astype(np.float64)
            q = np.flatnonzero(good).astype(np.int64)
            t = nearest[good, 0].astype(np.int64)
            d = best[good].astype(np.float32)
            # the ratio test alone lets two current keypoints claim one target keypoint
            order = np.argsort(d, kind="stable")
            _, first = np.unique(t[order], return_index=True)
            keep = np.sort(order[first])
            q, t, d = q[keep], t[keep], d[keep]
        if self.max_distance is not None:
            ok = d <= self.max_distance
            q, t, d = q[ok], t[ok], d[ok]
        return Matches(q, t, d)
