"""Replay a fixed sample of every experiment kind and fingerprint what the trials did.

Behaviour-preserving changes (refactors, contract moves) must give the same funnels for the
same seeds. This starts its own service on SQLite with one worker (so trials run in one order and
the J_v each posts back reaches the next in the same way), builds the models by demonstration,
submits small experiments of every kind (region-of-attraction grids for each aspect and noise
kind, the convergence test in probe-gn and paper mode, identification of both trial kinds with
every policy) plus one object-targets run, and writes every trial's result, with timings
removed, to --out. `--compare A.json B.json` prints the trials that differ.

    python -m benchmarks.replay --out atg-output/replay/before.json
    python -m benchmarks.replay --out atg-output/replay/after.json
    python -m benchmarks.replay --compare atg-output/replay/before.json atg-output/replay/after.json
    (--ignore stop leaves out a key a change added on purpose)

The last line printed is one JSON object: trials, digest, wall_s (or, with --compare, differing).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from sim_worker.remote.client import ServiceClient
from sim_worker.remote.local import LocalStack, console_script

#: Fields that are wall-clock measurements, not behaviour: dropped before comparing.
TIMING_KEYS = frozenset(
    {"decision_ms", "request_ms", "created_at", "updated_at", "completed_at", "at"}
)
#: Fields the service assigns per run (tokens, lease clocks).
RUN_KEYS = frozenset({"lease_token", "lease_expires_at", "worker_id"})


def _timing(key: str, value: Any) -> bool:
    """A wall-clock figure, or a summary figure derived from one (decision speed-ups)."""
    return key in TIMING_KEYS or key.endswith("_ms") or "speedup" in key


def _scrub(value: Any) -> Any:
    if isinstance(value, dict):
        if "faster" in str(value.get("target", "")):
            value = {k: v for k, v in value.items() if k not in ("value", "met")}
        return {
            k: _scrub(v)
            for k, v in sorted(value.items())
            if not _timing(k, v) and k not in RUN_KEYS
        }
    if isinstance(value, list):
        return [_scrub(v) for v in value]
    return value


def _build(stack: LocalStack, out: Path, obj: str, profile: str, name: str) -> int:
    built = subprocess.run(
        [console_script("atg-worker"), "demo-build", "--service", stack.url, "--object", obj,
         "--name", name, "--out", str(out / f"aspects-{name}"), "--noise-profile", profile],
        env=stack.env, capture_output=True, text=True, check=False,
    )  # fmt: skip
    if built.returncode != 0:
        raise SystemExit(f"demo-build {name} failed: {built.stderr.strip()[-800:]}")
    return int(built.stdout.strip().splitlines()[-1])


def _experiments(models: dict[str, int], objects: list[str]) -> list[dict[str, Any]]:
    bodies: list[dict[str, Any]] = []
    for profile in ("ideal", "realistic"):
        model = models[f"screwdriver-probe-gn-{profile}"]
        for aspect in ("hand-beside-tool", "pregrasp"):
            for noise in ("relative", "object", "post-slide"):
                bodies.append(
                    {
                        "kind": "roa",
                        "model_id": model,
                        "params": {
                            "aspect": aspect,
                            "noise": noise,
                            "grid_size": 3,
                            "half_range_m": 0.03,
                            "max_iterations": 200,
                            "noise_profile": profile,
                        },
                        "seed": 3,
                        "servo_mode": "probe-gn",
                    }
                )
        bodies.append(
            {
                "kind": "convergence",
                "model_id": model,
                "params": {
                    "slide1_magnitudes_m": [0.01],
                    "slide2_magnitudes_m": [0.002],
                    "directions": 4,
                    "max_iterations": 1000,
                    "noise_profile": profile,
                },
                "seed": 5,
                "servo_mode": "probe-gn",
            }
        )
    bodies.append(
        {
            "kind": "convergence",
            "model_id": models["screwdriver-paper-ideal"],
            "params": {
                "slide1_magnitudes_m": [0.005],
                "slide2_magnitudes_m": [0.001],
                "directions": 2,
                "max_iterations": 200,
                "noise_profile": "ideal",
            },
            "seed": 0,
            "servo_mode": "paper",
        }
    )
    candidates = [models[f"{o}-realistic"] for o in objects]
    for kind in ("identify", "identify-then-manipulate"):
        bodies.append(
            {
                "kind": "identification",
                "params": {
                    "models": candidates,
                    "scene_objects": ["awl", "chisel", "tin-red"],
                    "seeds_per_object": 1,
                    "policies": ["entropy", "random", "pouct"],
                    "trial_kind": kind,
                    "noise_profile": "realistic",
                    "max_actions": 6,
                },
                "seed": 11,
            }
        )
    return bodies


def _wait(client: ServiceClient, ids: list[int], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        states = [client.get_experiment(i)["status"] for i in ids]
        if all(s == "done" for s in states):
            return
        time.sleep(2.0)
    raise SystemExit(f"experiments {ids} did not finish within {timeout_s:.0f} s")


def _all_trials(client: ServiceClient) -> list[dict[str, Any]]:
    trials: list[dict[str, Any]] = []
    offset = 0
    while True:
        page = client.request("GET", "/trials", params={"limit": 50, "offset": offset}).json()
        for item in page["items"]:
            trials.append(client.request("GET", f"/trials/{item['id']}").json())
        offset += len(page["items"])
        if not page["items"] or offset >= page["total"]:
            return trials


def _object_targets(out: Path) -> dict[str, Any]:
    table = out / "object-targets-awl.md"
    done = subprocess.run(
        [console_script("atg-worker"), "object-targets", "--object", "awl", "--cases", "3",
         "--out", str(table)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    if done.returncode != 0:
        raise SystemExit(f"object-targets failed: {done.stderr.strip()[-800:]}")
    # The table's rows (not its timing lines) are the behaviour.
    rows = [line for line in table.read_text().splitlines() if line.startswith("|")]
    return {"object-targets-awl": rows}


def record(out_file: Path) -> dict[str, Any]:
    started = time.monotonic()
    work = out_file.with_suffix("")
    objects = ["screwdriver", "awl", "chisel", "hex-driver", "tin-red", "tin-blue"]
    with LocalStack(work) as stack:
        client = stack.start_service()
        models: dict[str, int] = {}
        for profile in ("ideal", "realistic"):
            name = f"screwdriver-probe-gn-{profile}"
            models[name] = _build(stack, work, "screwdriver", profile, name)
        models["screwdriver-paper-ideal"] = _build(
            stack, work, "screwdriver", "ideal", "screwdriver-paper-ideal"
        )
        for obj in objects:
            models[f"{obj}-realistic"] = _build(stack, work, obj, "realistic", f"{obj}-realistic")
        ids = [int(client.create_experiment(b)["id"]) for b in _experiments(models, objects)]
        with (work / "worker.log").open("wb") as log:
            worker = subprocess.Popen(
                [console_script("atg-worker"), "run", "--service", stack.url, "--workers", "1",
                 "--exit-when-idle", "--out", str(work / "worker")],
                env=stack.env, stdout=log, stderr=subprocess.STDOUT,
            )  # fmt: skip
        stack.processes.append(worker)
        _wait(client, ids, timeout_s=3 * 3600.0)
        trials = {str(t["id"]): _scrub(t) for t in _all_trials(client)}
        built = {
            name: _scrub(client.request("GET", f"/models/{i}").json())
            for name, i in sorted(models.items())
        }
        summaries = {str(i): _scrub(client.get_experiment(i)["summary"]) for i in ids}
    record = {
        "trials": trials,
        "models": built,
        "summaries": summaries,
        "object_targets": _object_targets(work),
    }
    out_file.parent.mkdir(parents=True, exist_ok=True)
    out_file.write_text(json.dumps(record, sort_keys=True, indent=1))
    digest = hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()
    return {"trials": len(trials), "digest": digest, "wall_s": time.monotonic() - started}


def _diff(a: Any, b: Any, path: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'after' if k not in a else 'before'}")
            else:
                _diff(a[k], b[k], f"{path}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _diff(x, y, f"{path}[{i}]", out)
    elif a != b:
        out.append(f"{path}: {str(a)[:80]} -> {str(b)[:80]}")


def _without(value: Any, keys: frozenset[str]) -> Any:
    if isinstance(value, dict):
        return {k: _without(v, keys) for k, v in value.items() if k not in keys}
    if isinstance(value, list):
        return [_without(v, keys) for v in value]
    return value


def compare(before: Path, after: Path, ignore: frozenset[str] = frozenset()) -> dict[str, Any]:
    """The differences of two recordings, without the keys in `ignore` (a field a change added
    on purpose, such as a funnel step's `stop`)."""
    a = _without(_scrub(json.loads(before.read_text())), ignore)
    b = _without(_scrub(json.loads(after.read_text())), ignore)
    differences: list[str] = []
    _diff(a, b, "", differences)
    for line in differences[:40]:
        print(line)
    return {"trials": len(a["trials"]), "differing": len(differences)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("atg-output/replay/replay.json"))
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    parser.add_argument(
        "--ignore", action="append", default=[], metavar="KEY", help="a key to leave out"
    )
    args = parser.parse_args(argv)
    if args.compare:
        before, after = args.compare
        summary = compare(before, after, ignore=frozenset(args.ignore))
    else:
        summary = record(args.out)
    print(json.dumps(summary))
    return 0 if summary.get("differing", 0) == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
