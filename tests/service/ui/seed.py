"""What the browser-view tests look at, made through the REST API and the worker protocol.

The aspect pictures are the three demo renders of docs/images/aspects.png (320x240 each);
the trial's step pictures pair them the way the worker's match pictures do (target | current).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import httpx
import numpy as np
from fastapi.testclient import TestClient
from PIL import Image

from tests.conftest import ROOT
from tests.service.factories import b64, observation, screwdriver, trial, webm_of

ASPECTS = ("tool-in-view", "hand-beside-tool", "pregrasp")
DESCRIPTION = '<script>document.title = "pwned"</script> a <b>screwdriver</b> & its stand'
TILE_W, TILE_H, GAP_PX = 320, 240, 4
GRID = 3  # the experiment's grid: 9 cases


# A real HTTP client for the browser tests, starlette's TestClient for the fast ones.
Http = httpx.Client | TestClient


@lru_cache(maxsize=1)
def tiles() -> tuple[np.ndarray, ...]:
    montage = np.asarray(Image.open(ROOT / "docs" / "images" / "aspects.png").convert("RGB"))
    return tuple(
        montage[:, i * (TILE_W + GAP_PX) : i * (TILE_W + GAP_PX) + TILE_W] for i in range(3)
    )


@lru_cache(maxsize=8)
def pair_png(target: int, current: int) -> bytes:
    """A match picture's layout: the target aspect's view left, the current one right."""
    t = tiles()
    return png(np.concatenate([t[target], t[current]], axis=1))


@lru_cache(maxsize=3)
def tile_png(index: int) -> bytes:
    return png(tiles()[index])


#: The seeded trial's head-camera video: each aspect's view for a second at 4 fps.
VIDEO_FRAMES_PER_VIEW = 4


@lru_cache(maxsize=1)
def trial_video() -> bytes:
    return webm_of([t for t in tiles() for _ in range(VIDEO_FRAMES_PER_VIEW)])


def png(rgb: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb), "RGB").save(buffer, format="PNG")
    return buffer.getvalue()


def ok(r: Any, code: int = 200) -> Any:
    assert r.status_code == code, r.text
    return r.json() if r.content else None


def make_model(http: Http, name: str = "screwdriver") -> int:
    body = screwdriver(name)
    body["description"] = DESCRIPTION
    mid = int(ok(http.post("/models", json=body), 201)["id"])
    for aspect in ASPECTS:
        obs = observation(TILE_W, TILE_H)
        obs["rgb_png_b64"] = b64(tile_png(ASPECTS.index(aspect)))
        ok(http.put(f"/models/{mid}/aspects/{aspect}/observation", json=obs))
    return mid


def claim(http: Http) -> dict[str, Any]:
    return dict(ok(http.post("/workers/claim", json={"worker_id": "ui-test", "lease_s": 60})))


def trial_result() -> dict[str, Any]:
    pair = {"hand-beside-tool": (1, 0), "pregrasp": (2, 1)}
    steps: list[dict[str, Any]] = []
    for index, (kind, action, aspect) in enumerate(
        [
            ("slide", "slide-to-beside", "hand-beside-tool"),
            ("funnel", "servo", "hand-beside-tool"),
            ("slide", "slide-to-pregrasp", "pregrasp"),
            ("funnel", "servo", "pregrasp"),
        ]
    ):
        step: dict[str, Any] = {
            "index": index, "kind": kind, "action": action, "aspect": aspect,
            "converged": None, "iterations": None, "error_xy_cm": 0.6 - 0.1 * index,
            "most_likely_aspect": aspect, "records": [], "max_contact_force_n": 0.0,
            "tool_displacement_cm": 0.0, "error_cm": 0.7 - 0.1 * index,
        }  # fmt: skip
        if kind == "funnel":
            potentials = [40.0 * 0.8**i for i in range(30)]
            step.update(
                converged=True, iterations=30,
                records=[[p, 120 - i, 0.01 * 0.9**i] for i, p in enumerate(potentials)],
                start_error_cm=0.9, start_error_xy_cm=0.8, max_excursion_cm=1.1, diverged=False,
            )  # fmt: skip
        steps.append(step)
    return {
        "outcome": "succeeded",
        "reason": None,
        "final_error_xy_cm": 0.12,
        "steps": steps,
        "edge_outcomes": [
            {
                "source": "tool-in-view",
                "target": "hand-beside-tool",
                "action": "slide-to-beside",
                "landed_in_roa": True,
                "error_m": 0.004,
            },
        ],
        "jacobians": {},
        "images": {
            f"step{i}-{aspect}-{label}": b64(pair_png(*pair[aspect]))
            for i, aspect in ((1, "hand-beside-tool"), (3, "pregrasp"))
            for label in ("start", "converged")
        },
        "noise_profile": "ideal",
        "tool_out_of_stand": False,
        "video": b64(trial_video()),
    }


def step_belief(http: Http, tid: int, mid: int, lease_token: str) -> None:
    """As the worker does: predict the trial's belief through each slide of its plan, then
    update it with a likelihood that favours the slide's target."""
    plan = ok(http.get(f"/trials/{tid}"))["plan"]
    for s in plan["steps"]:
        if s["kind"] != "slide":
            continue
        body = {"lease_token": lease_token, "action": s["action"]}
        ok(http.post(f"/trials/{tid}/belief/predict", json=body))
        likelihoods = [
            {"model_id": mid, "aspect": a, "likelihood": 0.8 if a == s["target"] else 0.1}
            for a in ASPECTS
        ]
        body = {"lease_token": lease_token, "likelihoods": likelihoods}
        ok(http.post(f"/trials/{tid}/belief/update", json=body))


def finished_trial(http: Http, mid: int) -> int:
    tid = int(ok(http.post("/trials", json=trial(mid)), 201)["id"])
    claimed = claim(http)
    assert claimed["trial"]["id"] == tid
    step_belief(http, tid, mid, claimed["lease_token"])
    body = {"lease_token": claimed["lease_token"], "result": trial_result()}
    ok(http.post(f"/trials/{tid}/result", json=body))
    return tid


def experiment(http: Http, mid: int) -> int:
    params = {"aspect": "hand-beside-tool", "noise": "relative", "grid_size": GRID,
              "half_range_m": 0.01}  # fmt: skip
    body = {"kind": "roa", "model_id": mid, "params": params, "seed": 5, "servo_mode": "probe-gn"}
    return int(ok(http.post("/experiments", json=body), 201)["id"])


def funnel_result(offset_m: list[float]) -> dict[str, Any]:
    """Converges in more iterations the further the start; not at all past 1.2 cm."""
    distance_cm = 100.0 * float(np.hypot(offset_m[0], offset_m[1]))
    converged = distance_cm < 1.2
    return {
        "outcome": "succeeded" if converged else "failed",
        "reason": None if converged else "funnel did not converge",
        "final_error_xy_cm": 0.1 if converged else distance_cm,
        "steps": [
            {
                "index": 0,
                "kind": "funnel",
                "action": "servo",
                "aspect": "hand-beside-tool",
                "converged": converged,
                "iterations": int(20 + 30 * distance_cm),
                "error_xy_cm": 0.1,
                "most_likely_aspect": None,
                "records": [],
            },
        ],
        "edge_outcomes": [],
        "jacobians": {},
        "images": {},
    }


@dataclass
class Seeded:
    model_id: int
    trial_id: int
    experiment_id: int
    identify_trial_id: int | None = None


def finish_queued(http: Http, n: int) -> int:
    """Claim and finish up to n queued trials (experiment cases); returns how many."""
    done = 0
    while done < n:
        r = http.post("/workers/claim", json={"worker_id": "ui-test", "lease_s": 60})
        if r.status_code == 204:
            break
        claimed = r.json()
        t = claimed["trial"]
        body = {"lease_token": claimed["lease_token"],
                "result": funnel_result(t["noise"]["start_offset_m"])}  # fmt: skip
        ok(http.post(f"/trials/{t['id']}/result", json=body))
        done += 1
    return done


def identify_trial(http: Http, first: int, second: int) -> int:
    """An identify trial between two models, its belief stepped by two slides whose views
    favour the first model, reported as the worker would (stopped at max_actions: 2)."""
    body = {"kind": "identify", "models": [first, second], "start": "tool-in-view",
            "goal": "pregrasp", "structure": "funnel-slide-funnel", "seed": 1,
            "max_actions": 2}  # fmt: skip
    tid = int(ok(http.post("/trials", json=body), 201)["id"])
    claimed = claim(http)
    assert claimed["trial"]["id"] == tid
    token = claimed["lease_token"]
    actions: list[dict[str, Any]] = []
    for action, seen in (
        ("slide-to-beside", "hand-beside-tool"),
        ("slide-to-pregrasp", "pregrasp"),
    ):
        ok(
            http.post(
                f"/trials/{tid}/belief/predict", json={"lease_token": token, "action": action}
            )
        )
        likelihoods = [
            {"model_id": m, "aspect": a,
             "likelihood": (0.9 if m == first else 0.3) * (0.8 if a == seen else 0.1)}
            for m in (first, second)
            for a in ASPECTS
        ]  # fmt: skip
        after = ok(
            http.post(
                f"/trials/{tid}/belief/update",
                json={"lease_token": token, "likelihoods": likelihoods},
            )
        )
        actions.append(
            {"action": action, "model_entropy_bits": after["model_entropy_bits"],
             "decision_ms": 2.5}
        )  # fmt: skip
    result: dict[str, Any] = {
        "outcome": "failed", "reason": "stopped at max_actions", "final_error_xy_cm": None,
        "steps": [], "edge_outcomes": [], "jacobians": {}, "images": {},
        "identification": {"actions": actions, "identified_model_id": first,
                           "stop_reason": "max_actions"},
    }  # fmt: skip
    ok(http.post(f"/trials/{tid}/result", json={"lease_token": token, "result": result}))
    return tid
