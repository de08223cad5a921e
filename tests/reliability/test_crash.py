"""Crash safety with real processes: kill -9 workers and the service in the middle of trials.

The lease protocol (docs/contract.md) promises at-least-once execution with exactly one accepted
result per trial, bounded attempts (an exhausted trial is dead with a reason, never dropped), and
no loss of anything queued or finished when the service dies (SQLite WAL).
"""

from __future__ import annotations

import signal
import time

import httpx
import pytest

from tests.reliability.conftest import DemoDb
from tests.reliability.harness import (
    EXECUTING,
    FINISHED,
    FULL,
    QUICK,
    SLOW,
    Service,
    Worker,
    count,
    holds,
    jacobian_runs,
    post_trials,
    query,
    start_worker,
    trial_rows,
    wait_until,
)
from tests.service.factories import result

pytestmark = [pytest.mark.sim, pytest.mark.timeout(300)]

LEASE_S = 2.0
DEAD_REASON = "lease expired on all 3 of max_attempts=3 attempts"


def test_a_worker_killed_mid_trial_loses_its_lease_and_another_completes_it_exactly_once(
    service: Service, demo_db: DemoDb, workers: list[Worker], tmp_path: object
) -> None:
    runs_before = jacobian_runs(demo_db.path, demo_db.model_id, "hand-beside-tool")
    with service.client() as http:
        (tid,) = post_trials(http, demo_db.model_id, [{**SLOW, "seed": 1}])
        first = start_worker(service.url, service.log.parent, "w1", lease_s=LEASE_S)
        workers.append(first)
        wait_until(lambda: holds(first, tid), 90, "w1 to start executing the trial")
        first.kill()
        assert http.get(f"/trials/{tid}").json()["status"] == "leased"

        # Not --exit-when-idle: the trial is not claimable until the dead worker's lease expires.
        second = start_worker(
            service.url,
            service.log.parent,
            "w2",
            lease_s=LEASE_S,
            exit_when_idle=False,
            extra=["--max-trials", "1"],
        )
        workers.append(second)
        assert second.wait(180) == 0, second.text()
        trial = http.get(f"/trials/{tid}").json()

    assert trial["status"] == "done" and trial["attempts"] == 2
    assert trial["result"]["outcome"] == "succeeded", trial["result"]["reason"]
    logs = [first.text(), second.text()]
    assert count(EXECUTING, logs)[tid] == 2  # executed twice (at least once) ...
    assert count(FINISHED, logs)[tid] == 1  # ... accepted once,
    assert count(FINISHED, [second.text()])[tid] == 1  # from the worker that holds the lease
    # ... and applied once: each accepted result adds one run to the learned Jacobian.
    assert jacobian_runs(demo_db.path, demo_db.model_id, "hand-beside-tool") == runs_before + 1


def test_a_trial_that_kills_every_worker_holding_it_ends_dead_with_the_reason(
    service: Service, demo_db: DemoDb, workers: list[Worker]
) -> None:
    with service.client() as http:
        (poison,) = post_trials(http, demo_db.model_id, [{**SLOW, "seed": 2, "max_attempts": 3}])
        for attempt in (1, 2, 3):
            w = start_worker(
                service.url,
                service.log.parent,
                f"victim{attempt}",
                lease_s=LEASE_S,
                exit_when_idle=False,
            )
            workers.append(w)
            wait_until(lambda w=w: holds(w, poison), 90, f"victim{attempt} to hold the trial")
            w.kill()
            trial = http.get(f"/trials/{poison}").json()
            assert (trial["status"], trial["attempts"]) == ("leased", attempt)

        time.sleep(LEASE_S + 1.0)  # the last lease runs out
        (other,) = post_trials(http, demo_db.model_id, [{**QUICK, "seed": 3}])
        survivor = start_worker(service.url, service.log.parent, "survivor", lease_s=LEASE_S)
        workers.append(survivor)
        assert survivor.wait(120) == 0, survivor.text()
        dead = http.get(f"/trials/{poison}").json()
        listed = http.get("/trials", params={"status": "dead"}).json()
        done = http.get(f"/trials/{other}").json()

    assert dead["status"] == "dead" and dead["attempts"] == 3
    assert dead["dead_reason"] == DEAD_REASON
    assert dead["result"] is None
    assert [t["id"] for t in listed["items"]] == [poison] and listed["total"] == 1
    assert done["status"] == "done"  # the worker carried on with the healthy trial
    assert count(EXECUTING, [survivor.text()])[poison] == 0


def test_the_service_killed_and_restarted_mid_sweep_loses_nothing(
    service: Service, demo_db: DemoDb, workers: list[Worker]
) -> None:
    n = 6
    with service.client() as http:
        # Quick ones first, slow ones last: a trial is surely in flight when the service dies.
        bodies = [{**(QUICK if s < n - 2 else SLOW), "seed": s} for s in range(n)]
        ids = post_trials(http, demo_db.model_id, bodies)
    for name in ("a", "b"):
        workers.append(start_worker(service.url, service.log.parent, name, lease_s=30))

    def done_count() -> int:
        return sum(1 for s, _, _ in trial_rows(demo_db.path).values() if s == "done")

    wait_until(lambda: done_count() >= 2, 120, "two trials done before the crash")
    # Crash while a worker is in the middle of a trial.
    wait_until(lambda: any(holds(w, t) for w in workers for t in ids), 60, "a trial in flight")
    before = {t: row for t, row in trial_rows(demo_db.path).items() if row[0] == "done"}
    service.kill()
    time.sleep(3.0)
    after_crash = trial_rows(demo_db.path)
    service.start()
    for w in workers:
        assert w.wait(240) == 0, w.text()

    rows = trial_rows(demo_db.path)
    assert set(after_crash) == set(ids)  # nothing queued was lost
    for tid, row in before.items():
        assert rows[tid] == row  # nothing finished was lost or changed
    assert all(rows[t][0] == "done" for t in ids), rows
    logs = [w.text() for w in workers]
    finished = count(FINISHED, logs)
    assert set(finished) == set(ids)
    # The worker that was posting (or heartbeating) across the crash retried until it got in.
    assert "Traceback" not in "".join(logs)


def test_a_worker_whose_lease_was_taken_stops_and_its_late_result_is_refused(
    service: Service, demo_db: DemoDb, workers: list[Worker]
) -> None:
    with service.client() as http:
        (tid,) = post_trials(http, demo_db.model_id, [{**FULL, "seed": 4}])
        frozen = start_worker(service.url, service.log.parent, "frozen", lease_s=LEASE_S)
        workers.append(frozen)
        wait_until(lambda: holds(frozen, tid), 90, "the first worker to hold the trial")
        frozen.process.send_signal(signal.SIGSTOP)  # no heartbeats: the lease runs out
        try:
            time.sleep(LEASE_S + 1.0)
            taker = start_worker(
                service.url,
                service.log.parent,
                "taker",
                lease_s=30,
                exit_when_idle=False,
                extra=["--max-trials", "1"],
            )
            workers.append(taker)
            assert taker.wait(180) == 0, taker.text()
        finally:
            frozen.process.send_signal(signal.SIGCONT)
        accepted = trial_rows(demo_db.path)[tid]
        assert frozen.wait(120) == 0, frozen.text()
        trial = http.get(f"/trials/{tid}").json()

    assert accepted[0] == "done" and accepted[1] == 2
    assert trial_rows(demo_db.path)[tid] == accepted  # the late worker changed nothing
    assert trial["result"]["outcome"] == "succeeded"
    text = frozen.text()
    assert "abandoned" in text or "result refused" in text, text
    assert count(FINISHED, [text])[tid] == 0
    assert count(FINISHED, [taker.text()])[tid] == 1


def test_a_late_result_on_an_expired_and_retaken_lease_is_refused_over_http(
    service: Service, demo_db: DemoDb
) -> None:
    with service.client() as late, service.client() as taker:
        (tid,) = post_trials(late, demo_db.model_id, [{**QUICK, "seed": 5}])
        a = late.post("/workers/claim", json={"worker_id": "late", "lease_s": 1.0}).json()
        assert a["trial"]["id"] == tid
        time.sleep(1.5)  # the lease can only have expired: the sleep is the lower bound
        hb = late.post(f"/trials/{tid}/heartbeat", json={"lease_token": a["lease_token"]})
        assert hb.status_code == 409  # expired
        b = taker.post("/workers/claim", json={"worker_id": "taker", "lease_s": 60}).json()
        assert b["trial"]["id"] == tid and b["trial"]["attempts"] == 2

        mine, theirs = result(error_m=0.001), result(error_m=0.002)
        r = late.post(
            f"/trials/{tid}/result", json={"lease_token": a["lease_token"], "result": mine}
        )
        assert r.status_code == 409, r.text
        accepted = taker.post(
            f"/trials/{tid}/result", json={"lease_token": b["lease_token"], "result": theirs}
        )
        assert accepted.status_code == 200 and accepted.json()["status"] == "done"
        stored = trial_rows(demo_db.path)[tid]
        edges_before = query(demo_db.path, "SELECT * FROM edges ORDER BY id")

        for body in (
            {"lease_token": a["lease_token"], "result": mine},  # late, stale token
            {"lease_token": a["lease_token"], "result": theirs},  # stale token, same result
            {"lease_token": b["lease_token"], "result": mine},  # current token, other result
        ):
            assert late.post(f"/trials/{tid}/result", json=body).status_code == 409
        again = taker.post(
            f"/trials/{tid}/result", json={"lease_token": b["lease_token"], "result": theirs}
        )
        assert again.status_code == 200  # the same result again: a no-op
        assert (
            late.post(f"/trials/{tid}/release", json={"lease_token": a["lease_token"]}).status_code
            == 409
        )
        final = late.get(f"/trials/{tid}").json()

    assert trial_rows(demo_db.path)[tid] == stored
    assert query(demo_db.path, "SELECT * FROM edges ORDER BY id") == edges_before
    assert final["result"]["edge_outcomes"][0]["error_m"] == pytest.approx(0.002)


def test_an_expired_lease_nobody_took_over_still_accepts_its_result(
    service: Service, demo_db: DemoDb
) -> None:
    with httpx.Client(base_url=service.url, timeout=30) as http:
        (tid,) = post_trials(http, demo_db.model_id, [{**QUICK, "seed": 6}])
        a = http.post("/workers/claim", json={"worker_id": "slow", "lease_s": 1.0}).json()
        time.sleep(1.5)  # the lease can only have expired: the sleep is the lower bound
        hb = http.post(f"/trials/{tid}/heartbeat", json={"lease_token": a["lease_token"]})
        assert hb.status_code == 409  # expired, and nobody took it over
        r = http.post(
            f"/trials/{tid}/result", json={"lease_token": a["lease_token"], "result": result()}
        )
        assert r.status_code == 200 and r.json()["status"] == "done" and r.json()["attempts"] == 1


@pytest.mark.slow
def test_a_service_outage_past_the_retries_mid_trial_is_not_recorded_as_an_outcome(
    service: Service, demo_db: DemoDb, workers: list[Worker]
) -> None:
    """The service frozen (SIGSTOP) while a worker is between a slide and its belief update,
    for longer than the worker's 30 s of retries: the trial is abandoned to its lease and run
    again, not posted as a failure of the plan."""
    assert service.process is not None
    with service.client() as http:
        (tid,) = post_trials(http, demo_db.model_id, [{**FULL, "seed": 7}])
        w = start_worker(
            service.url,
            service.log.parent,
            "patient",
            lease_s=LEASE_S,
            exit_when_idle=False,
            extra=["--max-trials", "1"],
        )
        workers.append(w)
        wait_until(lambda: holds(w, tid), 90, "the worker to start the trial")
        service.process.send_signal(signal.SIGSTOP)
        try:
            wait_until(lambda: "abandoned" in w.text(), 90, "the worker to give the trial up")
        finally:
            service.process.send_signal(signal.SIGCONT)
        assert w.wait(180) == 0, w.text()
        trial = http.get(f"/trials/{tid}").json()
    assert "the service became unavailable" in w.text()
    assert trial["status"] == "done" and trial["attempts"] == 2
    assert trial["result"]["outcome"] == "succeeded", trial["result"]["reason"]
