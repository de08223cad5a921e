"""A trial's head-camera video: the noisy frames the robot saw, sub-sampled and encoded as WebM.

The robot already renders a frame for every servo iteration, every slide's observation and
every look; `FilmedRobot` hands each one to a `FrameRecorder`, which keeps an evenly spaced,
bounded subset (no extra rendering: a kept frame costs one reference). At the end of the trial
`encode_webm` makes a WebM/VP9 file of them with PyAV (FFmpeg's libvpx; decision 0044), played
at VIDEO_FPS and refused by the service over VIDEO_MAX_BYTES. Nothing of the ground truth is
drawn on the frames: they are what the camera reported.
"""

from __future__ import annotations

import base64
import io
from collections.abc import Callable, Sequence

import numpy as np

from planner.contract import TrialResultIn
from planner.contract.trials import VIDEO_MAX_BYTES
from planner.noise_profile import NoiseProfile
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import Scene
from sim_worker.sim.sensor import TrialErrors

#: Playback rate, frames per second: a trial of a few hundred renders plays in seconds.
VIDEO_FPS = 4
#: Frames kept at most (MAX_FRAMES / VIDEO_FPS = 15 s of video; 60 RGB frames of 320x240 are
#: 14 MB of memory while the trial runs).
MAX_FRAMES = 60
#: VP9 constant quality (0 best .. 63 worst): the sensor's noise costs bits at any quality, and
#: 40 keeps a realistic trial's video at tens of kilobytes per second of video.
VP9_CRF = 40
#: libvpx's fastest settings: encoding a trial's video takes a fraction of a second.
VP9_OPTIONS = {
    "deadline": "realtime",
    "cpu-used": "8",
    "crf": str(VP9_CRF),
    "b:v": "0",
    "threads": "1",
    "row-mt": "0",
}
#: FFmpeg writes no time stamp or encoder build into the file: the same frames, the same bytes.
BITEXACT = {"fflags": "+bitexact"}
MEDIA_TYPE = "video/webm"

Log = Callable[[str], None]


class FrameRecorder:
    """Keeps every `stride`-th frame offered, at most `max_frames`: when full it drops every
    other kept frame and doubles the stride, so the kept frames stay evenly spaced over the
    whole trial however long it runs. The last frame offered is always in `frames()`."""

    def __init__(self, max_frames: int = MAX_FRAMES) -> None:
        if max_frames < 2:
            raise ValueError(f"max_frames is {max_frames}; at least 2")
        self.max_frames = max_frames
        self.stride = 1
        self.offered = 0
        self._kept: list[np.ndarray] = []
        self._last: np.ndarray | None = None

    def add(self, rgb: np.ndarray) -> None:
        """Offer one frame rgb (H, W, 3) uint8 (kept by reference: the renderer makes a new
        array per frame and nothing writes into it)."""
        self._last = rgb
        if self.offered % self.stride == 0:
            self._kept.append(rgb)
            if len(self._kept) >= self.max_frames:
                self._kept = self._kept[::2]
                self.stride *= 2
        self.offered += 1

    def frames(self) -> list[np.ndarray]:
        """The kept frames in order, ending with the last frame offered (at most max_frames)."""
        kept = list(self._kept)
        if self._last is not None and (not kept or kept[-1] is not self._last):
            kept.append(self._last)
        return kept[-self.max_frames :]


class FilmedRobot(Robot):
    """A Robot whose every sensed head-camera frame is offered to `recorder`."""

    def __init__(
        self, scene: Scene, profile: NoiseProfile, errors: TrialErrors, recorder: FrameRecorder
    ) -> None:
        super().__init__(scene, profile, errors)
        self.recorder = recorder

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]:
        rgb, depth = super().render_rgbd()
        self.recorder.add(rgb)
        return rgb, depth


def trial_robot(
    scene: Scene, profile: NoiseProfile, errors: TrialErrors, recorder: FrameRecorder | None
) -> Robot:
    """The trial's Robot, filmed when there is a recorder."""
    if recorder is None:
        return Robot(scene, profile, errors)
    return FilmedRobot(scene, profile, errors, recorder)


def encode_webm(frames: Sequence[np.ndarray], fps: int = VIDEO_FPS) -> bytes:
    """A WebM/VP9 file of frames, each (H, W, 3) uint8 of one size, at fps."""
    if not frames:
        raise ValueError("no frames to encode")
    import av  # imported here: only a worker that finishes a trial needs FFmpeg loaded

    height, width = frames[0].shape[:2]
    buffer = io.BytesIO()
    with av.open(buffer, "w", format="webm", options=BITEXACT) as container:
        stream = container.add_stream("libvpx-vp9", rate=fps, options=VP9_OPTIONS)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        for rgb in frames:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    return buffer.getvalue()


def capped_webm(
    frames: Sequence[np.ndarray], max_bytes: int = VIDEO_MAX_BYTES, fps: int = VIDEO_FPS
) -> bytes | None:
    """encode_webm of frames, with every other frame dropped until the file fits max_bytes;
    None when there are no frames or not even two fit."""
    kept = list(frames)
    while kept:
        data = encode_webm(kept, fps)
        if len(data) <= max_bytes:
            return data
        if len(kept) <= 2:
            return None
        kept = kept[::2]
    return None


def with_video(
    body: TrialResultIn, recorder: FrameRecorder, log: Log | None = None
) -> TrialResultIn:
    """body with the recorder's frames as its `video` (base64 WebM); unchanged when nothing was
    recorded or the encoder failed (the trial's result matters more than its film)."""
    import av

    frames = recorder.frames()
    if not frames:
        return body
    try:
        data = capped_webm(frames)
    except (av.FFmpegError, ValueError) as exc:
        if log is not None:
            log(f"  no video: the encoder failed ({type(exc).__name__}: {exc})")
        return body
    if data is None:
        return body
    return body.model_copy(update={"video": base64.b64encode(data).decode("ascii")})
