"""Browser view benchmark: each /ui page's server render time, in process.

    python -m benchmarks.ui [--aspects 1000] [--edges 10000] [--grid 17] [--repeats 15]

A TestClient over a temporary SQLite file holds a model of --aspects aspects and --edges edges
(posted over REST), the screwdriver model with a finished trial, and a roa experiment of
--grid x --grid cases, every case finished through the worker protocol. Each page is fetched
--repeats times after a warm-up; the median is compared with the REST GET of the same big model
in the same run (the baseline: the cached JSON body the API serves). `model_cold` and
`experiment_cold` empty the caches first (the model page's drawing and compiled model, the
finished trials' case facts). Prints one JSON line per page and the combined JSON line last.
Target: every page <= 300 ms.
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import random
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from fastapi.testclient import TestClient
from PIL import Image

from benchmarks.scene import median_ms
from planner.contract import SCREWDRIVER_EXAMPLE
from service.app import create_app
from service.settings import Settings

TARGET_MS = 300.0
ACTIONS = ("step", "jump", "hop", "skip", "leap", "glide", "nudge", "push", "pull", "roll", "tilt")


def big_model(n_aspects: int, n_edges: int, seed: int = 0) -> dict[str, Any]:
    """A chain a0 -> a1 -> ... plus random slides under several actions (keys distinct)."""
    rng = random.Random(seed)
    edges = [
        {"source": f"a{i}", "target": f"a{i + 1}", "action": "step", "error_bound_m": 0.004}
        for i in range(n_aspects - 1)
    ]
    seen = {(e["source"], e["target"], e["action"]) for e in edges}
    while len(edges) < n_edges:
        key = (f"a{rng.randrange(n_aspects)}", f"a{rng.randrange(n_aspects)}", rng.choice(ACTIONS))
        if key[0] != key[1] and key not in seen:
            seen.add(key)
            edges.append(
                {"source": key[0], "target": key[1], "action": key[2],
                 "error_bound_m": round(rng.uniform(0.002, 0.03), 4),
                 "successes": rng.randrange(10), "failures": rng.randrange(3)}
            )  # fmt: skip
    return {
        "name": "big",
        "description": "a synthetic graph for the render benchmark",
        "aspects": [
            {
                "name": f"a{i}",
                "epsilon_radius_m": 0.002,
                "roa_radius_m": 0.01,
                "appearance": f"look{i % 7}",
            }
            for i in range(n_aspects)
        ],
        "actions": [{"name": a, "kind": "slide", "controller": "relative_to_hand"} for a in ACTIONS]
        + [{"name": "servo", "kind": "funnel", "controller": "visual_servo"}],
        "edges": edges,
    }


def _png(width: int, height: int) -> str:
    rgb = np.random.default_rng(0).integers(0, 255, (height, width, 3), dtype=np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(buffer, format="PNG")
    return base64.b64encode(buffer.getvalue()).decode()


def observation(width: int = 64, height: int = 48) -> dict[str, Any]:
    n = 4
    return {
        "width": width, "height": height,
        "intrinsics": {"fx": 300.0, "fy": 300.0, "cx": width / 2, "cy": height / 2},
        "descriptor_kind": "orb",
        "keypoints": [[1.0, 2.0, 7.0, 90.0, 0.01, 0]] * n,
        "descriptors_b64": base64.b64encode(bytes(32 * n)).decode(),
        "rgb_png_b64": _png(width, height),
        "depth_b64": base64.b64encode(np.full((height, width), 0.8, "<f4").tobytes()).decode(),
        "joint_positions": None, "hand_pose_truth": None,
    }  # fmt: skip


def _ok(r: Any, code: int = 200) -> Any:
    if r.status_code != code:
        raise RuntimeError(f"{r.request.method} {r.request.url}: {r.status_code} {r.text[:500]}")
    return r.json() if r.content else None


def _funnel_step(index: int, aspect: str, iterations: int, converged: bool) -> dict[str, Any]:
    records = [[40.0 * 0.9**i, 100, 0.01] for i in range(min(iterations, 200))]
    return {"index": index, "kind": "funnel", "action": "servo", "aspect": aspect,
            "converged": converged, "iterations": iterations, "error_xy_cm": 0.1,
            "most_likely_aspect": aspect, "records": records, "max_contact_force_n": 0.0,
            "error_cm": 0.2, "start_error_cm": 0.8, "start_error_xy_cm": 0.7,
            "max_excursion_cm": 1.0, "diverged": False}  # fmt: skip


def finish_all(client: TestClient) -> int:
    """Claim every queued trial and post a funnel result that depends on its start offset."""
    n = 0
    while True:
        r = client.post("/workers/claim", json={"worker_id": "bench", "lease_s": 60})
        if r.status_code == 204:
            return n
        claimed = _ok(r)
        t = claimed["trial"]
        offset = t["noise"].get("start_offset_m", [0.0, 0.0])
        distance_cm = 100.0 * float(np.hypot(offset[0], offset[1]))
        converged = distance_cm < 4.0
        result = {
            "outcome": "succeeded" if converged else "failed",
            "reason": None if converged else "funnel did not converge",
            "final_error_xy_cm": 0.1 if converged else distance_cm,
            "steps": [_funnel_step(0, t["goal"], int(20 + 30 * distance_cm), converged)],
            "edge_outcomes": [], "jacobians": {},
            "images": {f"step0-{t['goal']}-start": _png(320, 240)} if n == 0 else {},
        }  # fmt: skip
        _ok(client.post(f"/trials/{t['id']}/result", json={"lease_token": claimed["lease_token"],
                                                           "result": result}))  # fmt: skip
        n += 1


def csrf_of(html: str) -> str:
    found = re.search(r'name="csrf" value="([^"]+)"', html)
    if found is None:
        raise RuntimeError("no CSRF field on the page")
    return found.group(1)


def run(n_aspects: int, n_edges: int, grid: int, repeats: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="atg-bench-ui-") as folder:
        return _run(Path(folder), n_aspects, n_edges, grid, repeats)


def _run(folder: Path, n_aspects: int, n_edges: int, grid: int, repeats: int) -> dict[str, Any]:
    settings = Settings(database_url=f"sqlite:///{folder / 'atg.db'}")
    client = TestClient(create_app(settings))
    t0 = time.perf_counter()
    big = _ok(client.post("/models", json=big_model(n_aspects, n_edges)), 201)["id"]
    body = dict(SCREWDRIVER_EXAMPLE)
    small = _ok(client.post("/models", json=body), 201)["id"]
    for aspect in ("tool-in-view", "hand-beside-tool", "pregrasp"):
        _ok(client.put(f"/models/{small}/aspects/{aspect}/observation", json=observation()))
    params = {"aspect": "hand-beside-tool", "noise": "relative", "grid_size": grid,
              "half_range_m": 0.06}  # fmt: skip
    xid = _ok(
        client.post("/experiments", json={"kind": "roa", "model_id": small, "params": params}),
        201,
    )["id"]
    running_ms = median_ms(lambda: _ok_page(client, f"/ui/experiments/{xid}"), repeats)
    finished = finish_all(client)
    experiment = _ok(client.get(f"/experiments/{xid}"))
    assert experiment["status"] == "done" and finished == grid * grid, experiment["progress"]
    trial_id = _ok(client.get(f"/experiments/{xid}/cases"))["items"][0]["trial_id"]
    setup_s = time.perf_counter() - t0

    page = client.get(f"/ui/models/{big}").text
    plan_form = {"csrf": csrf_of(page), "start": "a0", "goal": f"a{n_aspects - 1}",
                 "structure": "funnel-slide-funnel", "belief": ""}  # fmt: skip
    state = client.app.state  # type: ignore[attr-defined]

    def cold(path: str) -> bytes:
        """Every cache the page uses emptied first: the first view of a new model version,
        or of an experiment after a restart."""
        state.model_cache.drop(big)
        state.ui_model_pages.drop(big)
        state.ui_trial_facts = None
        return _ok_page(client, path)

    pages = {
        "models": lambda: _ok_page(client, "/ui/models"),
        "model": lambda: _ok_page(client, f"/ui/models/{big}"),
        "model_cold": lambda: cold(f"/ui/models/{big}"),
        "model_plan": lambda: _ok_page(client, f"/ui/models/{big}/plan", form=plan_form),
        "trials": lambda: _ok_page(client, "/ui/trials"),
        "trial": lambda: _ok_page(client, f"/ui/trials/{trial_id}"),
        "experiment": lambda: _ok_page(client, f"/ui/experiments/{xid}"),
        "experiment_cold": lambda: cold(f"/ui/experiments/{xid}"),
        "experiment_progress": lambda: _ok_page(client, f"/ui/experiments/{xid}/progress.json"),
    }
    baseline_ms = median_ms(lambda: _ok(client.get(f"/models/{big}")), repeats)

    def rest_cold() -> Any:
        state.model_json_cache.drop(big)
        return _ok(client.get(f"/models/{big}"))

    baseline_cold_ms = median_ms(rest_cold, repeats)
    rest_plan = {k: plan_form[k] for k in ("start", "goal", "structure")}
    rest_plan_ms = median_ms(
        lambda: _ok(client.post(f"/models/{big}/plan", json=rest_plan)), repeats
    )
    rows: list[dict[str, Any]] = []
    for name, fn in pages.items():
        ms = median_ms(fn, repeats)
        row = {"page": name, "median_ms": round(ms, 2),
               "ratio_to_rest_model_get": round(ms / baseline_ms, 2),
               "within_target": ms <= TARGET_MS}  # fmt: skip
        print(json.dumps(row), flush=True)
        rows.append(row)
    sizes = {name: len(fn()) for name, fn in pages.items()}
    plot_first_ms = _first_plot_ms(client, xid)
    state.sessions.dispose()
    client.close()
    return {
        "benchmark": "ui",
        "aspects": n_aspects,
        "edges": n_edges,
        "experiment_cases": grid * grid,
        "repeats": repeats,
        "target_ms": TARGET_MS,
        "pages_ms": {r["page"]: r["median_ms"] for r in rows},
        "experiment_running_ms": round(running_ms, 2),
        "page_bytes": sizes,
        "baseline_rest_model_get_ms": round(baseline_ms, 2),
        "rest_model_get_cold_ms": round(baseline_cold_ms, 2),
        "model_cold_ratio_to_rest_cold": round(
            next(r["median_ms"] for r in rows if r["page"] == "model_cold") / baseline_cold_ms, 2
        ),
        "model_cold_ratio_to_model_cached": round(
            next(r["median_ms"] for r in rows if r["page"] == "model_cold")
            / next(r["median_ms"] for r in rows if r["page"] == "model"),
            2,
        ),
        "rest_plan_ms": round(rest_plan_ms, 2),
        "max_ratio_to_rest_model_get": max(r["ratio_to_rest_model_get"] for r in rows),
        "all_within_target": all(r["within_target"] for r in rows) and running_ms <= TARGET_MS,
        "heatmap_png_first_ms": round(plot_first_ms, 2),
        "setup_s": round(setup_s, 1),
    }


def _ok_page(client: TestClient, path: str, form: dict[str, str] | None = None) -> bytes:
    r = client.post(path, data=form) if form is not None else client.get(path)
    if r.status_code != 200:
        raise RuntimeError(f"{path}: {r.status_code} {r.text[:500]}")
    return r.content


def _first_plot_ms(client: TestClient, xid: int) -> float:
    """The first heatmap request renders it with matplotlib; later ones come from the cache."""
    t0 = time.perf_counter()
    _ok_page(client, f"/ui/experiments/{xid}/plots/heatmap.png")
    return 1e3 * (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--aspects", type=int, default=1000)
    p.add_argument("--edges", type=int, default=10_000)
    p.add_argument("--grid", type=int, default=17)
    p.add_argument("--repeats", type=int, default=15)
    args = p.parse_args(argv)
    print(json.dumps(run(args.aspects, args.edges, args.grid, args.repeats)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
