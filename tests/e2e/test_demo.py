"""`make demo` is the main job: it must keep working and keep telling the truth."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

pytestmark = pytest.mark.sim

WORKER = str(Path(sys.executable).with_name("atg-worker"))


def _frames(path: Path) -> int:
    """The video frames PyAV decodes from path (a VP9 stream in WebM)."""
    import av

    with av.open(str(path)) as container:
        assert container.streams.video[0].codec_context.name == "vp9"
        return sum(1 for _ in container.decode(video=0))


def test_the_demo_runs_the_whole_job_and_stops_what_it_started(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ATG_")}
    env["MUJOCO_GL"] = "egl"
    out = tmp_path / "demo"
    done = subprocess.run(
        # The ideal world: today's figures as a regression (the default is realistic).
        [WORKER, "demo", "--out", str(out), "--noise-profile", "ideal"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    text = done.stdout
    assert "funnel-slide-funnel tool-in-view -> pregrasp" in text
    assert "noise profile: ideal" in text
    assert re.search(r"funnel-slide-funnel .*guaranteed: True", text)
    assert re.search(r"slide-slide .*guaranteed: False", text)
    # the torso's funnel-slide-funnel trial's two funnels (the Fetch's comes after its header)
    torso = text[: text.index("the Fetch's grasp trial:")]
    assert torso.count("converged in") == 2, text
    finals = [float(x) for x in re.findall(r"vs the demonstrated pregrasp: ([0-9.]+) cm", text)]
    assert len(finals) == 2
    closed, opened = finals
    assert closed < opened
    # The identify-then-manipulate trial: a look-alike on the stand, its actions and model
    # entropies, the identified object and the final error against its pregrasp.
    assert "identify-then-manipulate: candidates screwdriver" in text
    assert "on the stand: awl" in text
    entropies = [float(x) for x in re.findall(r"model entropy ([0-9.]+) bits \(decision", text)]
    assert 1 <= len(entropies) <= 6, text
    assert re.search(r"identified: \S+ \(model \d+\), true object awl: (right|WRONG)", text)
    assert re.search(r"vs the identified model's pregrasp: [0-9.]+ cm", text), text
    # The Fetch's part: its model from one grasp sequence and a realistic grasp trial, judged
    # by ground truth beside the robot's own verdict.
    assert re.search(r"model \d+ 'screwdriver-fetch' for robot fetch: tool-in-view, pregrasp", text)
    fetch = text[text.index("the Fetch's grasp trial:") :]
    assert [s.split(" -> ")[0].strip() for s in fetch.splitlines() if " -> " in s][:5] == [
        "slide", "funnel", "grasp", "lift", "place",
    ]  # fmt: skip
    # the funnel into pregrasp says whether its own ε-test passed (decision 0049)
    assert re.search(r"funnel -> \S+ \((converged|not converged) in \d+ iterations\)", fetch)
    # The screwdriver was grasped and lifted in 100 of 100 realistic trials (decision 0042).
    lifted = re.search(r"ground truth: grasped True, lifted ([0-9.]+) cm", fetch)
    assert lifted is not None and 8.0 <= float(lifted.group(1)) <= 11.0, fetch
    assert "the robot's own verdict: grasped True, lifted True" in fetch, fetch
    assert "/docs" in text
    ui_line = r"browser view \(while the service runs\): http://127\.0\.0\.1:\d+/ui/models/\d+"
    assert re.search(ui_line, text), text
    pngs = sorted(p.name for p in out.rglob("*.png"))
    assert len(pngs) >= 7, pngs  # 3 aspects + the figure + 2 funnels x (start, converged)
    # Each trial's head-camera video, printed and written beside the pictures, plays back.
    videos = [Path(v) for v in re.findall(r"head-camera video: (\S+)", text)]
    # both manipulations, the identify-then-manipulate trial and the Fetch's grasp trial
    assert len(videos) == 4, text
    for video in videos:
        assert video.parent == out and re.fullmatch(r"trial-\d+\.webm", video.name)
        assert _frames(video) >= 2
    # Everything it started is gone: the service's port no longer answers.
    port = re.search(r"service: http://127\.0\.0\.1:(\d+)", text)
    assert port is not None
    with pytest.raises(httpx.TransportError):
        httpx.get(f"http://127.0.0.1:{port.group(1)}/healthz", timeout=1)
