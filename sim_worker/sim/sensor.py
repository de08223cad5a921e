"""Sensor and robot error models of a noise profile: pure numpy over rendered images.

Per frame (a Generator from `frame_generator(seed)`): depth noise (axial σ_z(z), lateral
jitter of the sampling grid, missing pixels at depth discontinuities) and RGB sensor noise.
Per trial (`draw_trial_errors(profile, seed)`): the believed-vs-true head camera pose, the
joint-encoder offsets, the tool's pose jitter on its stand and the lighting gain/offset.

Missing depth reads INVALID_DEPTH_M (0, as a Kinect reports it): the keypoint depth filter
(near > 0) and the funnel (depth > 0) reject it, and the service accepts it in observations,
which NaN is not.

Per-trial draws are standard normals in a fixed layout scaled by the profile's σ, so two
profiles given the same seed draw errors in the same directions (common random numbers), and a
source switched off leaves the others' draws unchanged.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from functools import lru_cache
from statistics import NormalDist
from typing import Any, NamedTuple

import numpy as np

from planner.noise_profile import NoiseProfile
from sim_worker.errors import InvalidArgument
from sim_worker.sim.camera import CameraPose

INVALID_DEPTH_M = 0.0
DEFAULT_JOINT_COUNT = 7

# Second entropy word of each stream, so a trial's seed used elsewhere draws other numbers.
_TRIAL_STREAM = 0x6E6F6973
_FRAME_STREAM = 0x6672616D
_FORCE_STREAM = 0x666F7263
_QUANTILE_BINS = 1 << 16
_FLOAT32_EXACT_INT = 1 << 24  # float32 holds every integer up to this exactly


@dataclass(frozen=True, slots=True)
class TrialErrors:
    """One trial's draws. The believed camera pose is the true one moved by
    camera_position_error_m (3,) world m and turned by the rotation vector
    camera_rotation_error_rad (3,) about the optical axes; an encoder reads the true joint angle
    plus joint_encoder_offsets_rad (n,); the tool sits tool_xy_jitter_m (2,) m and
    tool_yaw_jitter_rad from its nominal pose; the image is lighting_gain · rgb +
    lighting_offset_levels."""

    seed: int
    camera_position_error_m: tuple[float, float, float]
    camera_rotation_error_rad: tuple[float, float, float]
    joint_encoder_offsets_rad: tuple[float, ...]
    tool_xy_jitter_m: tuple[float, float]
    tool_yaw_jitter_rad: float
    lighting_gain: float
    lighting_offset_levels: float

    def to_body(self) -> dict[str, Any]:
        """JSON-ready record of the draws (lists of floats)."""
        return {
            "seed": self.seed,
            "camera_position_error_m": list(self.camera_position_error_m),
            "camera_rotation_error_rad": list(self.camera_rotation_error_rad),
            "joint_encoder_offsets_rad": list(self.joint_encoder_offsets_rad),
            "tool_xy_jitter_m": list(self.tool_xy_jitter_m),
            "tool_yaw_jitter_rad": self.tool_yaw_jitter_rad,
            "lighting_gain": self.lighting_gain,
            "lighting_offset_levels": self.lighting_offset_levels,
        }


@lru_cache(maxsize=1)
def _normal_quantiles() -> np.ndarray:
    # Inverse-CDF table at the centres of 2^16 equal-probability bins (tails cut at 4.3 σ):
    # sampling by table lookup is several times faster than Generator.standard_normal.
    dist = NormalDist()
    return np.array(
        [dist.inv_cdf((k + 0.5) / _QUANTILE_BINS) for k in range(_QUANTILE_BINS)], np.float32
    )


def uniform_uint16(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Uniform 16-bit integers (shape), exactly `rng.integers(0, 2**16, shape, dtype=uint16)`.

    That call fills the array from 32-bit draws, low half first, and PCG64 makes its 32-bit
    draws from 64-bit outputs the same way; so when no 32-bit half is buffered and the count is
    a multiple of 4, the raw 64-bit outputs viewed as uint16 are the same numbers, 3x faster."""
    count = math.prod(shape)
    bits = rng.bit_generator
    if (
        count % 4 == 0
        and sys.byteorder == "little"
        and isinstance(bits, np.random.PCG64)
        and not bits.state["has_uint32"]
    ):
        return bits.random_raw(count // 4).view(np.uint16).reshape(shape)
    return rng.integers(0, _QUANTILE_BINS, shape, dtype=np.uint16)


def standard_normal_f32(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal draws (shape) float32 by inverse-CDF lookup of 16-bit uniforms."""
    return np.take(_normal_quantiles(), uniform_uint16(rng, shape))


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InvalidArgument("seed", seed, "a whole number >= 0")
    return int(seed)


def frame_generator(seed: int) -> np.random.Generator:
    """The per-frame noise stream of a trial: independent of its per-trial draws."""
    return np.random.default_rng([_check_seed(seed), _FRAME_STREAM])


def force_generator(seed: int) -> np.random.Generator:
    """The forearm load cell's per-reading noise stream of a trial: independent of its frames
    and its per-trial draws."""
    return np.random.default_rng([_check_seed(seed), _FORCE_STREAM])


def noisy_force_n(force_n: np.ndarray, sigma_n: float, rng: np.random.Generator) -> np.ndarray:
    """One load-cell reading (3,) N: the true force plus N(0, sigma_n²) per axis (the true
    force itself, drawing nothing, when sigma_n is 0)."""
    force = np.asarray(force_n, np.float64).reshape(3)
    if sigma_n <= 0.0:
        return force.copy()
    return force + sigma_n * rng.standard_normal(3)


def draw_trial_errors(
    profile: NoiseProfile, seed: int, joint_count: int = DEFAULT_JOINT_COUNT
) -> TrialErrors:
    """The per-trial draws of `profile` for the trial seeded `seed` (reproducible)."""
    seed = _check_seed(seed)
    if isinstance(joint_count, bool) or not isinstance(joint_count, int) or joint_count < 0:
        raise InvalidArgument("joint_count", joint_count, "a whole number >= 0")
    # Fixed layout; the joints last so that joint_count leaves the other draws unchanged.
    z = np.random.default_rng([seed, _TRIAL_STREAM]).standard_normal(11 + joint_count)
    p = profile
    cam_pos = p.camera_position_sigma_m * z[0:3]
    cam_rot = p.camera_rotation_sigma_rad * z[3:6]
    tool_xy = p.tool_position_jitter_m * z[6:8]
    gain = max(0.0, 1.0 + p.lighting_gain_sigma * float(z[9]))
    return TrialErrors(
        seed=seed,
        camera_position_error_m=(float(cam_pos[0]), float(cam_pos[1]), float(cam_pos[2])),
        camera_rotation_error_rad=(float(cam_rot[0]), float(cam_rot[1]), float(cam_rot[2])),
        joint_encoder_offsets_rad=tuple(
            float(v) for v in p.joint_encoder_offset_sigma_rad * z[11:]
        ),
        tool_xy_jitter_m=(float(tool_xy[0]), float(tool_xy[1])),
        tool_yaw_jitter_rad=float(p.tool_yaw_jitter_rad * z[8]),
        lighting_gain=gain,
        lighting_offset_levels=float(p.lighting_offset_sigma_levels * z[10]),
    )


def rotation_from_rotvec(rotvec_rad: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a rotation vector (3,) rad (Rodrigues' formula)."""
    r = np.asarray(rotvec_rad, np.float64).reshape(3)
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return np.eye(3)
    k = r / angle
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * skew + (1.0 - np.cos(angle)) * (skew @ skew)


def believed_camera_pose(true_pose: CameraPose, errors: TrialErrors) -> CameraPose:
    """The head camera pose the robot believes: the true one with the trial's error applied."""
    return CameraPose(
        position_m=np.asarray(true_pose.position_m, np.float64)
        + np.asarray(errors.camera_position_error_m),
        rotation=np.asarray(true_pose.rotation, np.float64)
        @ rotation_from_rotvec(np.asarray(errors.camera_rotation_error_rad)),
    )


def axial_sigma_m(depth_m: np.ndarray, profile: NoiseProfile) -> np.ndarray:
    """Axial σ (same shape as depth_m) m: scale · (a + b · (z − z0)²) (Nguyen et al. 2012)."""
    z = np.asarray(depth_m, np.float32)
    # in place, in the order scale · (a + (b · dz) · dz): each temporary image costs page faults
    sigma = z - np.float32(profile.depth_axial_z0_m)
    dz = sigma.copy()
    sigma *= np.float32(profile.depth_axial_b_per_m)
    sigma *= dz
    sigma += np.float32(profile.depth_axial_a_m)
    sigma *= np.float32(profile.depth_sigma_scale)
    return sigma


def depth_edge_mask(depth_m: np.ndarray, jump_m: float, width_px: int) -> np.ndarray:
    """(H, W) bool: pixels within width_px (4-neighbour steps) of a neighbour pair whose
    depths differ by more than jump_m; both pixels of such a pair are the first step."""
    d = np.asarray(depth_m, np.float32)
    mask = np.zeros(d.shape, bool)
    if width_px <= 0:
        return mask
    jump_x = np.abs(np.diff(d, axis=1)) > jump_m  # (H, W-1)
    jump_y = np.abs(np.diff(d, axis=0)) > jump_m  # (H-1, W)
    mask[:, :-1] |= jump_x
    mask[:, 1:] |= jump_x
    mask[:-1, :] |= jump_y
    mask[1:, :] |= jump_y
    for _ in range(width_px - 1):
        grown = mask.copy()
        grown[:, :-1] |= mask[:, 1:]
        grown[:, 1:] |= mask[:, :-1]
        grown[:-1, :] |= mask[1:, :]
        grown[1:, :] |= mask[:-1, :]
        mask = grown
    return mask


class Resampled(NamedTuple):
    """A jittered depth image (H, W) float32 m, and per sample the min and max (H, W) of the
    four pixels it was interpolated from (the pixel itself when there is no jitter)."""

    depth_m: np.ndarray
    corner_min_m: np.ndarray
    corner_max_m: np.ndarray


def jitter_sampling_grid(
    depth_m: np.ndarray, lateral_px: float, rng: np.random.Generator
) -> Resampled:
    """Depth (H, W) float32 resampled bilinearly at each pixel moved by N(0, lateral_px²) per
    image axis (clamped to the image): the lateral noise of a structured-light sensor."""
    d = np.asarray(depth_m, np.float32)
    if lateral_px <= 0.0:
        return Resampled(d.copy(), d, d)
    h, w = d.shape
    # In place where possible: each (H, W) temporary costs page faults as well as arithmetic.
    grid = standard_normal_f32(rng, (2, h, w))
    grid *= np.float32(lateral_px)
    u, v = grid[0], grid[1]
    u += np.arange(w, dtype=np.float32)[None, :]
    v += np.arange(h, dtype=np.float32)[:, None]
    np.clip(u, 0.0, w - 1.0, out=u)
    np.clip(v, 0.0, h - 1.0, out=v)
    # Corner and fractions in float32, all exact (u >= 0: floor is the integer part); the flat
    # index as intp, which np.take would otherwise convert to on each of its four calls.
    u0 = np.floor(u)
    np.minimum(u0, np.float32(max(w - 2, 0)), out=u0)
    v0 = np.floor(v)
    np.minimum(v0, np.float32(max(h - 2, 0)), out=v0)
    u -= u0  # now the fractional parts
    v -= v0
    if h * w <= _FLOAT32_EXACT_INT:
        v0 *= np.float32(w)
        v0 += u0
        index = v0.astype(np.intp)
    else:
        index = v0.astype(np.intp)
        index *= w
        index += u0.astype(np.intp)
    # Flat indices of the four corners; a 1-pixel-wide image repeats its one column or row.
    flat = d.ravel()
    du = 1 if w > 1 else 0
    dv = w if h > 1 else 0
    d00 = np.take(flat, index)
    index += dv
    d10 = np.take(flat, index)
    index += du - dv
    d01 = np.take(flat, index)
    index += dv
    d11 = np.take(flat, index)
    hi = np.maximum(d00, d01)
    np.maximum(hi, d10, out=hi)
    np.maximum(hi, d11, out=hi)
    lo = np.minimum(d00, d01)
    np.minimum(lo, d10, out=lo)
    np.minimum(lo, d11, out=lo)
    d01 -= d00  # top row: d00 + fu (d01 - d00)
    d01 *= u
    d01 += d00
    d11 -= d10  # bottom row
    d11 *= u
    d11 += d10
    d11 -= d01  # between the rows
    d11 *= v
    d11 += d01
    return Resampled(d11, lo, hi)


def apply_depth_noise(
    depth_m: np.ndarray, profile: NoiseProfile, rng: np.random.Generator
) -> np.ndarray:
    """A noisy copy (H, W) float32 m of a z-depth image: lateral jitter, then axial noise
    σ_z(z), then INVALID_DEPTH_M wherever the true depth is missing (<= 0 or not finite) and,
    when depth_edge_width_px > 0, within that many pixels of a discontinuity of the true depth
    and wherever a jittered sample was interpolated across one."""
    d = np.asarray(depth_m, np.float32)
    if d.ndim != 2:
        raise InvalidArgument("depth_m.shape", d.shape, "(H, W) metres")
    missing = ~np.isfinite(d) | (d <= 0.0)
    clean = np.where(missing, np.float32(0.0), d)
    out, corner_min, corner_max = jitter_sampling_grid(clean, profile.depth_lateral_px, rng)
    if profile.depth_sigma_scale > 0.0:
        noise = axial_sigma_m(out, profile)
        noise *= standard_normal_f32(rng, out.shape)
        out += noise
    if profile.depth_edge_width_px > 0:
        jump = np.float32(profile.depth_edge_jump_m)
        missing |= (corner_max - corner_min) > jump
        missing |= depth_edge_mask(clean, profile.depth_edge_jump_m, profile.depth_edge_width_px)
    elif missing.any():
        # Without the edge band a sample next to a hole would mix its depth with 0.
        missing |= corner_min <= np.float32(0.0)
    out[missing] = INVALID_DEPTH_M
    # Noise cannot put a surface behind the camera.
    np.maximum(out, np.float32(INVALID_DEPTH_M), out=out)
    return out


def apply_rgb_noise(
    rgb: np.ndarray,
    sigma_levels: float,
    rng: np.random.Generator,
    gain: float = 1.0,
    offset_levels: float = 0.0,
) -> np.ndarray:
    """A noisy copy (H, W, 3) uint8 of rgb: gain · rgb + offset + N(0, sigma_levels²) per
    channel, rounded and clipped to [0, 255]."""
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InvalidArgument("rgb", f"{image.dtype} {image.shape}", "(H, W, 3) uint8")
    if sigma_levels <= 0.0 and gain == 1.0 and offset_levels == 0.0:
        return image.copy()
    out = image.astype(np.float32)
    if gain != 1.0:
        out *= np.float32(gain)
    if sigma_levels > 0.0:
        noise = standard_normal_f32(rng, out.shape)
        noise *= np.float32(sigma_levels)
        out += noise
    out += np.float32(offset_levels + 0.5)  # + 0.5: round to nearest on the uint8 cast
    np.clip(out, 0.0, 255.0, out=out)
    return out.astype(np.uint8)


def noisy_frame(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    profile: NoiseProfile,
    errors: TrialErrors,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """One rendered frame as the sensor reports it: (rgb (H, W, 3) uint8, depth (H, W) float32
    m), with the trial's lighting and fresh per-frame noise from rng."""
    noisy_depth = apply_depth_noise(depth_m, profile, rng)
    noisy_rgb = apply_rgb_noise(
        rgb, profile.rgb_sigma_levels, rng, errors.lighting_gain, errors.lighting_offset_levels
    )
    return noisy_rgb, noisy_depth
