"""benchmarks/load.py as a short test: 64 concurrent clients against a real uvicorn for a few
seconds, mixing plans, belief updates (writes) and model reads: no errors, no stalls."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.reliability.harness import ROOT, clean_env


def run_load(*args: str, timeout_s: float) -> dict[str, object]:
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks.load", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=ROOT,
        env=clean_env(),
        check=False,
    )
    lines = done.stdout.strip().splitlines()
    assert lines, done.stderr
    phases = [json.loads(line) for line in lines]
    for phase in phases[:-1]:  # the closed-loop phase: as many requests as the service takes
        assert phase["errors"] == 0, phase["error_examples"]
        assert phase["max_ms"] < 10_000, phase
    summary: dict[str, object] = phases[-1]
    return summary


@pytest.mark.timeout(180)
def test_sixty_four_clients_for_a_few_seconds_get_no_errors_and_no_stalls() -> None:
    s = run_load(
        "--duration-s",
        "4",
        "--clients",
        "64",
        "--warmup-s",
        "1",
        "--max-rps-s",
        "3",
        timeout_s=150,
    )
    assert s["errors"] == 0, s["error_examples"]
    assert s["service_log_errors"] == 0
    assert isinstance(s["requests"], int) and s["requests"] > 100
    # Not the benchmark's target (CI shares the machine), but a stall (a request waiting on a
    # starved thread pool or a pool connection for seconds) fails it.
    assert isinstance(s["max_ms"], float) and s["max_ms"] < 10_000, s
    assert set(s["by_kind"]) == {"plan", "belief_update", "model_read"}  # type: ignore[arg-type]


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_full_load_benchmark_meets_its_targets() -> None:
    s = run_load("--duration-s", "60", timeout_s=600)
    print(json.dumps(s))
    assert s["errors"] == 0
    assert isinstance(s["rps"], float) and s["rps"] >= 300
    assert isinstance(s["p99_ms"], float) and s["p99_ms"] <= 100
