"""A hypothesis state machine over the worker protocol, checked against a reference model.

Every response code of claim / heartbeat / release / result is compared with a tiny in-memory
model of the lease rules; after every step each trial is queued, leased, done or dead, a done
trial has exactly one result, a dead one a reason, and attempts never exceed max_attempts.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from service.app import create_app
from service.settings import Settings
from tests.conftest import FakeClock
from tests.service.factories import result, screwdriver, trial


@dataclass
class Expected:
    status: str = "queued"
    attempts: int = 0
    max_attempts: int = 3
    token: str | None = None
    expires: Any = None
    lease_s: float = 0.0
    outcome: str | None = None


class LeaseProtocol(RuleBasedStateMachine):
    template: Path

    def __init__(self) -> None:
        super().__init__()
        self.dir = Path(tempfile.mkdtemp(prefix="atg-lease-"))
        shutil.copyfile(self.template, self.dir / "atg.db")
        self.clock = FakeClock()
        url = f"sqlite:///{self.dir / 'atg.db'}"
        self.app = create_app(Settings(database_url=url, migrate_on_start=False), clock=self.clock)
        self.client = TestClient(self.app)
        self.model_id = self.client.post("/models", json=screwdriver()).json()["id"]
        self.trials: dict[int, Expected] = {}
        self.tokens: list[str] = ["never-issued"]

    def teardown(self) -> None:
        self.client.close()
        self.app.state.sessions.dispose()
        shutil.rmtree(self.dir, ignore_errors=True)

    # --- the reference model -------------------------------------------------------------

    def _expected_claim(self) -> int | None:
        now = self.clock.now
        for t in self.trials.values():
            if t.status == "leased" and t.expires < now and t.attempts >= t.max_attempts:
                t.status, t.token = "dead", None
        for tid in sorted(self.trials):
            t = self.trials[tid]
            claimable = t.status == "queued" or (t.status == "leased" and t.expires < now)
            if claimable and t.attempts < t.max_attempts:
                return tid
        return None

    def _pick(self, data: st.DataObject) -> tuple[int, str]:
        """A trial and a token: usually its current one, sometimes any token ever issued."""
        tid = data.draw(st.sampled_from(sorted(self.trials)))
        current = self.trials[tid].token
        choices = st.sampled_from(self.tokens)
        if current is not None:
            choices = st.one_of(st.just(current), st.just(current), choices)
        return tid, data.draw(choices)

    # --- rules -------------------------------------------------------------------------------

    @rule(max_attempts=st.integers(1, 3))
    def submit(self, max_attempts: int) -> None:
        r = self.client.post("/trials", json=trial(self.model_id, max_attempts=max_attempts))
        assert r.status_code == 201
        self.trials[r.json()["id"]] = Expected(max_attempts=max_attempts)

    @rule(lease_s=st.sampled_from([1.0, 5.0, 20.0]))
    def claim(self, lease_s: float) -> None:
        want = self._expected_claim()
        r = self.client.post("/workers/claim", json={"worker_id": "w", "lease_s": lease_s})
        if want is None:
            assert r.status_code == 204, r.text
            return
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["trial"]["id"] == want
        t = self.trials[want]
        t.status, t.attempts, t.token = "leased", t.attempts + 1, body["lease_token"]
        t.lease_s, t.expires = lease_s, self.clock.now + timedelta(seconds=lease_s)
        self.tokens.append(body["lease_token"])

    @rule(seconds=st.sampled_from([0.5, 3.0, 10.0, 30.0]))
    def wait(self, seconds: float) -> None:
        self.clock.advance(seconds)

    @precondition(lambda self: bool(self.trials))
    @rule(data=st.data())
    def heartbeat(self, data: st.DataObject) -> None:
        tid, token = self._pick(data)
        t = self.trials[tid]
        ok = t.status == "leased" and t.token == token and t.expires >= self.clock.now
        r = self.client.post(f"/trials/{tid}/heartbeat", json={"lease_token": token})
        assert r.status_code == (200 if ok else 409), r.text
        if ok:
            t.expires = self.clock.now + timedelta(seconds=t.lease_s)

    @precondition(lambda self: bool(self.trials))
    @rule(data=st.data())
    def release(self, data: st.DataObject) -> None:
        tid, token = self._pick(data)
        t = self.trials[tid]
        ok = t.status == "leased" and t.token == token
        r = self.client.post(f"/trials/{tid}/release", json={"lease_token": token})
        assert r.status_code == (200 if ok else 409), r.text
        if ok:
            t.status, t.token, t.attempts = "queued", None, t.attempts - 1

    @precondition(lambda self: bool(self.trials))
    @rule(data=st.data(), outcome=st.sampled_from(["succeeded", "failed"]))
    def post_result(self, data: st.DataObject, outcome: str) -> None:
        tid, token = self._pick(data)
        t = self.trials[tid]
        body = {"lease_token": token, "result": result(outcome=outcome)}
        r = self.client.post(f"/trials/{tid}/result", json=body)
        if t.status == "done":
            same = t.token == token and t.outcome == outcome
            assert r.status_code == (200 if same else 409), r.text
        elif t.status == "leased" and t.token == token:
            assert r.status_code == 200, r.text
            t.status, t.outcome = "done", outcome
        else:
            assert r.status_code == 409, r.text

    # --- invariants --------------------------------------------------------------------------

    @invariant()
    def every_trial_is_in_a_known_state(self) -> None:
        listed = self.client.get("/trials", params={"limit": 500}).json()["items"]
        assert len(listed) == len(self.trials)
        for t in listed:
            assert t["status"] in ("queued", "leased", "done", "dead")
            assert 0 <= t["attempts"] <= t["max_attempts"]
            # Lists carry the result's outcome only (GET /trials/{id} has the result).
            if t["status"] == "done":
                assert t["outcome"] == self.trials[t["id"]].outcome
            else:
                assert t["outcome"] is None
            assert (t["dead_reason"] is not None) == (t["status"] == "dead")
            expected = self.trials[t["id"]]
            if expected.status == "dead":
                assert t["status"] == "dead"
            if t["status"] != "dead":
                assert t["status"] == expected.status
                assert t["attempts"] == expected.attempts


@pytest.fixture
def lease_machine(migrated_template: Path) -> type[LeaseProtocol]:
    LeaseProtocol.template = migrated_template
    return LeaseProtocol


def test_the_lease_protocol_matches_its_reference_model(
    lease_machine: type[LeaseProtocol],
) -> None:
    from hypothesis.stateful import run_state_machine_as_test

    run_state_machine_as_test(
        lease_machine,
        settings=settings(
            max_examples=25,
            stateful_step_count=25,
            deadline=None,
            derandomize=True,
            suppress_health_check=[HealthCheck.too_slow],
        ),
    )
