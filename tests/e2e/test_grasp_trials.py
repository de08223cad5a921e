"""The Fetch's grasp trial end to end through real processes (decision 0046): `atg-worker
demo-build --robot fetch` posts a screwdriver model for the Fetch to a real `atg-service`
(SQLite), with its funnel into pregrasp (decision 0049), grasp trials are submitted, with and
without the funnel, and `atg-worker run` runs them on a FetchScene and posts the grasp, its
steps, the booked edges and the video."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from tests.conftest import LiveServer
from tests.e2e.test_objects import _run

pytestmark = pytest.mark.sim


def test_a_fetch_model_runs_a_grasp_trial_and_books_its_edges(
    live_server: LiveServer, tmp_path: Path
) -> None:
    built = _run(
        "demo-build", "--service", live_server.url, "--robot", "fetch",
        "--object", "screwdriver", "--out", str(tmp_path / "aspects"),
    )  # fmt: skip
    assert built.returncode == 0, built.stderr
    model_id = int(built.stdout.strip().splitlines()[-1])
    model = httpx.get(f"{live_server.url}/models/{model_id}").json()
    assert model["robot"] == {
        "name": "fetch", "actions": ["slide", "funnel", "grasp", "lift", "inspect", "place"],
    }  # fmt: skip
    assert [a["name"] for a in model["aspects"]] == [
        "tool-in-view", "pregrasp", "grasped", "lifted", "inspected", "placed",
        "tool-from-left", "tool-from-right", "tool-from-above",
    ]  # fmt: skip
    assert all(a["has_observation"] for a in model["aspects"])
    assert (tmp_path / "aspects" / "grasped.png").is_file()
    # the funnel's pregrasp (decision 0049): its 640x480 observation and its calibration stored
    url = f"{live_server.url}/models/{model_id}"
    observation = httpx.get(f"{url}/aspects/pregrasp/observation", timeout=10).json()
    assert (observation["width"], observation["height"]) == (640, 480)
    calibration = httpx.get(f"{url}/aspects/pregrasp/calibration", timeout=10)
    assert calibration.status_code == 200, calibration.text
    ask = {"goal": "placed", "structure": "funnel-slide-funnel", "start": "tool-in-view"}
    planned = httpx.post(f"{url}/plan", json=ask, timeout=10).json()
    assert [s["kind"] for s in planned["steps"]] == ["slide", "funnel", "grasp", "lift", "place"]
    assert planned["steps"][0]["certified"] and planned["steps"][1]["certified"]

    body = {
        "kind": "grasp", "model_id": model_id, "start": "tool-in-view", "goal": "placed",
        "structure": "slide-slide", "noise": {"profile": "realistic"}, "seed": 1,
    }  # fmt: skip
    response = httpx.post(f"{live_server.url}/trials", json=body, timeout=10)
    assert response.status_code == 201, response.text
    trial_id = int(response.json()["id"])
    # the plan with the funnel, its cap kept small (the funnel runs about 36 iterations/s)
    funnelled = {**body, "structure": "funnel-slide-funnel", "max_iterations": 40}
    response = httpx.post(f"{live_server.url}/trials", json=funnelled, timeout=10)
    assert response.status_code == 201, response.text
    funnel_id = int(response.json()["id"])
    slide_only = {**body, "kind": "manipulate", "goal": "pregrasp"}
    response = httpx.post(f"{live_server.url}/trials", json=slide_only, timeout=10)
    assert response.status_code == 201, response.text
    slide_id = int(response.json()["id"])
    worker = _run("run", "--service", live_server.url, "--exit-when-idle", "--out", str(tmp_path))
    assert worker.returncode == 0, worker.stderr
    assert f"trial {trial_id}: grasp tool-in-view -> placed (screwdriver)" in worker.stderr
    # the torso's Scene is no Fetch: its slides are not run on the wrong robot
    refused = httpx.get(f"{live_server.url}/trials/{slide_id}").json()["result"]
    assert refused["outcome"] == "failed" and "built for robot fetch" in refused["reason"]

    trial = httpx.get(f"{live_server.url}/trials/{trial_id}").json()
    result = trial["result"]
    assert trial["status"] == "done" and result["outcome"] == "succeeded", result
    assert [(s["kind"], s["most_likely_aspect"]) for s in result["steps"]] == [
        ("slide", "pregrasp"), ("grasp", "grasped"), ("lift", "lifted"), ("place", "placed"),
    ]  # fmt: skip
    grasp = result["grasp"]
    assert grasp["grasped"] and grasp["lifted"] and grasp["placed"] and not grasp["dropped"]
    assert 8.0 <= grasp["lift_height_cm"] <= 11.0 and grasp["slip_cm"] < 0.5
    assert grasp["max_grip_force_n"] > 10.0
    assert grasp["robot_verdict"]["grasped"] and grasp["robot_verdict"]["placed"]
    assert result["tool_out_of_stand"] is False and result["noise_profile"] == "realistic"
    assert result["video"] == "video/webm"
    video = httpx.get(f"{live_server.url}/trials/{trial_id}/video", timeout=10)
    assert video.status_code == 200 and video.content[:4] == b"\x1a\x45\xdf\xa3"  # EBML
    funnelled_result = httpx.get(f"{live_server.url}/trials/{funnel_id}").json()["result"]
    steps = funnelled_result["steps"]
    assert [s["kind"] for s in steps][:2] == ["slide", "funnel"], funnelled_result
    funnel = steps[1]
    assert funnel["aspect"] == "pregrasp" and 1 <= funnel["iterations"] <= 40
    assert isinstance(funnel["converged"], bool) and funnel["stop"] is not None
    assert len(funnel["records"]) == funnel["iterations"]
    # ground truth's errors beside the robot's verdict (evaluation only)
    assert funnel["start_error_xy_cm"] is not None and funnel["error_xy_cm"] is not None
    slide_edge = funnelled_result["edge_outcomes"][0]
    assert slide_edge["landed_in_roa"] == funnel["converged"]
    after = httpx.get(f"{live_server.url}/models/{model_id}").json()
    stats = {
        (e["source"], e["action"]): e["successes"]
        for e in after["edges"]
        if not e["action"].startswith("look-")
    }
    # the head views' looks (decision 0051) are not on its path: still unbooked, as the torso's
    assert [e["successes"] for e in after["edges"] if e["action"].startswith("look-")] == [0] * 12
    # 1 + the two trials' slides; the gripper's steps on the path 1 + the slide-slide trial's at
    # least (the funnelled trial's grasp may fail); the inspection's edges (decision 0050) are
    # not on it
    assert stats[("tool-in-view", "slide-to-pregrasp")] == 3, stats
    path = [("pregrasp", "grasp"), ("grasped", "lift"), ("lifted", "place")]
    assert all(stats[edge] >= 2 for edge in path), stats
    assert stats[("lifted", "inspect")] == 1 and stats[("inspected", "place")] == 1, stats


def test_a_grasp_trial_of_a_robot_the_worker_cannot_run_fails_with_a_reason(
    live_server: LiveServer, tmp_path: Path
) -> None:
    model = {
        "name": "gripper-bot-tool",
        "robot": {"name": "gripper-bot", "actions": ["slide", "grasp"]},
        "aspects": [
            {"name": "tool-in-view", "epsilon_radius_m": 0.01, "roa_radius_m": 0.0,
             "appearance": "tool"},
            {"name": "pregrasp", "epsilon_radius_m": 0.01, "roa_radius_m": 0.0,
             "appearance": "pregrasp"},
            {"name": "grasped", "epsilon_radius_m": 0.01, "roa_radius_m": 0.0,
             "appearance": "grasped"},
        ],
        "actions": [
            {"name": "slide", "kind": "slide", "controller": "relative_to_cloud_centre"},
            {"name": "grasp", "kind": "grasp"},
        ],
        "edges": [
            {"source": "tool-in-view", "target": "pregrasp", "action": "slide",
             "error_bound_m": 0.001},
            {"source": "pregrasp", "target": "grasped", "action": "grasp", "error_bound_m": 0.0},
        ],
    }  # fmt: skip
    created = httpx.post(f"{live_server.url}/models", json=model, timeout=10)
    assert created.status_code == 201, created.text
    body = {
        "kind": "grasp", "model_id": created.json()["id"], "start": "tool-in-view",
        "goal": "grasped", "structure": "slide-slide",
    }  # fmt: skip
    response = httpx.post(f"{live_server.url}/trials", json=body, timeout=10)
    assert response.status_code == 201, response.text
    worker = _run("run", "--service", live_server.url, "--exit-when-idle", "--out", str(tmp_path))
    assert worker.returncode == 0, worker.stderr
    result = httpx.get(f"{live_server.url}/trials/{response.json()['id']}").json()["result"]
    assert result["outcome"] == "failed" and result["grasp"] is None
    assert "robot 'gripper-bot' is not in this worker's robot library" in result["reason"]


def test_experiment_grasp_runs_through_its_own_service_and_writes_the_table(
    tmp_path: Path,
) -> None:
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "results.md").write_text("# Results\n\nkept as it is\n")
    run = _run(
        "experiment", "grasp", "--trials", "2", "--objects", "screwdriver", "--quiet",
        "--out", str(tmp_path / "out"), "--docs", str(docs),
    )  # fmt: skip
    assert run.returncode == 0, run.stderr + run.stdout
    assert "experiment 1: 2 grasp trials queued" in run.stdout
    assert "screwdriver: grasp-lift-hold " in run.stdout and "wall time: " in run.stdout
    text = (docs / "results.md").read_text()
    assert "kept as it is" in text
    section = text[text.index("<!-- grasp: start -->") : text.index("<!-- grasp: end -->")]
    rows = [line for line in section.splitlines() if line.startswith("| screwdriver | 1 |")]
    assert len(rows) == 1
    # every rate cell is "p% [low, high] (k of 2)": two trials, each counted
    assert rows[0].count("of 2)") == 5
