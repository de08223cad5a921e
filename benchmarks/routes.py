"""Route benchmark: every GET, next-action and plan on the largest model the limits allow.

    python -m benchmarks.routes [--deadline-s 3] [--keep]

One `atg-service serve` over a temporary SQLite file, with ATG_DECISION_DEADLINE_S set. A model
at the ModelIn limits (5,000 aspects, 1,000 actions, 50,000 edges) is posted, with a belief over
it and one trial. Every GET route is timed twice (cold, then warm caches), and every decision
(next-action under each policy, plan from a start and from the belief) once each. One line per
request, then one JSON line last: the worst GET and decision times, the service's peak RSS
(VmHWM) and whether the targets hold (every GET <= 2 s, decisions <= deadline + 0.5 s, RSS <=
1 GiB).
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import httpx

from benchmarks.load import rss_mb, start_service
from planner.contract.models import ModelIn

N_ASPECTS = ModelIn.model_fields["aspects"].metadata[-1].max_length
N_ACTIONS = ModelIn.model_fields["actions"].metadata[-1].max_length
N_EDGES = ModelIn.model_fields["edges"].metadata[-1].max_length
GET_TARGET_S = 2.0
DECISION_SLACK_S = 0.5
RSS_TARGET_MB = 1024.0


def limits_model(
    name: str = "limits",
    n_aspects: int = N_ASPECTS,
    n_actions: int = N_ACTIONS,
    n_edges: int = N_EDGES,
    labels: int = 100,
    seed: int = 0,
) -> dict[str, Any]:
    """A ModelIn body: a chain of slides a0 -> a1 -> ... plus random slide edges, one funnel
    action, `labels` appearance labels shared round-robin by the aspects."""
    rng = random.Random(seed)
    slides = n_actions - 1
    edges = [
        {
            "source": f"a{i}",
            "target": f"a{i + 1}",
            "action": f"s{i % slides}",
            "error_bound_m": 0.004,
        }
        for i in range(min(n_aspects - 1, n_edges))
    ]
    seen = {(e["source"], e["target"], e["action"]) for e in edges}
    while len(edges) < n_edges:
        i, j, k = rng.randrange(n_aspects), rng.randrange(n_aspects), rng.randrange(slides)
        key = (f"a{i}", f"a{j}", f"s{k}")
        if i != j and key not in seen:
            seen.add(key)
            edges.append(
                {
                    "source": key[0],
                    "target": key[1],
                    "action": key[2],
                    "error_bound_m": round(rng.uniform(0.002, 0.03), 4),
                    "successes": rng.randrange(10),
                    "failures": rng.randrange(5),
                }
            )
    return {
        "name": name,
        "aspects": [
            {
                "name": f"a{i}",
                "epsilon_radius_m": 0.002,
                "roa_radius_m": 0.01,
                "appearance": f"look{i % labels}",
            }
            for i in range(n_aspects)
        ],
        "actions": [
            *(
                {"name": f"s{i}", "kind": "slide", "controller": "relative_to_hand"}
                for i in range(slides)
            ),
            {"name": "servo", "kind": "funnel", "controller": "visual_servo"},
        ],
        "edges": edges,
    }  # fmt: skip


def peak_rss_mb(pid: int) -> float:
    """The process's peak resident set size so far (VmHWM), MiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmHWM for pid {pid}")


def timed(http: httpx.Client, pid: int, method: str, path: str, body: Any = None) -> dict[str, Any]:
    t0 = time.perf_counter()
    r = http.request(method, path, json=body)
    seconds = time.perf_counter() - t0
    row: dict[str, Any] = {
        "route": f"{method} {path}",
        "status": r.status_code,
        "s": round(seconds, 3),
        "bytes": len(r.content),
        "rss_mb": round(rss_mb(pid)),
        "peak_mb": round(peak_rss_mb(pid)),
    }
    if r.headers.get("content-type", "").startswith("application/json") and path.endswith(
        ("next-action", "plan")
    ):
        data = r.json()
        for key in ("truncated", "truncated_reason", "searched_horizon", "simulations", "detail"):
            if key in data:
                row[key] = data[key]
    print(json.dumps(row), flush=True)
    return row


def seed(http: httpx.Client, pid: int) -> tuple[int, int, int]:
    """(model id, belief id, trial id) on a fresh service."""
    t0 = time.perf_counter()
    r = http.post("/models", json=limits_model())
    r.raise_for_status()
    mid = int(r.json()["id"])
    print(json.dumps({"route": "POST /models", "status": r.status_code,
                      "s": round(time.perf_counter() - t0, 3),
                      "peak_mb": round(peak_rss_mb(pid))}), flush=True)  # fmt: skip
    belief = http.post("/beliefs", json={"models": [mid]})
    belief.raise_for_status()
    trial = http.post(
        "/trials",
        json={"model_id": mid, "start": "a0", "goal": "a3", "structure": "funnel-slide-funnel"},
    )
    trial.raise_for_status()
    return mid, int(belief.json()["id"]), int(trial.json()["id"])


def get_paths(mid: int, bid: int, tid: int, edge_id: int) -> list[str]:
    return [
        "/healthz",
        "/models",
        f"/models/{mid}",
        f"/models/{mid}/aspects",
        f"/models/{mid}/aspects/a4999",
        f"/models/{mid}/edges",
        f"/models/{mid}/edges/{edge_id}",
        f"/models/{mid}/analysis",
        f"/models/{mid}/analysis?goals=a4000",
        f"/beliefs/{bid}",
        f"/beliefs/{bid}/history",
        "/trials?limit=500",
        f"/trials/{tid}",
        "/experiments",
        "/ui/models",
        f"/ui/models/{mid}",
        "/ui/trials",
        f"/ui/trials/{tid}",
        "/ui/experiments",
    ]


DECISIONS: list[tuple[str, dict[str, Any]]] = [
    ("next-action", {"policy": "entropy", "horizon": 1}),
    ("next-action", {"policy": "entropy"}),  # the default horizon, 2
    ("next-action", {"policy": "entropy", "horizon": 3}),
    ("next-action", {"policy": "pouct", "pouct_sims": 10, "pouct_depth": 2, "seed": 1}),
    ("next-action", {"policy": "pouct", "seed": 1}),
    ("next-action", {"policy": "pouct", "pouct_sims": 100_000, "pouct_depth": 20, "seed": 1}),
    ("next-action", {"policy": "random", "seed": 1}),
    ("plan", {"goal": "a4999", "structure": "funnel-slide-funnel", "start": "a0"}),
    ("plan", {"goal": "a4999", "structure": "slide-slide", "start": "a0"}),
    ("plan", {"goal": "a4999", "structure": "funnel-slide-funnel",
              "belief": {"a0": 0.5, "a7": 0.5}}),
]  # fmt: skip


def run(url: str, pid: int) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    with httpx.Client(base_url=url, timeout=600) as http:
        mid, bid, tid = seed(http, pid)
        # A fresh database: the first edge's id is 1.
        gets = [timed(http, pid, "GET", p) for _ in range(2) for p in get_paths(mid, bid, tid, 1)]
        decisions = []
        for kind, body in DECISIONS:
            path = f"/beliefs/{bid}/next-action" if kind == "next-action" else f"/models/{mid}/plan"
            decisions.append({**timed(http, pid, "POST", path, body), "body": body})
    return gets, decisions


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.routes", description=__doc__)
    p.add_argument("--deadline-s", type=float, default=3.0, help="ATG_DECISION_DEADLINE_S")
    p.add_argument("--keep", action="store_true", help="keep the database and the service log")
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="atg-routes-"))
    proc, url = start_service(
        f"sqlite:///{tmp / 'routes.db'}",
        tmp / "service.log",
        {"ATG_DECISION_DEADLINE_S": str(args.deadline_s)},
    )
    try:
        gets, decisions = run(url, proc.pid)
        rss = peak_rss_mb(proc.pid)
    finally:
        proc.terminate()
        proc.wait(30)
    worst_get = max(gets, key=lambda r: r["s"])
    worst_decision = max(decisions, key=lambda r: r["s"])
    failed = [r["route"] for r in gets + decisions if r["status"] >= 500]
    summary = {
        "model": {"aspects": N_ASPECTS, "actions": N_ACTIONS, "edges": N_EDGES},
        "deadline_s": args.deadline_s,
        "worst_get": worst_get["route"],
        "worst_get_s": worst_get["s"],
        "worst_decision": f"{worst_decision['route']} {json.dumps(worst_decision['body'])}",
        "worst_decision_s": worst_decision["s"],
        "peak_rss_mb": round(rss, 1),
        "server_errors": failed,
        "targets_met": worst_get["s"] <= GET_TARGET_S
        and worst_decision["s"] <= args.deadline_s + DECISION_SLACK_S
        and rss <= RSS_TARGET_MB
        and not failed,
    }
    if not args.keep:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
