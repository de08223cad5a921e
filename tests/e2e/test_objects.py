"""A non-screwdriver object end to end through real processes: `atg-worker demo-build --object
tin-red` posts the model with its object spec to a real `atg-service`, and `atg-worker run`
builds each trial's scene from it, or from the trial's `scene_object`."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import httpx
import pytest

from planner.objects import load_object, object_from_wire
from tests.conftest import LiveServer

pytestmark = pytest.mark.sim

WORKER = str(Path(sys.executable).with_name("atg-worker"))


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ATG_")}
    env["MUJOCO_GL"] = "egl"
    return env


def _run(*args: str, timeout_s: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [WORKER, *args], capture_output=True, text=True, env=_env(), timeout=timeout_s
    )


def _trial(server: LiveServer, model_id: int, **overrides: Any) -> int:
    body = {
        "model_id": model_id,
        "start": "tool-in-view",
        "goal": "pregrasp",
        "structure": "funnel-slide-funnel",
        "noise": {"slide_offsets_m": {"slide-to-beside": [0.005, 0.0]}},
        "seed": 1,
        **overrides,
    }
    response = httpx.post(f"{server.url}/trials", json=body, timeout=10)
    assert response.status_code == 201, response.text
    return int(response.json()["id"])


def test_a_tin_model_runs_its_trials_in_its_own_scene_or_the_trials(
    live_server: LiveServer, tmp_path: Path
) -> None:
    built = _run(
        "demo-build", "--service", live_server.url, "--object", "tin-red",
        "--noise-profile", "ideal", "--out", str(tmp_path / "aspects"),
    )  # fmt: skip
    assert built.returncode == 0, built.stderr
    model_id = int(built.stdout.strip().splitlines()[-1])
    model = httpx.get(f"{live_server.url}/models/{model_id}").json()
    assert model["name"] == "tin-red"
    assert object_from_wire(model["object"]) == load_object("tin-red")

    own = _trial(live_server, model_id)
    swapped = _trial(live_server, model_id, scene_object="tin-blue")
    worker = _run("run", "--service", live_server.url, "--exit-when-idle", "--out", str(tmp_path))
    assert worker.returncode == 0, worker.stderr
    assert f"trial {own}: funnel-slide-funnel tool-in-view -> pregrasp (tin-red)" in worker.stderr
    assert f"trial {swapped}: funnel-slide-funnel tool-in-view -> pregrasp (tin-blue)" in (
        worker.stderr
    )
    for trial_id in (own, swapped):
        trial = httpx.get(f"{live_server.url}/trials/{trial_id}").json()
        result = trial["result"]
        assert trial["status"] == "done" and result["outcome"] == "succeeded", result
        funnels = [s for s in result["steps"] if s["kind"] == "funnel"]
        assert funnels[-1]["aspect"] == "pregrasp" and funnels[-1]["converged"]
        assert result["final_error_xy_cm"] < 0.5
