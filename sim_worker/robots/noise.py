"""Which noise parameters belong to the robot, and a noise profile with the robot's own.

A NoiseProfile (planner/noise_profile.py) holds every error source of a trial. Those of the
robot's sensors (its depth camera's model, its RGB sensor noise, its camera calibration, its
joint encoders, its wrist load cell) come from its spec's `noise`; the world's (lighting, the
tool's placement jitter) and the profile's switches (depth_sigma_scale) stay the profile's.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from planner.noise_profile import NoiseProfile
from sim_worker.robots.spec import NoiseSpec

#: Shape parameters of the depth model: the robot's in every profile (ideal keeps them too, so
#: one override of depth_sigma_scale turns the model on).
ROBOT_SHAPE_PARAMETERS = (
    "depth_axial_a_m",
    "depth_axial_b_per_m",
    "depth_axial_z0_m",
    "depth_edge_jump_m",
)
#: Magnitudes of the robot's error sources: the robot's where the profile has the source on,
#: 0 where it has it off (the ideal profile).
ROBOT_MAGNITUDES = (
    "depth_lateral_px",
    "depth_edge_width_px",
    "rgb_sigma_levels",
    "camera_position_sigma_m",
    "camera_rotation_sigma_rad",
    "joint_encoder_offset_sigma_rad",
    "wrist_force_sigma_n",
)


def robot_noise_values(noise: NoiseSpec) -> dict[str, Any]:
    """The robot's noise parameters under the NoiseProfile's names and units."""
    depth = noise.depth
    return {
        "depth_axial_a_m": depth.axial_a_m,
        "depth_axial_b_per_m": depth.axial_b_per_m,
        "depth_axial_z0_m": depth.axial_z0_m,
        "depth_edge_jump_m": depth.edge_jump_m,
        "depth_lateral_px": depth.lateral_px,
        "depth_edge_width_px": depth.edge_width_px,
        "rgb_sigma_levels": noise.rgb_sigma_levels,
        "camera_position_sigma_m": noise.camera_position_sigma_m,
        "camera_rotation_sigma_rad": noise.camera_rotation_sigma_rad,
        "joint_encoder_offset_sigma_rad": noise.joint_encoder_offset_sigma_rad,
        "wrist_force_sigma_n": noise.wrist_force_sigma_n,
    }


def robot_noise_profile(base: NoiseProfile, noise: NoiseSpec) -> NoiseProfile:
    """`base` with the robot's parameters: its depth model's shape always, each of its error
    magnitudes where base has that source on (non-zero); every other parameter is base's."""
    values = robot_noise_values(noise)
    changes = {key: values[key] for key in ROBOT_SHAPE_PARAMETERS}
    changes.update({key: values[key] for key in ROBOT_MAGNITUDES if getattr(base, key) != 0})
    return replace(base, **changes)
