"""A user's own robot, written by the tests: a small MJCF of MuJoCo primitives (a 7-hinge arm,
a camera, two slide fingers with position actuators) and a robot.yaml over it."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

#: Each link: (joint axis, joint range rad, link length m).
LINKS = (
    ("0 0 1", (-2.9, 2.9), 0.10),
    ("0 1 0", (-1.7, 1.7), 0.30),
    ("0 0 1", (-2.9, 2.9), 0.05),
    ("0 1 0", (-3.0, -0.07), 0.30),
    ("0 0 1", (-2.9, 2.9), 0.05),
    ("0 1 0", (-0.02, 3.7), 0.08),
    ("0 0 1", (-2.9, 2.9), 0.05),
)
FINGER_RANGE_M = (0.0, 0.04)
#: The finger servos' gain, N/m, and force range, N: kp times the finger travel is 40 N.
FINGER_KP = 1000.0
FINGER_FORCE_N = 40.0


def arm_mjcf(arm_actuators: bool = True, finger_force_n: float = FINGER_FORCE_N) -> str:
    """The robot's MJCF text: links l1..l7 on hinges j1..j7, a hand with a grasp site and two
    slide fingers, a camera on the base; position actuators a1..a7 (when arm_actuators) and
    grip_left, grip_right."""
    body = ""
    for i, (axis, (low, high), length) in enumerate(LINKS, start=1):
        body += (
            f'<body name="l{i}" pos="0 0 {0.1 if i == 1 else LINKS[i - 2][2]}">'
            f'<joint name="j{i}" axis="{axis}" range="{low} {high}"/>'
            f'<geom name="g{i}" type="capsule" fromto="0 0 0 0 0 {length}" size="0.03"/>'
        )
    hand = (
        f'<body name="hand" pos="0 0 {LINKS[-1][2]}">'
        '<geom name="palm" type="box" size="0.04 0.01 0.02"/>'
        '<site name="grasp" pos="0 0 0.06"/>'
        '<body name="finger_left" pos="0 0.02 0.05">'
        f'<joint name="finger_l" type="slide" axis="0 1 0" range="{FINGER_RANGE_M[0]} '
        f'{FINGER_RANGE_M[1]}"/><geom name="pad_l" type="box" size="0.005 0.005 0.02"/></body>'
        '<body name="finger_right" pos="0 -0.02 0.05">'
        f'<joint name="finger_r" type="slide" axis="0 -1 0" range="{FINGER_RANGE_M[0]} '
        f'{FINGER_RANGE_M[1]}"/><geom name="pad_r" type="box" size="0.005 0.005 0.02"/></body>'
        "</body>"
    )
    arm = "".join(
        f'<position name="a{i}" joint="j{i}" kp="200" kv="10" forcerange="-50 50"/>'
        for i in range(1, 8)
    )
    fingers = "".join(
        f'<position name="grip_{side}" joint="finger_{side[0]}" kp="{FINGER_KP}" '
        f'forcerange="-{finger_force_n} {finger_force_n}"/>'
        for side in ("left", "right")
    )
    return (
        '<mujoco model="user_arm"><compiler angle="radian" autolimits="true"/><worldbody>'
        '<body name="base"><geom name="base_geom" type="cylinder" size="0.06 0.05"/>'
        '<camera name="eye" pos="0.3 0 0.9" xyaxes="0 -1 0 0.7 0 0.7" fovy="45"/>'
        + body
        + hand
        + "</body>" * len(LINKS)
        + "</body></worldbody><actuator>"
        + (arm if arm_actuators else "")
        + fingers
        + "</actuator></mujoco>"
    )


SPEC: dict[str, Any] = {
    "name": "user-arm",
    "description": "a 7-hinge arm of MuJoCo primitives with a two-finger gripper",
    "mjcf": "arm.xml",
    "scene": "attach",
    "base": {"pos_m": [0.0, 0.0, 0.0], "yaw_rad": 0.0},
    "arm": {
        "joints": [f"j{i}" for i in range(1, 8)],
        "actuators": [
            {"name": f"a{i}", "kp": 200.0, "kv": 10.0, "max_torque_nm": 50.0} for i in range(1, 8)
        ],
        "hand_site": "grasp",
        "wrist_body": "l7",
        "bodies": [f"l{i}" for i in range(1, 8)] + ["hand", "finger_left", "finger_right"],
        "collision_geoms": ["palm", "pad_l", "pad_r"],
        "park_q_rad": [0.0, 0.0, 0.0, -0.5, 0.0, 0.5, 0.0],
        "ready_q_rad": [0.0, 0.3, 0.0, -1.5, 0.0, 1.2, 0.0],
        "lift_q_rad": [0.0, -0.3, 0.0, -2.0, 0.0, 1.5, 0.0],
        "grasp_rotation": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    },
    "torso_lift": None,
    "gripper": {
        "joints": ["finger_l", "finger_r"],
        "actuators": ["grip_left", "grip_right"],
        "open_m": 0.04,
        "closed_m": 0.0,
        "max_force_n": 30.0,
    },
    "head": {
        "camera": "eye",
        "pan_joint": None,
        "tilt_joint": None,
        "pivot_m": [0.3, 0.0, 0.9],
        "pan_range_rad": [0.0, 0.0],
        "tilt_range_rad": [0.0, 0.0],
        "zoom_range": [1.0, 1.0],
    },
    "sensors": {
        "wrist_force": {"kind": "force-torque", "site": "grasp"},
        "finger_positions": True,
        "joint_encoders": True,
    },
    "noise": {
        "depth": {
            "model": "axial-quadratic",
            "axial_a_m": 0.001,
            "axial_b_per_m": 0.002,
            "axial_z0_m": 0.4,
            "lateral_px": 0.5,
            "edge_jump_m": 0.02,
            "edge_width_px": 1,
        },
        "rgb_sigma_levels": 1.0,
        "camera_position_sigma_m": 0.001,
        "camera_rotation_sigma_deg": 0.1,
        "joint_encoder_offset_sigma_rad": 0.001,
        "wrist_force_sigma_n": 0.1,
    },
}


def spec() -> dict[str, Any]:
    """A fresh deep copy of the user robot's spec, to break on purpose."""
    return copy.deepcopy(SPEC)


def write_robot(folder: Path, robot: dict[str, Any] | None = None, mjcf: str | None = None) -> Path:
    """robot.yaml (default: SPEC) and arm.xml (default: arm_mjcf()) in folder; the yaml's path."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "arm.xml").write_text(arm_mjcf() if mjcf is None else mjcf, encoding="utf-8")
    path = folder / "robot.yaml"
    path.write_text(yaml.safe_dump(SPEC if robot is None else robot, sort_keys=False), "utf-8")
    return path
