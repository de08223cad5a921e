"""The main job through real processes: `atg-service serve` (uvicorn on loopback, a real SQLite
file), `atg-worker demo-build` and `atg-worker run` (real MuJoCo rendering, real OpenCV)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.conftest import LiveServer

pytestmark = pytest.mark.sim

WORKER = str(Path(sys.executable).with_name("atg-worker"))
NOISE = {"slide_offsets_m": {"slide-to-beside": [0.006, -0.006], "slide-to-pregrasp": [0.002, 0]}}


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ATG_")}
    env["MUJOCO_GL"] = "egl"
    return env


def _demo_build(server: LiveServer, out: Path) -> int:
    done = subprocess.run(
        [
            WORKER,
            "demo-build",
            "--service",
            server.url,
            "--out",
            str(out),
            "--noise-profile",
            "ideal",
        ],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return int(done.stdout.strip().splitlines()[-1])


def _trial(server: LiveServer, model_id: int, **overrides: Any) -> dict[str, Any]:
    body = {
        "model_id": model_id,
        "start": "tool-in-view",
        "goal": "pregrasp",
        "structure": "funnel-slide-funnel",
        "servo_mode": "probe-gn",
        "noise": NOISE,
        "seed": 3,
        **overrides,
    }
    response = httpx.post(f"{server.url}/trials", json=body, timeout=10)
    assert response.status_code == 201, response.text
    trial: dict[str, Any] = response.json()
    return trial


def _run_worker(
    server: LiveServer, tmp_path: Path, *extra: str
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            WORKER,
            "run",
            "--service",
            server.url,
            "--exit-when-idle",
            "--out",
            str(tmp_path),
            *extra,
        ],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )


def test_a_certified_plan_runs_through_service_and_worker_and_the_model_learns(
    live_server: LiveServer, tmp_path: Path
) -> None:
    model_id = _demo_build(live_server, tmp_path / "aspects")
    assert sorted(p.name for p in (tmp_path / "aspects").glob("*.png"))
    before = httpx.get(f"{live_server.url}/models/{model_id}").json()
    funnel = _trial(live_server, model_id)
    open_loop = _trial(live_server, model_id, structure="slide-slide")
    # Start 2 cm off pregrasp (more than 3 iterations away) with a cap of 3 iterations: the
    # trial's own field caps the funnel.
    capped = _trial(
        live_server, model_id, start="pregrasp", noise={"start_offset_m": [0.02, 0.0]},
        max_iterations=3,
    )  # fmt: skip

    worker = _run_worker(live_server, tmp_path)
    assert worker.returncode == 0, worker.stderr

    closed = httpx.get(f"{live_server.url}/trials/{funnel['id']}").json()
    opened = httpx.get(f"{live_server.url}/trials/{open_loop['id']}").json()
    assert closed["status"] == "done" and opened["status"] == "done"
    result = closed["result"]
    assert result["outcome"] == "succeeded", result["reason"]
    kinds = [s["kind"] for s in result["steps"]]
    assert kinds == ["slide", "funnel", "slide", "funnel"]
    assert all(s["converged"] for s in result["steps"] if s["kind"] == "funnel")
    assert [s["most_likely_aspect"] for s in result["steps"] if s["kind"] == "slide"] == [
        "hand-beside-tool",
        "pregrasp",
    ]
    # The funnels correct what the slides missed: closed loop ends nearer than open loop,
    # and nearer than where its first slide left it (ground truth, read only for evaluation).
    assert result["final_error_xy_cm"] < opened["result"]["final_error_xy_cm"]
    assert result["final_error_xy_cm"] < result["steps"][0]["error_xy_cm"]
    assert result["final_error_xy_cm"] < 0.5

    short = httpx.get(f"{live_server.url}/trials/{capped['id']}").json()
    assert short["max_iterations"] == 3
    (capped_funnel,) = short["result"]["steps"]  # the opening funnel into pregrasp only
    assert capped_funnel["kind"] == "funnel" and not capped_funnel["converged"]
    assert capped_funnel["iterations"] <= 3
    assert "within 3 iterations" in short["result"]["reason"]

    # The result taught the model: edge statistics grew, J_v memorised per aspect.
    after = httpx.get(f"{live_server.url}/models/{model_id}").json()
    attempts = {e["action"]: e["successes"] + e["failures"] for e in after["edges"]}
    attempts_before = {e["action"]: e["successes"] + e["failures"] for e in before["edges"]}
    # Every executed slide books where it landed, the open-loop trial's too: one each per trial.
    assert attempts["slide-to-beside"] == attempts_before["slide-to-beside"] + 2
    assert attempts["slide-to-pregrasp"] == attempts_before["slide-to-pregrasp"] + 2
    for aspect in ("hand-beside-tool", "pregrasp"):
        jac = httpx.get(f"{live_server.url}/models/{model_id}/aspects/{aspect}/jacobian")
        assert jac.status_code == 200
        assert jac.json()["cols"] == 7
    # The servo's match pairs (the paper's Figure 3) are served as PNG.
    name = next(iter(result["images"]))
    png = httpx.get(f"{live_server.url}/trials/{funnel['id']}/images/{name}.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    # The worker filmed the trial: its head-camera video is served as WebM.
    assert result["video"] == "video/webm"
    video = httpx.get(f"{live_server.url}/trials/{funnel['id']}/video")
    assert video.status_code == 200 and video.headers["content-type"] == "video/webm"
    assert video.content[:4] == b"\x1a\x45\xdf\xa3"


def test_a_funnel_into_an_aspect_without_an_observation_fails_with_a_reason(
    live_server: LiveServer, tmp_path: Path
) -> None:
    model = {
        "name": "bare",
        "aspects": [
            {"name": "a", "epsilon_radius_m": 0.002, "roa_radius_m": 0.0, "appearance": "A"},
            {"name": "b", "epsilon_radius_m": 0.002, "roa_radius_m": 0.02, "appearance": "B"},
        ],
        "actions": [
            {"name": "go", "kind": "slide", "controller": "relative_to_hand",
             "parameters": {"dx_m": 0.0, "dy_m": 0.0, "dz_m": 0.0}},
            {"name": "servo", "kind": "funnel", "controller": "visual_servo"},
        ],
        "edges": [{"source": "a", "target": "b", "action": "go", "error_bound_m": 0.01}],
    }  # fmt: skip
    created = httpx.post(f"{live_server.url}/models", json=model, timeout=10)
    assert created.status_code == 201, created.text
    trial = _trial(live_server, created.json()["id"], start="a", goal="b", noise={})
    worker = _run_worker(live_server, tmp_path)
    assert worker.returncode == 0, worker.stderr
    done = httpx.get(f"{live_server.url}/trials/{trial['id']}").json()
    assert done["status"] == "done"
    assert done["result"]["outcome"] == "failed"
    assert "no stored observation" in done["result"]["reason"]


def test_ctrl_c_gives_the_lease_back(live_server: LiveServer, tmp_path: Path) -> None:
    model_id = _demo_build(live_server, tmp_path / "aspects")
    trials = [_trial(live_server, model_id, servo_mode="paper", seed=s) for s in range(6)]
    worker = subprocess.Popen(
        [WORKER, "run", "--service", live_server.url, "--out", str(tmp_path)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        # As in a terminal: a suite started in the background inherits SIGINT ignored.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    lines: list[str] = []
    inside = threading.Event()

    def read() -> None:
        assert worker.stderr is not None
        for line in worker.stderr:
            lines.append(line)
            # The first slide has run and the funnel after it is starting: the interrupt lands
            # inside a trial (a wait of fixed length could land between two trials, with no
            # lease to give back).
            if "step 0: slide" in line:
                inside.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()

    def statuses() -> list[str]:
        return [httpx.get(f"{live_server.url}/trials/{t['id']}").json()["status"] for t in trials]

    try:
        assert inside.wait(timeout=120), "".join(lines)
        worker.send_signal(signal.SIGINT)
        worker.wait(timeout=60)
    finally:
        if worker.poll() is None:  # never left running past the test, nor its pipes open
            worker.kill()
            worker.wait()
    reader.join(timeout=10)
    assert worker.stderr is not None
    worker.stderr.close()
    err = "".join(lines)
    assert worker.returncode == 130, err
    assert "Traceback" not in err
    assert "giving the lease back" in err, err
    after = statuses()
    assert "leased" not in after  # the interrupted trial was given back, not left to expire
    assert "queued" in after
