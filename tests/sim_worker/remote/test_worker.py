"""The worker's side of the lease protocol against a real `atg-service serve` process."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from planner.contract import TrialResultIn
from planner.enums import Outcome
from sim_worker.errors import LeaseLost, ServiceRejected, ServiceUnavailable
from sim_worker.remote.client import ServiceClient
from sim_worker.remote.lease import Lease
from tests.conftest import LiveServer, free_port, start_server, stop_server

WORKER = str(Path(sys.executable).with_name("atg-worker"))
TOKEN = "a-long-test-token-0123456789"
MODEL = {
    "name": "two",
    "aspects": [
        {"name": "a", "epsilon_radius_m": 0.002, "roa_radius_m": 0.0, "appearance": "A"},
        {"name": "b", "epsilon_radius_m": 0.002, "roa_radius_m": 0.02, "appearance": "B"},
    ],
    "actions": [{"name": "go", "kind": "slide", "controller": "relative_to_hand"}],
    "edges": [{"source": "a", "target": "b", "action": "go", "error_bound_m": 0.01}],
}


@pytest.fixture
def secured(tmp_path: Path, db_url: str) -> Iterator[LiveServer]:
    server = start_server(db_url, tmp_path / "server.log", env={"ATG_API_TOKEN": TOKEN})
    yield server
    stop_server(server)


def _queue_trial(client: ServiceClient, **fields: object) -> int:
    model = client.create_model(MODEL)
    trial = client.create_trial(
        {"model_id": model.id, "start": "a", "goal": "b", "structure": "slide-slide", **fields}
    )
    return trial.id


def test_a_claimed_trial_carries_its_own_iteration_cap_which_the_spec_reads(
    secured: LiveServer,
) -> None:
    from sim_worker.trial.spec import TrialSpec

    with ServiceClient(secured.url, token=TOKEN) as client:
        trial_id = _queue_trial(client, max_iterations=42, noise={"start_offset_m": [0.001, 0.0]})
        claimed = client.claim("w", lease_s=30)
        assert claimed is not None and claimed.trial.id == trial_id
        trial = claimed.trial.model_dump(mode="json")
        assert trial["max_iterations"] == 42 and "max_iterations" not in trial["noise"]
        spec = TrialSpec.from_trial(trial)
        assert spec.max_iterations == 42 and spec.start_offset_m == (0.001, 0.0)


def test_an_unreachable_service_is_reported_after_the_retry_window() -> None:
    port = free_port()  # nothing listens there
    started = time.monotonic()
    with (
        ServiceClient(f"http://127.0.0.1:{port}", retry_s=0.5) as client,
        pytest.raises(ServiceUnavailable, match="not reachable"),
    ):
        client.health()
    assert time.monotonic() - started < 3.0


def test_a_missing_or_wrong_token_says_what_to_do(secured: LiveServer) -> None:
    with ServiceClient(secured.url) as anonymous, pytest.raises(ServiceRejected) as no_token:
        anonymous.create_model(MODEL)
    assert no_token.value.status == 401 and "--token" in str(no_token.value)
    with ServiceClient(secured.url, token="wrong") as wrong, pytest.raises(ServiceRejected) as bad:
        wrong.create_model(MODEL)
    assert bad.value.status == 403 and "refused" in str(bad.value)


def test_the_worker_cli_refuses_a_wrong_token_in_one_line(secured: LiveServer) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ATG_")}
    done = subprocess.run(
        [WORKER, "run", "--service", secured.url, "--token", "wrong", "--connect-s", "2"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "403" in lines[0], done.stderr


def test_a_lease_taken_over_by_another_worker_is_noticed_and_its_result_refused(
    secured: LiveServer,
) -> None:
    with (
        ServiceClient(secured.url, token=TOKEN) as first,
        ServiceClient(secured.url, token=TOKEN) as second,
    ):
        trial_id = _queue_trial(first)
        mine = first.claim("first", lease_s=1.0)  # the shortest lease a claim may ask for
        assert mine is not None and mine.trial.id == trial_id
        time.sleep(1.5)  # the lease expires on the server's clock
        theirs = second.claim("second", lease_s=30)
        assert theirs is not None and theirs.trial.id == trial_id

        with Lease(first, trial_id, mine.lease_token, lease_s=1.0) as lease:
            assert lease.lost.wait(timeout=5.0)
        assert "lease lost" in lease.lost_reason

        result = TrialResultIn(outcome=Outcome.FAILED, reason="late")
        with pytest.raises(LeaseLost):
            first.post_result(trial_id, mine.lease_token, result)
        accepted = result.model_copy(update={"reason": "on time"})
        second.post_result(trial_id, theirs.lease_token, accepted)
        second.post_result(trial_id, theirs.lease_token, accepted)  # a repeat: no-op
        done = httpx.get(
            f"{secured.url}/trials/{trial_id}", headers={"Authorization": f"Bearer {TOKEN}"}
        ).json()
        assert done["status"] == "done" and done["result"]["reason"] == "on time"


def test_heartbeats_keep_a_short_lease_alive(secured: LiveServer) -> None:
    with ServiceClient(secured.url, token=TOKEN) as client:
        trial_id = _queue_trial(client)
        claimed = client.claim("w", lease_s=1.0)  # the shortest lease a claim may ask for
        assert claimed is not None
        with Lease(client, trial_id, claimed.lease_token, lease_s=1.0) as lease:
            time.sleep(3.0)  # three lease lengths
            assert not lease.lost.is_set()
            assert client.claim("thief", lease_s=10) is None


def test_a_result_the_service_rejects_ends_the_trial_failed_with_the_rejection(
    secured: LiveServer,
) -> None:
    from sim_worker.remote.worker import REJECTED, WorkerConfig, _run_one
    from sim_worker.trial.result import failed_body

    class OutOfBounds:
        """Builds a result the schema refuses (a tool 2 km away), as an unstable simulation did."""

        def run(self, trial: dict[str, object], stop: object = None) -> TrialResultIn:
            body = failed_body("the funnel did not converge")
            return body.model_copy(update={"final_error_xy_cm": 2e5})  # not validated here

    with ServiceClient(secured.url, token=TOKEN) as client:
        trial_id = _queue_trial(client)
        claimed = client.claim("w", lease_s=30)
        assert claimed is not None
        config = WorkerConfig(service_url=secured.url, token=TOKEN, worker_id="w", lease_s=30)
        lines: list[str] = []
        _run_one(client, OutOfBounds(), claimed, config, "w", lines.append)  # type: ignore[arg-type]
        trial = client.get_trial(trial_id)
    assert trial.status == "done" and trial.result is not None, lines
    assert trial.result.outcome == "failed"
    assert trial.result.reason is not None and trial.result.reason.startswith(REJECTED)
    assert "final_error_xy_cm" in trial.result.reason
    assert any("result rejected" in line for line in lines)
