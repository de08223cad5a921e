"""Request bodies and database probes shared by the service tests."""

from __future__ import annotations

import base64
import copy
import io
from typing import Any

import numpy as np
from PIL import Image
from sqlalchemy import Table, create_engine, func, select

from planner.contract import SCREWDRIVER_EXAMPLE


def screwdriver(name: str = "screwdriver") -> dict[str, Any]:
    body = copy.deepcopy(SCREWDRIVER_EXAMPLE)
    body["name"] = name
    return body


#: A robot with a gripper: every action kind.
GRIPPER_ROBOT: dict[str, Any] = {
    "name": "fetch",
    "actions": ["slide", "funnel", "grasp", "lift", "inspect", "place"],
}


def grasping(name: str = "screwdriver-grasp", successes: int = 0) -> dict[str, Any]:
    """The screwdriver on a robot with a gripper, past pregrasp: grasp, lift, place; the
    gripper edges have `successes` learned successes each."""
    body = screwdriver(name)
    body["robot"] = copy.deepcopy(GRIPPER_ROBOT)
    for aspect in ("grasped", "lifted", "placed"):
        body["aspects"].append(
            {"name": aspect, "epsilon_radius_m": 0.002, "roa_radius_m": 0.0, "appearance": aspect}
        )
    body["actions"] += [
        {"name": "grasp-handle", "kind": "grasp", "controller": "grasp"},
        {"name": "lift-tool", "kind": "lift", "parameters": {"height_m": 0.1}, "cost_s": 6.5},
        {"name": "place-tool", "kind": "place"},
    ]
    for source, target, action in (
        ("pregrasp", "grasped", "grasp-handle"),
        ("grasped", "lifted", "lift-tool"),
        ("lifted", "placed", "place-tool"),
    ):
        body["edges"].append(
            {
                "source": source,
                "target": target,
                "action": action,
                "error_bound_m": 0.002,
                "successes": successes,
                "failures": 0,
            }
        )
    return body


def grasp_result() -> dict[str, Any]:
    """Every field of a trial result's `grasp`, each set."""
    return {
        "grasped": True,
        "lifted": True,
        "lift_height_cm": 10.0,
        "slip_cm": 0.02,
        "placed": True,
        "place_tilt_deg": 1.5,
        "dropped": False,
        "max_grip_force_n": 40.0,
        "robot_verdict": {
            "grasped": True,
            "lifted": True,
            "placed": True,
            "wrist_load_rise_n": 1.4,
            "reason": "fingers stopped 4 mm short of closed at 40 N",
        },
    }


def chain_model(name: str, n: int) -> dict[str, Any]:
    """A chain a0 -> a1 -> ... -> a(n-1) of slides, every aspect with a funnel."""
    return {
        "name": name,
        "aspects": [
            {
                "name": f"a{i}",
                "epsilon_radius_m": 0.002,
                "roa_radius_m": 0.01,
                "appearance": f"look{i % 5}",
            }
            for i in range(n)
        ],
        "actions": [
            {"name": "slide", "kind": "slide", "controller": "relative_to_hand"},
            {"name": "servo", "kind": "funnel", "controller": "visual_servo"},
        ],
        "edges": [
            {"source": f"a{i}", "target": f"a{i + 1}", "action": "slide", "error_bound_m": 0.005}
            for i in range(n - 1)
        ],
    }


def png_bytes(width: int, height: int, seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 255, size=(height, width, 3), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(img, "RGB").save(buf, format="PNG")
    return buf.getvalue()


def webm_of(frames: list[np.ndarray], fps: int = 4) -> bytes:
    """A real WebM/VP9 file of frames (H, W, 3) uint8, written with PyAV as the worker does."""
    import av

    height, width = frames[0].shape[:2]
    buf = io.BytesIO()
    with av.open(buf, "w", format="webm") as container:
        stream = container.add_stream("libvpx-vp9", rate=fps, options={"deadline": "realtime"})
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        for rgb in frames:
            rgb = np.ascontiguousarray(rgb)
            container.mux(stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")))
        container.mux(stream.encode(None))
    return buf.getvalue()


def webm_bytes(frames: int = 8, width: int = 64, height: int = 48, seed: int = 0) -> bytes:
    """A WebM/VP9 file of random frames at 4 fps."""
    rng = np.random.default_rng(seed)
    shape = (height, width, 3)
    return webm_of([rng.integers(0, 255, size=shape, dtype=np.uint8) for _ in range(frames)])


def b64(data: bytes) -> str:
    return base64.b64encode(data).decode()


def observation(width: int = 8, height: int = 6, n_keypoints: int = 3) -> dict[str, Any]:
    rng = np.random.default_rng(1)
    descriptors = rng.integers(0, 255, size=(n_keypoints, 32), dtype=np.uint8).tobytes()
    depth = np.full((height, width), 0.8, dtype="<f4").tobytes()
    return {
        "width": width,
        "height": height,
        "intrinsics": {"fx": 300.0, "fy": 300.0, "cx": width / 2, "cy": height / 2},
        "descriptor_kind": "orb",
        "keypoints": [[1.0, 2.0, 7.0, 90.0, 0.01, 0] for _ in range(n_keypoints)],
        "descriptors_b64": b64(descriptors),
        "rgb_png_b64": b64(png_bytes(width, height)),
        "depth_b64": b64(depth),
        "joint_positions": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        "hand_pose_truth": {"x_m": 0.1, "y_m": 0.0, "z_m": 0.3},
    }


def calibration(n_keypoints: int = 3, static: tuple[int, ...] = (1,)) -> dict[str, Any]:
    """A calibration body: a (4 n, 7) J_v with distinct entries, static keypoint indices."""
    values = [[float(7 * r + c) / 10.0 for c in range(7)] for r in range(4 * n_keypoints)]
    return {
        "jacobian": {"rows": 4 * n_keypoints, "cols": 7, "values": values},
        "static_keypoints": list(static),
        "epsilon_residual_px": 1.25,
        "epsilon_potential": 0.03,
    }


def trial(model_id: int, **overrides: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "model_id": model_id,
        "start": "tool-in-view",
        "goal": "pregrasp",
        "structure": "funnel-slide-funnel",
        "servo_mode": "paper",
        "noise": {"slide_offsets_m": {"slide-to-beside": [0.001, -0.002]}},
        "seed": 3,
        "max_attempts": 3,
    }
    body.update(overrides)
    return body


def result(outcome: str = "succeeded", error_m: float = 0.004) -> dict[str, Any]:
    return {
        "outcome": outcome,
        "reason": None,
        "final_error_xy_cm": 0.3,
        "steps": [
            {
                "index": 0,
                "kind": "slide",
                "action": "slide-to-beside",
                "aspect": "hand-beside-tool",
                "converged": None,
                "iterations": None,
                "error_xy_cm": 0.4,
                "most_likely_aspect": "hand-beside-tool",
                "records": [],
            },
            {
                "index": 1,
                "kind": "funnel",
                "action": "servo",
                "aspect": "hand-beside-tool",
                "converged": True,
                "iterations": 12,
                "error_xy_cm": 0.1,
                "most_likely_aspect": "hand-beside-tool",
                "records": [[3.0, 120, 0.01], [1.0, 118, 0.005]],
            },
        ],
        "edge_outcomes": [
            {
                "source": "tool-in-view",
                "target": "hand-beside-tool",
                "action": "slide-to-beside",
                "landed_in_roa": True,
                "error_m": error_m,
            }
        ],
        "jacobians": {"hand-beside-tool": {"rows": 2, "cols": 3, "values": [[1, 0, 0], [0, 1, 0]]}},
        "images": {"final": b64(png_bytes(4, 4))},
    }


def _tables() -> list[Table]:
    from db.tables import Base

    return list(Base.metadata.sorted_tables)


def row_counts(db_url: str) -> dict[str, int]:
    """The number of rows of every table, read through a fresh engine (any backend)."""
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            return {
                t.name: int(conn.execute(select(func.count()).select_from(t)).scalar_one())
                for t in _tables()
            }
    finally:
        engine.dispose()


def table_dump(db_url: str) -> dict[str, list[tuple[Any, ...]]]:
    """Every row of every table in primary-key order, read through a fresh engine (any backend):
    a failed request must leave this unchanged."""
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            return {
                t.name: [tuple(r) for r in conn.execute(select(t).order_by(*t.primary_key.columns))]
                for t in _tables()
            }
    finally:
        engine.dispose()
