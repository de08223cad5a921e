"""Identification on the Fetch end to end (decision 0050): two look-alike models (the awl and
the screwdriver differ only in tips their stand hides) demonstrated and posted with their
inspection signatures to a real atg-service, an identify trial run by a real `atg-worker run`
in MuJoCo under the realistic profile: the policy lifts and inspects, the inspection tells
them apart, and the awl ends placed back in its stand."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from planner.objects import load_object
from sim_worker.remote.client import ServiceClient
from sim_worker.robots import load_robot
from sim_worker.trial.demonstration import post_demonstration
from sim_worker.trial.fetch_demonstration import build_fetch_demonstration
from tests.conftest import LiveServer
from tests.sim_worker.trial.test_identify import _run_worker

pytestmark = pytest.mark.sim


def test_the_fetch_lifts_and_inspects_a_look_alike_to_identify_it_then_places_it(
    live_server: LiveServer, tmp_path: Path
) -> None:
    fetch = load_robot("fetch")
    with ServiceClient(live_server.url) as client:
        ids = {
            name: post_demonstration(
                client, build_fetch_demonstration(load_object(name), fetch, name=f"{name}-f")
            )
            for name in ("screwdriver", "awl")
        }
    model = httpx.get(f"{live_server.url}/models/{ids['awl']}", timeout=10).json()
    inspect = next(a for a in model["actions"] if a["kind"] == "inspect")
    assert {"turn_0_rad", "width_0_m", "points_0"} <= set(inspect["parameters"])
    body = {
        "kind": "identify", "models": [ids["screwdriver"], ids["awl"]], "scene_object": "awl",
        "max_actions": 10, "start": "tool-in-view", "goal": "placed", "structure": "slide-slide",
        "noise": {"profile": "realistic"}, "seed": 2,
    }  # fmt: skip
    response = httpx.post(f"{live_server.url}/trials", json=body, timeout=10)
    assert response.status_code == 201, response.text
    trial_id = int(response.json()["id"])
    _run_worker(live_server.url, 1, tmp_path / "out")

    trial = httpx.get(f"{live_server.url}/trials/{trial_id}", timeout=10).json()
    result = trial["result"]
    assert trial["status"] == "done", trial
    found = result["identification"]
    actions = [a["action"] for a in found["actions"]]
    # only runnable actions: head looks (decision 0051: they run, and the policy takes them,
    # though no view tells these two apart), then the path to the inspection, which decides it
    path = ["slide-to-pregrasp", "grasp", "lift", "inspect"]
    assert actions[-4:] == path, found
    assert all(a.startswith("look-") for a in actions[:-4]), found
    assert found["correct"] and found["identified_model_id"] == ids["awl"], found
    assert found["stop_reason"] == "entropy" and found["actions"][-1]["model_entropy_bits"] < 0.2
    assert result["outcome"] == "succeeded", result.get("reason")
    # set down by the identified model's place (not an identification action), upright in
    # its stand by ground truth
    assert [s["action"] for s in result["steps"]] == ["place"]
    assert result["tool_out_of_stand"] is False
