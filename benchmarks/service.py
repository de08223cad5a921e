"""Service benchmark: plan throughput and the claim path, against a real uvicorn on loopback.

    python -m benchmarks.service [--seconds 10] [--clients 4] [--trials 1000] [--workers 8]

One `atg-service serve` process over a temporary SQLite file. Part 1: a 100-aspect model is
created through the API and --clients client processes POST /models/{id}/plan for --seconds.
Part 2: --trials trials are queued and --workers processes claim them over HTTP until nothing is
left (timed from a common start, after the processes have started). Prints one JSON line per
part and a combined JSON line last.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

N_ASPECTS = 100


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(db_url: str, log: Path) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("ATG_")}
    cmd = [sys.executable, "-m", "service.cli", "serve", "--port", str(port)]
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [*cmd, "--database-url", db_url, "--log-level", "warning"],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
        )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                return proc, url
        except httpx.TransportError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError(f"service did not start: {log.read_text()}")


def graph_model(name: str, n: int, seed: int = 0) -> dict[str, Any]:
    """n aspects on a chain plus random shortcut slides; every aspect has a funnel."""
    rng = random.Random(seed)
    edges = [
        {"source": f"a{i}", "target": f"a{i + 1}", "action": "step", "error_bound_m": 0.004}
        for i in range(n - 1)
    ]
    seen = {(e["source"], e["target"]) for e in edges}
    while len(edges) < 3 * n:
        i, j = rng.randrange(n), rng.randrange(n)
        if i != j and (f"a{i}", f"a{j}") not in seen:
            seen.add((f"a{i}", f"a{j}"))
            edges.append(
                {
                    "source": f"a{i}",
                    "target": f"a{j}",
                    "action": "jump",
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
                "appearance": f"look{i % 7}",
            }
            for i in range(n)
        ],
        "actions": [
            {"name": "step", "kind": "slide", "controller": "relative_to_hand"},
            {"name": "jump", "kind": "slide", "controller": "relative_to_cloud_centre"},
            {"name": "servo", "kind": "funnel", "controller": "visual_servo"},
        ],
        "edges": edges,
    }


def _planner_client(
    url: str, model_id: int, k: int, start_at: float, stop_at: float, out: Any
) -> None:
    """One client process: sequential keep-alive requests between start_at and stop_at."""
    rng = random.Random(k)
    latencies: list[float] = []
    errors = 0
    with httpx.Client(base_url=url, timeout=10) as http:
        http.get("/healthz")
        while time.time() < start_at:
            time.sleep(0.001)
        while time.time() < stop_at:
            goal = f"a{rng.randrange(1, N_ASPECTS)}"
            body = {"goal": goal, "structure": "funnel-slide-funnel", "start": "a0"}
            t0 = time.perf_counter()
            r = http.post(f"/models/{model_id}/plan", json=body)
            latencies.append(time.perf_counter() - t0)
            if r.status_code != 200:
                errors += 1
    out.put((latencies, errors))


def bench_plan(url: str, model_id: int, seconds: float, clients: int) -> dict[str, Any]:
    """`clients` client processes (no GIL shared between clients), each with one connection."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    start_at = time.time() + 3.0  # after every process has imported and connected
    stop_at = start_at + seconds
    procs = [
        ctx.Process(target=_planner_client, args=(url, model_id, k, start_at, stop_at, out))
        for k in range(clients)
    ]
    for p in procs:
        p.start()
    results = [out.get(timeout=seconds + 120) for _ in procs]
    for p in procs:
        p.join(timeout=30)
    lat = np.array([x for ls, _ in results for x in ls]) * 1000
    return {
        "plan_rps": round(len(lat) / seconds, 1),
        "p50_ms": round(float(np.percentile(lat, 50)), 2),
        "p99_ms": round(float(np.percentile(lat, 99)), 2),
        "errors": int(sum(e for _, e in results)),
        "plan_requests": len(lat),
        "plan_clients": clients,
    }


def _claimer(url: str, worker: str, start_at: float, out: Any) -> None:
    claimed: list[int] = []
    lock_errors = 0
    other_errors = 0
    with httpx.Client(base_url=url, timeout=30) as http:
        http.get("/healthz")
        while time.time() < start_at:
            time.sleep(0.001)
        while True:
            r = http.post("/workers/claim", json={"worker_id": worker, "lease_s": 600})
            if r.status_code == 204:
                break
            if r.status_code == 200:
                claimed.append(int(r.json()["trial"]["id"]))
            elif r.status_code == 503:
                lock_errors += 1
            else:
                other_errors += 1
                if other_errors > 50:
                    break
    out.put((claimed, lock_errors, other_errors, time.time()))


def bench_claims(url: str, n_trials: int, workers: int) -> dict[str, Any]:
    with httpx.Client(base_url=url, timeout=30) as http:
        mid = http.post("/models", json=graph_model("claims", 10)).json()["id"]
        for i in range(n_trials):
            body = {
                "model_id": mid,
                "start": "a0",
                "goal": "a9",
                "structure": "funnel-slide-funnel",
                "seed": i,
            }
            r = http.post("/trials", json=body)
            r.raise_for_status()
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    start_at = time.time() + 3.0
    procs = [
        ctx.Process(target=_claimer, args=(url, f"w{k}", start_at, out)) for k in range(workers)
    ]
    for p in procs:
        p.start()
    results = [out.get(timeout=600) for _ in procs]
    elapsed = max(r[3] for r in results) - start_at
    for p in procs:
        p.join(timeout=30)
    ids = [i for claimed, _, _, _ in results for i in claimed]
    return {
        "claims_per_s": round(len(ids) / elapsed, 1),
        "claimed": len(ids),
        "queued": n_trials,
        "duplicate_claims": len(ids) - len(set(ids)),
        "lock_errors": int(sum(r[1] for r in results)),
        "other_errors": int(sum(r[2] for r in results)),
        "claim_workers": workers,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--clients", type=int, default=4)
    p.add_argument("--trials", type=int, default=1000)
    p.add_argument("--workers", type=int, default=8)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="atg-bench-") as tmp:
        db_url = f"sqlite:///{Path(tmp) / 'atg.db'}"
        proc, url = start_server(db_url, Path(tmp) / "server.log")
        try:
            r = httpx.post(f"{url}/models", json=graph_model("bench", N_ASPECTS), timeout=30)
            r.raise_for_status()
            plan = bench_plan(url, int(r.json()["id"]), args.seconds, args.clients)
            print(json.dumps(plan), flush=True)
            claims = bench_claims(url, args.trials, args.workers)
            print(json.dumps(claims), flush=True)
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    print(json.dumps({**plan, **claims}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
