"""Identify trials end to end: models built by demonstration and posted to a real atg-service,
trials run by a real `atg-worker run` process in MuJoCo, results checked against the belief."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import httpx
import pytest

from planner import Structure, model_to_body, screwdriver_model
from planner.enums import IdentifyStop
from planner.noise_profile import IDEAL, PROFILES
from planner.objects import demonstrated_model, load_demonstration, load_object, slide_actions
from sim_worker.errors import ServiceRejected
from sim_worker.remote.client import ServiceClient
from sim_worker.sim.scene import Scene
from sim_worker.trial.demonstration import build_demonstration, post_demonstration
from sim_worker.trial.identify import plan_to_goal
from sim_worker.trial.spec import TrialSpec
from tests.conftest import LiveServer

pytestmark = pytest.mark.sim

WORKER = str(Path(sys.executable).with_name("atg-worker"))


def _build(client: ServiceClient, name: str) -> int:
    with Scene(world="ideal", object_spec=load_object(name)) as scene:
        demo = build_demonstration(scene, profile=IDEAL)
    return post_demonstration(client, demo)


def _identify(url: str, models: list[int], scene_object: str, **extra: Any) -> int:
    body = {
        "kind": "identify",
        "models": models,
        "scene_object": scene_object,
        "max_actions": 4,
        "start": "tool-in-view",
        "goal": "pregrasp",
        "structure": "funnel-slide-funnel",
        "noise": {"profile": "ideal"},
        "seed": 3,
        **extra,
    }
    response = httpx.post(f"{url}/trials", json=body, timeout=10)
    assert response.status_code == 201, response.text
    return int(response.json()["id"])


def _run_worker(url: str, trials: int, out: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ATG_")}
    env["MUJOCO_GL"] = "egl"
    done = subprocess.run(
        [WORKER, "run", "--service", url, "--exit-when-idle", "--max-trials", str(trials),
         "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]


def test_identify_trials_tell_a_distinct_driver_apart_and_report_a_look_alike_honestly(
    live_server: LiveServer, tmp_path: Path
) -> None:
    with ServiceClient(live_server.url) as client:
        screwdriver = _build(client, "screwdriver")
        hex_driver = _build(client, "hex-driver")
        awl = _build(client, "awl")
    distinct = _identify(live_server.url, [screwdriver, hex_driver], "hex-driver")
    alike = _identify(live_server.url, [screwdriver, awl], "awl", policy="random")
    manipulate = _identify(
        live_server.url, [screwdriver, hex_driver], "hex-driver", kind="identify-then-manipulate"
    )
    _run_worker(live_server.url, 3, tmp_path / "out")

    trials = {
        t: httpx.get(f"{live_server.url}/trials/{t}", timeout=10).json()
        for t in (distinct, alike, manipulate)
    }
    for trial in trials.values():
        assert trial["status"] == "done", trial
        found = trial["result"]["identification"]
        history = trial["belief_history"]
        # The reported actions are the belief's predictions, in order, each followed by its
        # update, whose model entropy is the one reported.
        predicts = [i for i, s in enumerate(history) if s["kind"] == "predict"]
        actions = found["actions"]
        assert len(actions) <= 4
        for a, i in zip(actions, predicts, strict=False):
            assert history[i]["action"] == a["action"]
            assert history[i + 1]["kind"] == "update"
            assert history[i + 1]["model_entropy_bits"] == pytest.approx(a["model_entropy_bits"])
        assert found["identified_model_id"] in trial["models"]
        assert found["stop_reason"] in set(IdentifyStop)
        if found["stop_reason"] == IdentifyStop.MAX_ACTIONS:
            assert len(actions) == 4
        assert isinstance(found["correct"], bool)

    # screwdriver vs hex-driver: the handles differ (likelihood ratio ~5-11 per view), so the
    # entropy policy stops below the threshold with the right answer.
    found = trials[distinct]["result"]["identification"]
    assert found["stop_reason"] == "entropy" and found["correct"], found
    assert trials[distinct]["result"]["outcome"] == "succeeded"
    # identify-then-manipulate: the identified model's plan ends converged in its pregrasp.
    result = trials[manipulate]["result"]
    assert result["identification"]["correct"], result["identification"]
    assert result["outcome"] == "succeeded", result.get("reason")
    assert result["final_error_xy_cm"] < 0.5
    assert [s["kind"] for s in result["steps"]] == ["slide", "funnel", "slide", "funnel"]
    # screwdriver vs awl: look-alikes (ratios ~1.1-1.3 per view); the outcome follows the stop.
    alike_result = trials[alike]["result"]
    stopped = alike_result["identification"]["stop_reason"] == "entropy"
    assert alike_result["outcome"] == ("succeeded" if stopped else "failed")


def test_identify_then_manipulate_topples_a_look_alike_tin_and_grasps_it_lying(
    live_server: LiveServer, tmp_path: Path
) -> None:
    """tin-red / tin-blue differ only by the label the topple shows; the toppled tin has no path
    to the standing pregrasp, so the worker plans to the goal's variant pregrasp-toppled (both
    models demonstrated through the real topple, realistic profile)."""
    profile = PROFILES["realistic"]
    with ServiceClient(live_server.url) as client:
        ids = []
        for name in ("tin-red", "tin-blue"):
            with Scene(world="contact", object_spec=load_object(name)) as scene:
                demo = build_demonstration(scene, profile=profile)
            ids.append(post_demonstration(client, demo))
    trial = _identify(
        live_server.url,
        ids,
        "tin-blue",
        kind="identify-then-manipulate",
        max_actions=4,
        noise={"profile": "realistic"},
        seed=0,
    )
    _run_worker(live_server.url, 1, tmp_path / "out")
    body = httpx.get(f"{live_server.url}/trials/{trial}", timeout=10).json()
    result = body["result"]
    found = result["identification"]
    assert found["correct"] and "topple" in [a["action"] for a in found["actions"]], found
    funnels = [s for s in result["steps"] if s["kind"] == "funnel"]
    assert funnels and funnels[-1]["aspect"] == "pregrasp-toppled", result["steps"]
    assert funnels[-1]["converged"], result.get("reason")
    assert result["final_error_xy_cm"] <= 0.5


def test_the_manipulation_plans_to_the_goals_variant_only_where_the_goal_is_out_of_reach(
    live_server: LiveServer,
) -> None:
    """Through a real service: from the standing tin the plan goes to pregrasp itself; from the
    toppled tin (no path to pregrasp) to its variant pregrasp-toppled; a model without a variant
    gets the service's own refusal of the goal."""
    spec = load_demonstration("tin-red")
    model = demonstrated_model("tin-red", spec, {a: (0.0, 0.0, 0.0) for a in slide_actions(spec)})
    trial = TrialSpec(
        start="tool-in-view", goal="pregrasp", structure=Structure.FUNNEL_SLIDE_FUNNEL, steps=()
    )
    with ServiceClient(live_server.url) as client:
        model_id = client.create_model(model_to_body(model)).id
        goal, steps = plan_to_goal(client, model_id, model, trial, "tool-in-view")
        assert goal == "pregrasp" and steps[-1].target == "pregrasp"
        goal, steps = plan_to_goal(client, model_id, model, trial, "tool-toppled")
        assert goal == "pregrasp-toppled"
        assert [s.target for s in steps] == ["hand-beside-toppled"] * 2 + ["pregrasp-toppled"] * 2
        plain = screwdriver_model()
        plain_id = client.create_model(model_to_body(plain)).id
        back = dataclasses.replace(trial, goal="tool-in-view")
        with pytest.raises(ServiceRejected) as refused:
            plan_to_goal(client, plain_id, plain, back, "pregrasp")
        assert refused.value.status == 422 and "tool-in-view" in str(refused.value)
