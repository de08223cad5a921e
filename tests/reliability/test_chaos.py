"""A sweep under injected faults: workers killed with kill -9 in the middle of trials (each one
replaced by a fresh worker) and the service killed and restarted, all during one sweep.

The issue's target: 0 lost or duplicated trials across 20 worker kills and 3 service restarts
(`make test-slow`); the default run injects 4 kills and 1 restart. "Lost": a trial missing, not
done, or dead. "Duplicated": a result accepted twice, seen three ways: the worker logs (one
accepted result per trial), the result hash (never changed once stored) and the memorised
Jacobian's run count (each accepted result adds exactly one).
"""

from __future__ import annotations

import time

import pytest

from tests.reliability.conftest import DemoDb
from tests.reliability.harness import (
    FINISHED,
    SLOW,
    Service,
    Worker,
    count,
    jacobian_runs,
    leased_to,
    post_trials,
    start_worker,
    trial_rows,
    wait_until,
)

pytestmark = [pytest.mark.sim]

LEASE_S = 2.0
LIVE_WORKERS = 2
MAX_ATTEMPTS = 12  # a trial may be hit by several kills; none should die of them


def restart_points(kills: int, restarts: int) -> set[int]:
    """After which kills (1-based) the service is restarted: spread evenly over the sweep."""
    return {kills * (k + 1) // (restarts + 1) for k in range(restarts)}


@pytest.mark.parametrize(
    ("kills", "restarts", "trials"),
    [
        pytest.param(4, 1, 8, id="4-kills-1-restart", marks=pytest.mark.timeout(420)),
        pytest.param(
            20, 3, 40, id="20-kills-3-restarts", marks=[pytest.mark.slow, pytest.mark.timeout(1500)]
        ),
    ],
)
def test_a_sweep_survives_worker_kills_and_service_restarts_exactly_once(
    service: Service,
    demo_db: DemoDb,
    workers: list[Worker],
    kills: int,
    restarts: int,
    trials: int,
) -> None:
    aspect = "hand-beside-tool"  # every trial funnels into it and posts its J_v
    runs_before = jacobian_runs(demo_db.path, demo_db.model_id, aspect)
    with service.client() as http:
        bodies = [{**SLOW, "seed": s, "max_attempts": MAX_ATTEMPTS} for s in range(trials)]
        ids = post_trials(http, demo_db.model_id, bodies)

    spawned = 0

    def spawn() -> Worker:
        nonlocal spawned
        w = start_worker(
            service.url, service.log.parent, f"w{spawned}", lease_s=LEASE_S, exit_when_idle=False
        )
        spawned += 1
        workers.append(w)
        return w

    def finished() -> bool:
        return all(row[0] == "done" for row in trial_rows(demo_db.path).values())

    live = [spawn() for _ in range(LIVE_WORKERS)]
    after = restart_points(kills, restarts)
    killed: list[int] = []  # the trial each killed worker was executing
    while len(killed) < kills:
        k = len(killed) + 1
        wait_until(
            lambda: finished() or any(leased_to(demo_db.path, w) for w in live),
            180,
            f"a worker in the middle of a trial (kill {k})",
        )
        victim = next((w for w in live if leased_to(demo_db.path, w)), None)
        assert victim is not None, f"the sweep ended after {k - 1} of {kills} kills"
        held = min(leased_to(demo_db.path, victim))
        victim.kill()
        live.remove(victim)
        if trial_rows(demo_db.path)[held][0] == "leased":  # not accepted just before the kill
            killed.append(held)
            if k in after:
                service.kill()
                time.sleep(1.0)  # the workers see it gone and back off
                service.start()
        live.append(spawn())

    wait_until(finished, 900, "every trial done")
    for w in live:
        w.kill()

    rows = trial_rows(demo_db.path)
    assert sorted(rows) == sorted(ids)  # nothing lost ...
    assert {row[0] for row in rows.values()} == {"done"}, rows  # ... and nothing dead
    assert all(row[2] for row in rows.values())  # every done trial holds its result's hash
    assert service.starts == 1 + restarts
    assert len(killed) == kills
    # each kill cut an attempt short: the trials it hit were claimed again
    assert sum(row[1] for row in rows.values()) >= trials + kills
    for tid in set(killed):
        assert rows[tid][1] >= 1 + killed.count(tid)
    logs = [w.text() for w in workers]
    accepted = count(FINISHED, logs)  # (a worker killed as its result went in never says so)
    assert set(accepted) <= set(ids) and len(accepted) >= trials - kills
    assert max(accepted.values()) == 1, accepted  # no result accepted twice ...
    # ... and none applied twice: one more J_v run per trial, not per execution
    assert jacobian_runs(demo_db.path, demo_db.model_id, aspect) == runs_before + trials
    assert "Traceback" not in "".join(logs)
    assert "database is locked" not in service.text()
