"""The trial video: which frames are kept, the WebM PyAV writes (decoded back with PyAV), its
byte cap, and a real trial filmed through the robot's own noisy frames."""

from __future__ import annotations

import base64
import io

import av
import numpy as np
import pytest

import planner
from planner import ServoMode, Structure
from planner.contract import TrialResultIn
from planner.noise_profile import REALISTIC
from planner.paper import DEFAULT_MAX_ITERATIONS
from sim_worker.sim.scene import Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.demonstration import Demonstration
from sim_worker.trial.execute import execute_plan
from sim_worker.trial.filters import LocalFilter
from sim_worker.trial.result import failed_body, result_body
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_from_plan
from sim_worker.trial.video import (
    MAX_FRAMES,
    VIDEO_FPS,
    FilmedRobot,
    FrameRecorder,
    capped_webm,
    encode_webm,
    with_video,
)


def _numbered(i: int, h: int = 48, w: int = 64) -> np.ndarray:
    """A frame whose every pixel holds i: which frame it was survives in the recorder."""
    return np.full((h, w, 3), i, np.uint8)


def _decoded(data: bytes) -> list[np.ndarray]:
    with av.open(io.BytesIO(data)) as container:
        assert container.format.name.split(",")[0] in ("matroska", "webm")
        assert container.streams.video[0].codec_context.name == "vp9"
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


@pytest.mark.parametrize("offered", [1, 7, 8, 9, 100, 1001])
def test_the_recorder_keeps_evenly_spaced_frames_and_the_last_within_the_cap(
    offered: int,
) -> None:
    recorder = FrameRecorder(max_frames=8)
    for i in range(offered):
        recorder.add(_numbered(i % 256))
    kept = [int(f[0, 0, 0]) for f in recorder.frames()]
    assert 1 <= len(kept) <= 8
    assert kept[0] == 0 and kept[-1] == (offered - 1) % 256  # the first and the last
    body = [i * recorder.stride for i in range(len(kept) - 1)]  # evenly spaced before the last
    assert kept[:-1] == [b % 256 for b in body]
    if offered <= 7:
        assert len(kept) == offered  # nothing dropped while under the cap
    else:
        assert len(kept) >= 4  # at least half the cap: the whole trial, coarser


def test_the_recorder_refuses_a_cap_below_two() -> None:
    with pytest.raises(ValueError, match="max_frames is 1"):
        FrameRecorder(max_frames=1)


def test_a_webm_of_frames_decodes_to_those_frames_at_the_video_rate() -> None:
    yy, xx = np.mgrid[0:48, 0:64]
    frames = []
    for i in range(6):  # a bright square moving across a gradient, as a camera's picture is
        rgb = np.stack([4 * xx, 5 * yy, np.full_like(xx, 60)], axis=-1).astype(np.uint8)
        rgb[16:32, 8 * i : 8 * i + 16] = 250
        frames.append(rgb)
    data = encode_webm(frames)
    assert data.startswith(b"\x1a\x45\xdf\xa3")  # EBML: what the service checks
    assert data == encode_webm(frames)  # bit-exact: no time stamp in the file
    decoded = _decoded(data)
    assert len(decoded) == len(frames)
    with av.open(io.BytesIO(data)) as container:
        stream = container.streams.video[0]
        assert (stream.width, stream.height) == (64, 48)
        assert stream.average_rate == VIDEO_FPS
    # Lossy, but the same pictures: a far smaller error than between different frames.
    same = np.mean(np.abs(decoded[2].astype(float) - frames[2]))
    other = np.mean(np.abs(decoded[2].astype(float) - frames[4]))
    assert same < 0.5 * other


def test_a_webm_over_the_cap_drops_every_other_frame_until_it_fits() -> None:
    rng = np.random.default_rng(4)
    frames = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(16)]
    whole = encode_webm(frames)
    data = capped_webm(frames, max_bytes=len(whole) // 3)
    assert data is not None and len(data) <= len(whole) // 3
    assert len(_decoded(data)) in (2, 4)
    assert capped_webm(frames, max_bytes=100) is None  # not even two frames fit
    assert capped_webm([]) is None


def test_with_video_adds_the_base64_webm_and_leaves_a_body_without_frames_alone() -> None:
    body = failed_body("x")
    assert with_video(body, FrameRecorder()) is body
    recorder = FrameRecorder()
    for i in range(3):
        recorder.add(_numbered(40 * i))
    filmed = with_video(body, recorder)
    assert filmed.outcome == body.outcome and filmed.video is not None
    assert len(_decoded(base64.b64decode(filmed.video))) == 3
    TrialResultIn.model_validate(filmed.model_dump(mode="json"))  # what the service takes


def _no_replan(start: str) -> tuple[PlannedStep, ...]:
    raise AssertionError(f"unexpected replan from {start}")


@pytest.mark.sim
def test_a_realistic_trial_is_filmed_from_the_noisy_frames_the_robot_sensed(
    contact_scene: Scene, demo: Demonstration
) -> None:
    """Every frame kept is one the robot sensed (the noisy frame, not the scene's true
    render), and filming changes nothing of what the trial did."""
    assets = demo.assets()
    fsf = Structure.FUNNEL_SLIDE_FUNNEL
    spec = TrialSpec(
        start="tool-in-view", goal="pregrasp", structure=fsf,
        steps=steps_from_plan(planner.plan(assets.model, "pregrasp", fsf, start="tool-in-view")),
        servo_mode=ServoMode.PROBE_GN, seed=5, slide_offsets_m={"slide-to-beside": (0.007, -0.007)},
        max_iterations=DEFAULT_MAX_ITERATIONS, noise_profile=REALISTIC,
    )  # fmt: skip
    plain = execute_plan(contact_scene, assets, spec, LocalFilter(assets.model), _no_replan)
    recorder = FrameRecorder()
    filmed = execute_plan(
        contact_scene, assets, spec, LocalFilter(assets.model), _no_replan, recorder=recorder
    )
    # the same seed, the same trial, bit for bit
    assert result_body(filmed).model_dump() == result_body(plain).model_dump()
    frames = recorder.frames()
    assert recorder.offered >= len(plain.steps) and 2 <= len(frames) <= MAX_FRAMES
    assert frames[0].shape == (contact_scene.height_px, contact_scene.width_px, 3)
    data = capped_webm(frames)
    assert data is not None and len(_decoded(data)) == len(frames)

    # The robot's frame is the noisy one it returns, not the scene's true render.
    contact_scene.truth_guarded = False
    robot = FilmedRobot(contact_scene, REALISTIC, draw_trial_errors(REALISTIC, 5), FrameRecorder())
    sensed, _ = robot.render_rgbd()
    assert robot.recorder.frames()[-1] is sensed
    true_rgb, _ = contact_scene.render_rgbd()
    assert not np.array_equal(sensed, true_rgb)
