"""Every route does bounded work (issue 25, the API half). Each test reproduces one defect the
probe found and fails on the code before the fix: its docstring says how it failed there.

The decision tests use a model whose horizon-2 look-ahead takes about 25 s unbounded on this
machine (800 aspects, 200 actions, 4,000 edges, 20 labels); its horizon 1 takes 0.2 s.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from benchmarks.routes import limits_model
from db.repo.trials import NOT_CANCELLABLE
from service.experiments.identification import MAX_CASES
from tests.conftest import start_server, stop_server
from tests.service.factories import result, row_counts, screwdriver, trial
from tests.service.routers.test_experiments import _funnel_result, _model, _roa

#: A truncated decision returns within its deadline plus this: the request's own reads and
#: writes around the search, which take seconds when other jobs share the cores; still well
#: short of what the unbounded search took (decision 0040).
SLACK_S = 5.0
SLOW = {"n_aspects": 800, "n_actions": 200, "n_edges": 4000, "labels": 20}


def _slow_belief(http: TestClient | httpx.Client) -> int:
    r = http.post("/models", json=limits_model("slow", **SLOW))
    assert r.status_code == 201, r.text[:300]
    r = http.post("/beliefs", json={"models": [r.json()["id"]]})
    assert r.status_code == 201, r.text[:300]
    return int(r.json()["id"])


def test_listing_edges_is_linear_in_the_edges(client: TestClient) -> None:
    """Before: convert.edge_out rebuilt the aspect and action name maps for every edge, so the
    same 2,000 edges took about 20 times longer on a model of 4,000 aspects than on one of 200
    (90 s on a model at the limits)."""
    times = []
    for name, n_aspects in (("few", 200), ("many", 4000)):
        body = limits_model(name, n_aspects=n_aspects, n_actions=100, n_edges=2000)
        mid = client.post("/models", json=body).json()["id"]
        client.get(f"/models/{mid}/edges")  # warm
        # The fastest of five: one pause of the machine (a GC, a WAL checkpoint, a neighbour)
        # is not the route's work.
        runs = []
        for _ in range(5):
            t0 = time.perf_counter()
            r = client.get(f"/models/{mid}/edges")
            runs.append(time.perf_counter() - t0)
            assert r.status_code == 200 and len(r.json()) == 2000
        times.append(min(runs))
    few_s, many_s = times
    assert many_s <= 3.0 * few_s + 0.3, (few_s, many_s)


def test_next_action_answers_by_its_deadline_with_the_best_action_so_far(
    make_client: Callable[..., TestClient],
) -> None:
    """Before: no deadline, the horizon-2 look-ahead ran its 25 s (6 minutes at the limits)
    and the reply had no `truncated`. The app's caches are warmed under a generous deadline,
    then the deadline is set from this machine's own warm horizon-1 time (a loaded CI machine
    is slower), far below the horizon-2 search's."""
    client = make_client(decision_deadline_s=60.0)
    bid = _slow_belief(client)
    one = {"policy": "entropy", "horizon": 1}
    assert client.post(f"/beliefs/{bid}/next-action", json=one).status_code == 200  # warm
    t0 = time.perf_counter()
    first = client.post(f"/beliefs/{bid}/next-action", json=one)
    assert first.status_code == 200, first.text
    deadline_s = max(0.5, 5.0 * (time.perf_counter() - t0))
    settings = client.app.state.settings  # type: ignore[attr-defined]
    client.app.state.settings = settings.model_copy(  # type: ignore[attr-defined]
        update={"decision_deadline_s": deadline_s}
    )
    t0 = time.perf_counter()
    r = client.post(f"/beliefs/{bid}/next-action", json={"policy": "entropy", "horizon": 2})
    elapsed_s = time.perf_counter() - t0
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["truncated"] is True and body["searched_horizon"] == 1
    assert body["truncated_reason"].startswith("deadline")
    assert "ATG_DECISION_DEADLINE_S" in body["truncated_reason"]
    assert elapsed_s < deadline_s + SLACK_S, (elapsed_s, deadline_s)
    # The action is the horizon-1 choice, whose scores it reports.
    assert (body["action"], body["candidates"]) == (
        first.json()["action"],
        first.json()["candidates"],
    )


def test_pouct_stops_at_the_deadline_and_its_simulations_are_capped_by_the_model_size(
    make_client: Callable[..., TestClient],
) -> None:
    """Before: pouct_sims 100,000 at depth 20 ran every simulation, and POUCT's outcome table
    alone took 11 s and 1.5 GB on a model at the limits."""
    warm = make_client(decision_deadline_s=60.0)
    bid = _slow_belief(warm)
    one = {"policy": "entropy", "horizon": 1}
    warm.post(f"/beliefs/{bid}/next-action", json=one)  # compiles the model's joint
    client = make_client(decision_deadline_s=0.5)
    client.post(f"/beliefs/{bid}/next-action", json=one)  # this app's own caches
    body = {"policy": "pouct", "pouct_sims": 100_000, "pouct_depth": 20, "seed": 3}
    t0 = time.perf_counter()
    r = client.post(f"/beliefs/{bid}/next-action", json=body)
    elapsed_s = time.perf_counter() - t0
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["truncated"] is True and out["simulations"] < 100_000
    assert elapsed_s < 0.5 + SLACK_S, elapsed_s


def test_sigterm_stops_a_service_busy_on_a_decision_within_10_s(
    tmp_path: Path, db_url: str
) -> None:
    """Before: SIGTERM left uvicorn "Waiting for background tasks to complete" while the
    thread computed on (it needed SIGKILL). Here the decision deadline is set far away, so only
    the shutdown bound can stop it."""
    server = start_server(db_url, tmp_path / "server.log", {"ATG_DECISION_DEADLINE_S": "600"})
    try:
        with httpx.Client(base_url=server.url, timeout=60) as http:
            bid = _slow_belief(http)

            def ask() -> None:
                with contextlib.suppress(httpx.HTTPError):  # cut at shutdown
                    http.post(f"/beliefs/{bid}/next-action", json={"horizon": 2}, timeout=60)

            busy = threading.Thread(target=ask, daemon=True)
            busy.start()
            time.sleep(2.0)  # the look-ahead is under way
            assert busy.is_alive()
            t0 = time.monotonic()
            server.process.send_signal(signal.SIGTERM)
            server.process.wait(timeout=10)
            assert time.monotonic() - t0 < 10.0
    finally:
        stop_server(server)


def test_a_convergence_experiment_over_the_case_cap_is_refused(
    client: TestClient, db_url: str
) -> None:
    """Before: 10 x 10 magnitudes x 64 directions x 2 structures queued 12,800 trials."""
    mid = client.post("/models", json=screwdriver()).json()["id"]
    magnitudes = [0.001 * (i + 1) for i in range(10)]
    params = {"slide1_magnitudes_m": magnitudes, "slide2_magnitudes_m": magnitudes,
              "directions": 64}  # fmt: skip
    r = client.post("/experiments", json={"kind": "convergence", "model_id": mid, "params": params})
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "params.directions"
    assert "12800 trials" in r.json()["detail"] and f"at most {MAX_CASES}" in r.json()["detail"]
    assert row_counts(db_url)["trials"] == 0


def test_cancelling_an_experiment_cancels_its_queued_trials_and_frees_the_model(
    client: TestClient,
) -> None:
    """Before: POST /experiments/{id}/cancel and DELETE /trials/{id} answered 404/405, and the
    model could not be deleted (409 "... queued")."""
    mid = _model(client)
    e = client.post("/experiments", json=_roa(mid)).json()
    claimed = client.post("/workers/claim", json={"worker_id": "w", "lease_s": 30}).json()
    r = client.post(f"/experiments/{e['id']}/cancel")
    assert r.status_code == 200, r.text
    p = r.json()["progress"]
    assert (r.json()["status"], p["leased"], p["cancelled"], p["queued"]) == ("running", 1, 8, 0)
    # No claim hands out a cancelled trial; the leased one finishes.
    assert client.post("/workers/claim", json={"worker_id": "w2"}).status_code == 204
    body = {"lease_token": claimed["lease_token"], "result": _funnel_result(True, 10)}
    assert client.post(f"/trials/{claimed['trial']['id']}/result", json=body).status_code == 200
    done = client.get(f"/experiments/{e['id']}").json()
    assert done["status"] == "done" and done["progress"]["finished"] == 9
    assert done["summary"]["dead_cases"] == 0  # a summary over the one trial that finished
    assert client.delete(f"/models/{mid}").status_code == 204


def test_deleting_a_trial_cancels_it_only_while_queued(client: TestClient) -> None:
    """Before: DELETE /trials/{id} answered 405."""
    mid = client.post("/models", json=screwdriver()).json()["id"]
    first = client.post("/trials", json=trial(mid)).json()["id"]
    second = client.post("/trials", json=trial(mid)).json()["id"]
    assert client.post("/workers/claim", json={"worker_id": "w"}).json()["trial"]["id"] == first
    r = client.delete(f"/trials/{first}")
    assert r.status_code == 409
    assert r.json()["detail"] == NOT_CANCELLABLE.format(trial_id=first, status="leased")
    r = client.delete(f"/trials/{second}")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert client.post("/workers/claim", json={"worker_id": "w"}).status_code == 204
    listed = client.get("/trials", params={"status": "cancelled"}).json()["items"]
    assert [t["id"] for t in listed] == [second]


def test_trial_lists_carry_summaries_not_results(client: TestClient) -> None:
    """Before: GET /trials?limit=500 returned every trial's plan and result (54 MB)."""
    mid = client.post("/models", json=screwdriver()).json()["id"]
    client.post("/trials", json=trial(mid))
    claimed = client.post("/workers/claim", json={"worker_id": "w"}).json()
    body: dict[str, Any] = {"lease_token": claimed["lease_token"], "result": result()}
    assert client.post(f"/trials/{claimed['trial']['id']}/result", json=body).status_code == 200
    (item,) = client.get("/trials").json()["items"]
    assert "result" not in item and "plan" not in item and item["outcome"] == "succeeded"
    full = client.get(f"/trials/{item['id']}").json()
    assert full["result"]["outcome"] == "succeeded" and full["plan"]["steps"]


@pytest.mark.parametrize("lease_s", [1e-300, 0.5])
def test_a_lease_shorter_than_a_second_is_refused(client: TestClient, lease_s: float) -> None:
    """Before: lease_s 1e-300 was accepted (a lease that expires as it is granted)."""
    r = client.post("/workers/claim", json={"worker_id": "w", "lease_s": lease_s})
    assert r.status_code == 422 and r.json()["field"] == "body.lease_s"


def test_beliefs_and_decisions_are_capped_by_the_models_size(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Before: a belief could hold 64 models at the aspect limit (320,000 hypotheses), and a
    decision over them would hold arrays of hypotheses x actions floats (gigabytes). The caps
    are lowered here so that the screwdriver (3 aspects, 3 actions) meets them."""
    from service.operations import beliefs as belief_ops

    mid = client.post("/models", json=screwdriver()).json()["id"]
    bid = client.post("/beliefs", json={"models": [mid]}).json()["id"]
    monkeypatch.setattr(belief_ops, "MAX_DECISION_VALUES", 8)
    r = client.post(f"/beliefs/{bid}/next-action", json={})
    assert r.status_code == 422 and r.json()["field"] == "models"
    assert r.json()["detail"].endswith(belief_ops.DECISION_TOO_LARGE.format(
        n=3, a=3, values=9, limit=8))  # fmt: skip
    monkeypatch.setattr(belief_ops, "MAX_HYPOTHESES", 2)
    r = client.post("/beliefs", json={"models": [mid]})
    assert r.status_code == 422 and r.json()["field"] == "models"
    assert "at most 2 (model, aspect) pairs" in r.json()["detail"]
