"""The trial's one belief, as the worker's filters keep it: in a real service process, and in
process."""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import pytest

import planner
from planner import ActionKind
from planner.belief import SLIDE_SLIP
from sim_worker.errors import LeaseLost
from sim_worker.remote.client import ServiceClient
from sim_worker.trial.filters import LocalFilter, ServiceFilter
from tests.conftest import LiveServer, start_server, stop_server

# a -go-> b -on-> c: the second slide's edge starts at b only.
CHAIN = {
    "name": "chain",
    "aspects": [
        {"name": n, "epsilon_radius_m": 0.002, "roa_radius_m": 0.02, "appearance": n.upper()}
        for n in ("a", "b", "c")
    ],
    "actions": [
        {"name": "go", "kind": "slide", "controller": "relative_to_hand"},
        {"name": "on", "kind": "slide", "controller": "relative_to_hand"},
    ],
    "edges": [
        {"source": "a", "target": "b", "action": "go", "error_bound_m": 0.01},
        {"source": "b", "target": "c", "action": "on", "error_bound_m": 0.01},
    ],
}
NAMES = itertools.count()
SEES_B = {"a": 0.05, "b": 0.9, "c": 0.05}
SEES_A = {"a": 0.9, "b": 0.05, "c": 0.05}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    # One service for the module: each test queues and claims its own trial.
    tmp = tmp_path_factory.mktemp("filters")
    live = start_server(f"sqlite:///{tmp / 'atg.db'}", tmp / "server.log")
    yield live
    stop_server(live)


def _claimed(client: ServiceClient) -> tuple[int, dict[str, object]]:
    model_id = client.create_model({**CHAIN, "name": f"chain-{next(NAMES)}"}).id
    body = {"model_id": model_id, "start": "a", "goal": "c", "structure": "slide-slide"}
    client.create_trial(body)
    claimed = client.claim("w", lease_s=30)
    assert claimed is not None
    return model_id, claimed.trial.model_dump(mode="json")


def test_the_service_filter_steps_the_trials_own_belief_and_nothing_else(
    server: LiveServer,
) -> None:
    with ServiceClient(server.url) as client:
        model_id, trial = _claimed(client)
        f = ServiceFilter(client, model_id, trial=trial)
        assert f.after_slide("a", "go", SEES_B) == "b"
        assert f.after_slide("b", "on", {"a": 0.05, "b": 0.05, "c": 0.9}) == "c"
        belief_id = int(str(trial["belief_id"]))
        steps = client.belief_history(belief_id).steps
        assert [(s.kind, s.action) for s in steps] == [
            ("create", None),
            ("predict", "go"),
            ("update", None),
            ("predict", "on"),
            ("update", None),
        ]
        history = client.get_trial(int(str(trial["id"]))).belief_history
        assert history == [s.model_dump(mode="json") for s in steps]
        # No belief of its own: the trial's is the only one.
        assert client.request("GET", f"/beliefs/{belief_id + 1}", ok=(404,)).status_code == 404


def test_a_slide_that_stayed_is_where_the_next_one_starts(server: LiveServer) -> None:
    with ServiceClient(server.url) as client:
        model_id, trial = _claimed(client)
        f = ServiceFilter(client, model_id, trial=trial)
        assert f.after_slide("a", "go", SEES_A) == "a"
        # The plan (wrongly) says b; the belief knows the hand is still at a, where "on" does
        # nothing, so the same observation keeps it at a.
        assert f.after_slide("b", "on", SEES_A) == "a"


def test_the_service_filter_stops_when_the_lease_is_lost(server: LiveServer) -> None:
    with ServiceClient(server.url) as client:
        model_id, trial = _claimed(client)
        f = ServiceFilter(client, model_id, trial=trial)
        client.release(int(str(trial["id"])), str(trial["lease_token"]))
        assert client.claim("w2", lease_s=30) is not None
        with pytest.raises(LeaseLost):
            f.after_slide("a", "go", SEES_B)


def _chain_model() -> planner.ObjectModel:
    aspects = tuple(planner.Aspect(n, 0.002, 0.02, n.upper()) for n in ("a", "b", "c"))
    actions = tuple(
        planner.Action(n, ActionKind.SLIDE, "relative_to_hand", {}, ()) for n in ("go", "on")
    )
    edges = (
        planner.ActionEdge("a", "b", "go", 0.01),
        planner.ActionEdge("b", "c", "on", 0.01),
    )
    return planner.ObjectModel("chain", aspects, actions, edges)


def test_the_local_filter_keeps_one_belief_across_slides() -> None:
    f = LocalFilter(_chain_model())
    assert f.after_slide("a", "go", SEES_A) == "a"
    assert f.belief is not None
    stayed = f.belief
    assert f.after_slide("b", "on", SEES_A) == "a"
    # A fresh point belief at the plan's source would have said c.
    fresh = LocalFilter(_chain_model())
    assert fresh.after_slide("b", "on", SEES_A) != "a"
    assert f.belief is not stayed


SEES_C = {"a": 0.001, "b": 0.001, "c": 0.9}


def test_a_landing_off_the_plan_is_seen_through_the_slip(server: LiveServer) -> None:
    # "go" from a names b or a stay only; the slip leaves c a probability the observation raises.
    with ServiceClient(server.url) as client:
        model_id, trial = _claimed(client)
        f = ServiceFilter(client, model_id, trial=trial)
        assert f.slip == SLIDE_SLIP > 0.0
        assert f.after_slide("a", "go", SEES_C) == "c"
        steps = client.belief_history(int(str(trial["belief_id"]))).steps
        predicted = {d.aspect: d.p for d in steps[1].distribution}
        assert predicted["c"] == pytest.approx(f.slip / 2)
        # Without the slip the same observation cannot move the belief off {b, a}.
        model_id, trial = _claimed(client)
        exact = ServiceFilter(client, model_id, trial=trial, slip=0.0)
        assert exact.after_slide("a", "go", SEES_C) == "b"


def test_the_local_filter_sees_a_landing_off_the_plan_through_the_slip() -> None:
    assert LocalFilter(_chain_model()).after_slide("a", "go", SEES_C) == "c"
    assert LocalFilter(_chain_model(), slip=0.0).after_slide("a", "go", SEES_C) == "b"


def test_a_bad_slip_is_refused_by_the_service_naming_it(server: LiveServer) -> None:
    with ServiceClient(server.url) as client:
        _, trial = _claimed(client)
        body = {"lease_token": trial["lease_token"], "action": "go", "slip": 1.5}
        response = client.request(
            "POST", f"/trials/{trial['id']}/belief/predict", json=body, ok=(422,)
        )
        assert response.status_code == 422 and "slip" in response.text
