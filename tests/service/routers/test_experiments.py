"""Experiments: the fan-out into trials, progress, completion with the radius written back, plots,
and the 422s for bad parameters (TestClient over a temporary SQLite file)."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from planner.contract.summaries import RoaSummary
from service.experiments.operations import (
    NO_FUNNEL,
    NOT_FINISHED,
    UNKNOWN_PLOT,
    WRITE_BACK_OBJECT,
    WRITE_BACK_SUPERSEDED,
)
from tests.service.factories import observation, row_counts, screwdriver

ASPECTS = ("tool-in-view", "hand-beside-tool", "pregrasp")


def _model(client: TestClient, observed: tuple[str, ...] = ASPECTS) -> int:
    r = client.post("/models", json=screwdriver())
    assert r.status_code == 201, r.text
    mid = int(r.json()["id"])
    for aspect in observed:
        r = client.put(f"/models/{mid}/aspects/{aspect}/observation", json=observation())
        assert r.status_code == 200, r.text
    return mid


def _roa(mid: int, **params: Any) -> dict[str, Any]:
    p = {"aspect": "hand-beside-tool", "noise": "relative", "grid_size": 3, "half_range_m": 0.01}
    p.update(params)
    return {"kind": "roa", "model_id": mid, "params": p, "seed": 5, "servo_mode": "probe-gn"}


def _funnel_result(converged: bool, iterations: int, error_cm: float = 0.2) -> dict[str, Any]:
    return {
        "outcome": "succeeded" if converged else "failed",
        "reason": None if converged else "funnel did not converge",
        "final_error_xy_cm": error_cm,
        "steps": [
            {
                "index": 0,
                "kind": "funnel",
                "action": "servo",
                "aspect": "hand-beside-tool",
                "converged": converged,
                "iterations": iterations,
                "error_xy_cm": error_cm,
                "most_likely_aspect": None,
                "records": [],
            }
        ],
        "edge_outcomes": [],
        "jacobians": {},
        "images": {},
    }


def _run_all(client: TestClient, results: dict[tuple[float, float], dict[str, Any]]) -> None:
    """Claim every queued trial and post the result chosen by its start offset."""
    while True:
        r = client.post("/workers/claim", json={"worker_id": "w", "lease_s": 30})
        if r.status_code == 204:
            return
        claimed = r.json()
        trial = claimed["trial"]
        key = tuple(round(v, 6) for v in trial["noise"]["start_offset_m"])
        body = {"lease_token": claimed["lease_token"], "result": results[key]}
        assert client.post(f"/trials/{trial['id']}/result", json=body).status_code == 200


def test_a_roa_experiment_fans_out_one_trial_per_grid_cell_with_its_noise(
    client: TestClient, db_url: str
) -> None:
    mid = _model(client)
    r = client.post("/experiments", json=_roa(mid, max_iterations=250))
    assert r.status_code == 201, r.text
    e = r.json()
    assert e["status"] == "running" and e["progress"]["total"] == 9
    assert e["progress"]["queued"] == 9 and e["progress"]["finished"] == 0
    assert e["params"]["cell_spacing_m"] == pytest.approx(0.01)
    trials = client.get("/trials", params={"limit": 100}).json()["items"]
    assert len(trials) == 9
    offsets = sorted(tuple(t["noise"]["start_offset_m"]) for t in trials)
    grid = [-0.01, 0.0, 0.01]
    assert offsets == sorted((x, y) for x in grid for y in grid)
    for t in trials:
        assert (t["start"], t["goal"], t["structure"]) == ("hand-beside-tool",) * 2 + (
            "funnel-slide-funnel",
        )
        assert t["noise"]["object_offset_m"] == [0.0, 0.0]
        assert t["max_iterations"] == 250 and "max_iterations" not in t["noise"]
        assert t["servo_mode"] == "probe-gn"
    assert sorted(t["seed"] for t in trials) == list(range(5, 14))
    cases = client.get(f"/experiments/{e['id']}/cases").json()
    assert cases["total"] == 9
    assert [c["params"]["row"] for c in cases["items"]] == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert row_counts(db_url)["experiment_cases"] == 9


def test_object_noise_moves_the_object_not_the_hand(client: TestClient) -> None:
    mid = _model(client)
    r = client.post("/experiments", json=_roa(mid, noise="object", grid_size=2))
    assert r.status_code == 201, r.text
    trials = client.get("/trials").json()["items"]
    assert len(trials) == 4
    assert all(t["noise"]["start_offset_m"] == [0.0, 0.0] for t in trials)
    assert sorted(tuple(t["noise"]["object_offset_m"]) for t in trials) == [
        (-0.01, -0.01),
        (-0.01, 0.01),
        (0.01, -0.01),
        (0.01, 0.01),
    ]


def test_the_default_half_range_depends_on_the_aspect(client: TestClient) -> None:
    mid = _model(client)
    body = _roa(mid, aspect="pregrasp", grid_size=1)
    del body["params"]["half_range_m"]
    e = client.post("/experiments", json=body).json()
    assert e["params"]["half_range_m"] == 0.06
    body = _roa(mid, grid_size=1)
    del body["params"]["half_range_m"]
    assert client.post("/experiments", json=body).json()["params"]["half_range_m"] == 0.06


def test_a_finished_roa_experiment_summarises_and_writes_the_radius_back_once(
    client: TestClient,
) -> None:
    mid = _model(client)
    e = client.post("/experiments", json=_roa(mid)).json()
    # Everything converges except the cell at (+1 cm, 0): radius = 1 cm - half a cell = 0.5 cm.
    results = {
        (x, y): _funnel_result(not (x == 0.01 and y == 0.0), 10 + int(abs(x + y) * 1000))
        for x in (-0.01, 0.0, 0.01)
        for y in (-0.01, 0.0, 0.01)
    }
    before = client.get(f"/models/{mid}").json()
    _run_all(client, results)
    done = client.get(f"/experiments/{e['id']}").json()
    assert done["status"] == "done"
    assert done["progress"] == {
        "total": 9,
        "queued": 0,
        "leased": 0,
        "done": 9,
        "dead": 0,
        "cancelled": 0,
        "finished": 9,
    }
    s = done["summary"]
    # Every key of the typed summary is stored and served, the write-back sentence included.
    assert set(s) == set(RoaSummary.model_fields) and s["write_back"].startswith("written")
    assert s["radius_m"] == pytest.approx(0.005)
    assert s["converged"] == [[1, 1, 1], [1, 1, 0], [1, 1, 1]]
    assert s["iterations"][1][1] == 10
    assert done["written_roa_radius_m"] == pytest.approx(0.005)
    model = client.get(f"/models/{mid}").json()
    radius = {a["name"]: a["roa_radius_m"] for a in model["aspects"]}
    assert radius["hand-beside-tool"] == pytest.approx(0.005)
    assert radius["pregrasp"] == 0.005
    assert {a["name"]: a["roa_radius_m"] for a in before["aspects"]}["hand-beside-tool"] == 0.015
    # Changing the aspect afterwards is not undone by reading the experiment again.
    r = client.patch(f"/models/{mid}/aspects/hand-beside-tool", json={"roa_radius_m": 0.02})
    assert r.status_code == 200, r.text
    assert client.get(f"/experiments/{e['id']}").json()["completed_at"] == done["completed_at"]
    model = client.get(f"/models/{mid}").json()
    assert {a["name"]: a["roa_radius_m"] for a in model["aspects"]}["hand-beside-tool"] == 0.02
    assert sorted(done["plots"]) == ["heatmap", "surface"]
    for name in done["plots"]:
        r = client.get(f"/experiments/{e['id']}/plots/{name}.png")
        assert r.status_code == 200
        assert r.headers["content-type"] == "image/png"
        assert r.content.startswith(b"\x89PNG")
    r = client.get(f"/experiments/{e['id']}/plots/scatter.png")
    assert r.status_code == 404
    assert r.json()["detail"].endswith(
        UNKNOWN_PLOT.format(name="scatter", kind="roa", known="heatmap, surface")
    )


def test_the_radius_written_back_is_the_accurate_one_not_the_visual_one(
    client: TestClient,
) -> None:
    """Every cell of a 5 x 5 grid (1 cm spacing) reports convergence, but the outer ring and the
    cell at (+1 cm, 0) end more than 1 cm off the demonstrated pose (false convergence)."""
    mid = _model(client)
    e = client.post("/experiments", json=_roa(mid, grid_size=5, half_range_m=0.02)).json()
    axis = (-0.02, -0.01, 0.0, 0.01, 0.02)
    off_cm = {(x, y): 1.5 for x in axis for y in axis if max(abs(x), abs(y)) == 0.02}
    off_cm[(0.01, 0.0)] = 1.2
    results = {
        (x, y): _funnel_result(True, 12, off_cm.get((x, y), 0.3)) for x in axis for y in axis
    }
    _run_all(client, results)
    done = client.get(f"/experiments/{e['id']}").json()
    s = done["summary"]
    # Visual: nothing blocks inside the grid, so the region reaches its edge, 2 cm + half a cell.
    assert (s["radius_m"], s["radius_saturated"]) == (pytest.approx(0.025), True)
    # Accurate: the nearest inaccurate cell is 1 cm away, so 1 cm - half a cell.
    assert (s["accurate_radius_m"], s["accurate_radius_saturated"]) == (pytest.approx(0.005), False)
    assert s["accurate_cases"] == 25 - 16 - 1
    assert done["written_roa_radius_m"] == pytest.approx(0.005)
    model = client.get(f"/models/{mid}").json()
    written = {a["name"]: a["roa_radius_m"] for a in model["aspects"]}["hand-beside-tool"]
    assert written == pytest.approx(0.005) and written < s["radius_m"]


def test_object_noise_is_not_written_back(client: TestClient) -> None:
    mid = _model(client)
    e = client.post("/experiments", json=_roa(mid, noise="object", grid_size=1)).json()
    r = client.post("/workers/claim", json={"worker_id": "w", "lease_s": 30}).json()
    body = {"lease_token": r["lease_token"], "result": _funnel_result(True, 7)}
    assert client.post(f"/trials/{r['trial']['id']}/result", json=body).status_code == 200
    done = client.get(f"/experiments/{e['id']}").json()
    assert done["status"] == "done" and done["written_roa_radius_m"] is None
    assert done["summary"]["write_back"] == WRITE_BACK_OBJECT
    assert done["summary"]["radius_saturated"] is True


def test_a_running_experiment_has_no_plots_yet(client: TestClient) -> None:
    mid = _model(client)
    e = client.post("/experiments", json=_roa(mid)).json()
    r = client.get(f"/experiments/{e['id']}/plots/heatmap.png")
    assert r.status_code == 409
    assert NOT_FINISHED.format(id=e["id"], finished=0, total=9) in r.json()["detail"]


def test_a_convergence_experiment_runs_every_case_with_both_structures_on_the_same_seeds(
    client: TestClient,
) -> None:
    mid = _model(client)
    body = {"kind": "convergence", "model_id": mid, "seed": 100, "servo_mode": "paper"}
    r = client.post("/experiments", json=body)
    assert r.status_code == 201, r.text
    e = r.json()
    assert e["progress"]["total"] == 144
    assert e["params"]["slide_actions"] == ["slide-to-beside", "slide-to-pregrasp"]
    assert e["params"]["funnel_aspects"] == ["hand-beside-tool", "pregrasp"]
    trials = client.get("/trials", params={"limit": 500}).json()["items"]
    assert len(trials) == 144
    by_structure: dict[str, list[dict[str, Any]]] = {}
    for t in trials:
        by_structure.setdefault(t["structure"], []).append(t)
    assert sorted(by_structure) == ["funnel-slide-funnel", "slide-slide"]
    fsf, ss = by_structure["funnel-slide-funnel"], by_structure["slide-slide"]
    assert [t["seed"] for t in fsf] == [t["seed"] for t in ss] == list(range(100, 172))
    assert [t["noise"] for t in fsf] == [t["noise"] for t in ss]
    magnitudes = sorted(
        {
            (
                round(float(sum(v**2 for v in t["noise"]["slide_offsets_m"]["slide-to-beside"]))
                ** 0.5, 6),
                round(float(sum(v**2 for v in t["noise"]["slide_offsets_m"]["slide-to-pregrasp"]))
                ** 0.5, 6),
            )
            for t in fsf
        }
    )  # fmt: skip
    assert magnitudes == [(a, b) for a in (0.005, 0.01, 0.015) for b in (0.001, 0.002, 0.003)]


def _params(**kw: Any) -> dict[str, Any]:
    return {"params": {"aspect": "hand-beside-tool", "noise": "relative", **kw}}


@pytest.mark.parametrize(
    ("body_change", "field"),
    [
        ({"kind": "sweep"}, "body.kind"),
        ({"servo_mode": "fast"}, "body.servo_mode"),
        ({"params": {"aspect": "elbow", "noise": "relative"}}, "params.aspect"),
        ({"params": {"aspect": "hand-beside-tool", "noise": "wind"}}, "params.noise"),
        (_params(grid_size=0), "params.grid_size"),
        (_params(grid_size=42), "params.grid_size"),
        (_params(half_range_m=-0.01), "params.half_range_m"),
        (_params(max_iterations=0), "params.max_iterations"),
        (_params(colour=1), "params.colour"),
        (_params(noise_profile="windy"), "params.noise_profile"),
    ],
)
def test_bad_experiment_parameters_are_422_naming_the_field(
    client: TestClient, body_change: dict[str, Any], field: str
) -> None:
    mid = _model(client)
    body = {**_roa(mid), **body_change}
    r = client.post("/experiments", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field
    assert client.get("/trials").json()["total"] == 0
    assert client.get("/experiments").json()["total"] == 0


def test_an_aspect_without_a_funnel_is_422_listing_those_with_one(client: TestClient) -> None:
    mid = _model(client)
    r = client.post("/experiments", json=_roa(mid, aspect="tool-in-view"))
    assert r.status_code == 422
    assert r.json()["detail"].endswith(
        NO_FUNNEL.format(name="tool-in-view", known="hand-beside-tool, pregrasp")
    )


def test_a_post_slide_grid_needs_the_predecessors_observation(client: TestClient) -> None:
    mid = _model(client, observed=("tool-in-view", "pregrasp"))
    r = client.post("/experiments", json=_roa(mid, aspect="pregrasp", noise="post-slide"))
    assert r.status_code == 422 and r.json()["field"] == "params.aspect"
    assert "'hand-beside-tool'" in r.json()["detail"]
    assert client.get("/trials").json()["total"] == 0


def test_an_aspect_without_an_observation_is_422(client: TestClient) -> None:
    mid = _model(client, observed=("tool-in-view",))
    r = client.post("/experiments", json=_roa(mid))
    assert r.status_code == 422 and r.json()["field"] == "params.aspect"


def test_an_unknown_model_is_404(client: TestClient) -> None:
    r = client.post("/experiments", json=_roa(99))
    assert r.status_code == 404


def test_experiments_are_listed_in_pages(client: TestClient) -> None:
    mid = _model(client)
    for _ in range(3):
        assert client.post("/experiments", json=_roa(mid, grid_size=1)).status_code == 201
    page = client.get("/experiments", params={"limit": 2, "offset": 1}).json()
    assert page["total"] == 3 and [e["id"] for e in page["items"]] == [2, 3]
    assert all(e["summary"] is None for e in page["items"])
    assert client.get("/experiments/9").status_code == 404


def test_an_experiment_defaults_to_probe_gn_and_the_ideal_world(client: TestClient) -> None:
    mid = _model(client)
    body = _roa(mid, grid_size=1)
    del body["servo_mode"]
    e = client.post("/experiments", json=body).json()
    assert e["servo_mode"] == "probe-gn" and e["params"]["noise_profile"] == "ideal"
    (t,) = client.get("/trials").json()["items"]
    assert t["servo_mode"] == "probe-gn" and t["noise"]["profile"] == "ideal"


def test_a_bad_noise_profile_names_the_choices(client: TestClient) -> None:
    mid = _model(client)
    r = client.post("/experiments", json=_roa(mid, noise_profile="windy"))
    assert r.status_code == 422
    assert r.json()["field"] == "params.noise_profile"
    assert "'ideal' or 'realistic'" in r.json()["detail"]


def test_the_noise_profile_goes_into_every_trial_of_a_convergence_experiment(
    client: TestClient,
) -> None:
    mid = _model(client)
    body = {"kind": "convergence", "model_id": mid, "params": {"noise_profile": "realistic"}}
    e = client.post("/experiments", json=body).json()
    assert e["params"]["noise_profile"] == "realistic"
    trials = client.get("/trials", params={"limit": 500}).json()["items"]
    assert len(trials) == 144 and {t["noise"]["profile"] for t in trials} == {"realistic"}


def test_a_post_slide_grid_pushes_the_slide_from_the_aspects_predecessor(
    client: TestClient,
) -> None:
    mid = _model(client)
    body = _roa(mid, aspect="pregrasp", noise="post-slide", grid_size=2, noise_profile="realistic")
    r = client.post("/experiments", json=body)
    assert r.status_code == 201, r.text
    e = r.json()
    assert (e["params"]["predecessor"], e["params"]["slide_action"]) == (
        "hand-beside-tool",
        "slide-to-pregrasp",
    )
    assert e["params"]["roa_radii_m"] == {
        "tool-in-view": 0.0,
        "hand-beside-tool": 0.015,
        "pregrasp": 0.005,
    }
    trials = client.get("/trials").json()["items"]
    assert {(t["start"], t["goal"], t["structure"]) for t in trials} == {
        ("hand-beside-tool", "pregrasp", "funnel-slide-funnel")
    }
    # (The worker opens with a funnel into the predecessor, which has a region of attraction.)
    plan = client.get(f"/trials/{trials[0]['id']}").json()["plan"]  # lists carry no plan
    assert [s["kind"] for s in plan["steps"]] == ["slide", "funnel"]
    offsets = sorted(tuple(t["noise"]["slide_offsets_m"]["slide-to-pregrasp"]) for t in trials)
    assert offsets == [(-0.01, -0.01), (-0.01, 0.01), (0.01, -0.01), (0.01, 0.01)]
    for t in trials:
        assert t["noise"]["profile"] == "realistic"
        assert t["noise"]["start_offset_m"] == t["noise"]["object_offset_m"] == [0.0, 0.0]
        # Each cell runs its funnel after the slide, whatever the filter believes.
        assert t["replan"] is False


def test_a_relative_grid_keeps_the_default_replanning(client: TestClient) -> None:
    mid = _model(client)
    r = client.post("/experiments", json=_roa(mid, aspect="pregrasp", grid_size=2))
    assert r.status_code == 201, r.text
    assert {t["replan"] for t in client.get("/trials").json()["items"]} == {True}


def _two_funnel_result(first_converged: bool, last_converged: bool) -> dict[str, Any]:
    """hand-beside-tool funnel, slide, pregrasp funnel (a post-slide case into pregrasp)."""
    body = _funnel_result(first_converged, 9)
    funnel_2 = {**body["steps"][0], "index": 2, "aspect": "pregrasp", "converged": last_converged}
    slide = {**body["steps"][0], "index": 1, "kind": "slide", "action": "slide-to-pregrasp"}
    slide.update(converged=None, iterations=None)
    body["steps"] = [body["steps"][0], slide, funnel_2]
    return body


def _finish_every_trial(client: TestClient, result: dict[str, Any]) -> None:
    while True:
        r = client.post("/workers/claim", json={"worker_id": "w", "lease_s": 30})
        if r.status_code == 204:
            return
        c = r.json()
        body = {"lease_token": c["lease_token"], "result": result}
        assert client.post(f"/trials/{c['trial']['id']}/result", json=body).status_code == 200


def test_a_post_slide_case_is_judged_by_its_last_funnel_and_its_radius_is_written_back(
    client: TestClient,
) -> None:
    mid = _model(client)
    body = _roa(mid, aspect="pregrasp", noise="post-slide", grid_size=1)
    e = client.post("/experiments", json=body).json()
    # The opening funnel into the predecessor failed; the case is the funnel into pregrasp.
    _finish_every_trial(client, _two_funnel_result(False, True))
    done = client.get(f"/experiments/{e['id']}").json()
    s = done["summary"]
    assert s["converged"] == [[1]]
    # One cell of half-range 1 cm: a square of side 2 cm around the origin, saturated at 1 cm.
    assert s["accurate_radius_m"] == pytest.approx(0.01)
    assert done["written_roa_radius_m"] == pytest.approx(0.01)
    radii = {a["name"]: a["roa_radius_m"] for a in client.get(f"/models/{mid}").json()["aspects"]}
    assert radii["pregrasp"] == pytest.approx(0.01)

    # A relative grid of the same aspect afterwards does not overwrite the post-slide radius.
    e2 = client.post("/experiments", json=_roa(mid, aspect="pregrasp", grid_size=1)).json()
    _finish_every_trial(client, _funnel_result(True, 7, 0.2))
    done2 = client.get(f"/experiments/{e2['id']}").json()
    assert done2["written_roa_radius_m"] is None
    assert done2["summary"]["write_back"] == WRITE_BACK_SUPERSEDED.format(id=e["id"])
    radii = {a["name"]: a["roa_radius_m"] for a in client.get(f"/models/{mid}").json()["aspects"]}
    assert radii["pregrasp"] == pytest.approx(0.01)


def _edge_stats(client: TestClient, mid: int) -> dict[str, tuple[int, int]]:
    edges = client.get(f"/models/{mid}").json()["edges"]
    return {
        f"{e['source']}->{e['target']}:{e['action']}": (e["successes"], e["failures"])
        for e in edges
    }


def test_an_experiments_landings_are_checked_but_not_booked_on_the_model(
    client: TestClient,
) -> None:
    mid = _model(client)
    before = _edge_stats(client, mid)
    stay = {
        "source": "hand-beside-tool",
        "target": "pregrasp",
        "action": "slide-to-pregrasp",
        "landed_in": "hand-beside-tool",
        "landed_in_roa": False,
        "error_m": None,
    }
    body = _roa(mid, aspect="pregrasp", noise="post-slide", grid_size=1)
    e = client.post("/experiments", json=body).json()
    c = client.post("/workers/claim", json={"worker_id": "w", "lease_s": 30}).json()
    result = {**_two_funnel_result(True, False), "edge_outcomes": [stay]}
    # An unknown landing is refused as for any trial ...
    bad = {**result, "edge_outcomes": [{**stay, "landed_in": "nowhere"}]}
    body = {"lease_token": c["lease_token"], "result": bad}
    r = client.post(f"/trials/{c['trial']['id']}/result", json=body)
    assert r.status_code == 422 and "landed_in" in r.text
    # ... and a good one is stored with the trial but leaves the model's edges as they were.
    body = {"lease_token": c["lease_token"], "result": result}
    assert client.post(f"/trials/{c['trial']['id']}/result", json=body).status_code == 200
    stored = client.get(f"/trials/{c['trial']['id']}").json()["result"]["edge_outcomes"]
    assert [o["landed_in"] for o in stored] == ["hand-beside-tool"]
    assert _edge_stats(client, mid) == before
    assert client.get(f"/experiments/{e['id']}").json()["progress"]["done"] == 1

    # The same landing of a trial outside any experiment is booked (a stay: one failure).
    t = client.post(
        "/trials",
        json={
            "model_id": mid,
            "start": "hand-beside-tool",
            "goal": "pregrasp",
            "structure": "funnel-slide-funnel",
        },
    ).json()
    c = client.post("/workers/claim", json={"worker_id": "w", "lease_s": 30}).json()
    assert c["trial"]["id"] == t["id"]
    body = {"lease_token": c["lease_token"], "result": result}
    assert client.post(f"/trials/{t['id']}/result", json=body).status_code == 200
    key = "hand-beside-tool->pregrasp:slide-to-pregrasp"
    assert _edge_stats(client, mid)[key] == (before[key][0], before[key][1] + 1)


def test_every_summary_counts_false_convergences_and_certificate_violations(
    client: TestClient,
) -> None:
    """One relative cell whose funnel converged 1.5 cm off (bound 1 cm for hand-beside-tool),
    starting 1.2 cm off (inside the 1.5 cm radius): a false convergence and a violation."""
    mid = _model(client)
    e = client.post("/experiments", json=_roa(mid, grid_size=1, noise_profile="realistic")).json()
    result = _funnel_result(True, 11, 1.4)
    result["steps"][0].update(
        error_cm=1.5,
        start_error_cm=1.3,
        start_error_xy_cm=1.2,
        max_excursion_cm=2.5,
        tool_displacement_cm=0.3,
    )
    result.update(noise_profile="realistic", tool_out_of_stand=True)
    _finish_every_trial(client, result)
    s = client.get(f"/experiments/{e['id']}").json()["summary"]
    assert {k: s[k] for k in _NOISE_KEYS} == {
        "noise_profile": "realistic",
        "funnels_converged": 1,
        "false_convergences": 1,
        "false_convergence_rate": 1.0,
        "funnels_started_inside_roa": 1,
        "certificate_violations": 1,
        "certificate_violation_rate": 1.0,
        "max_excursion_cm": 2.5,
        "max_end_beyond_start_cm": pytest.approx(0.2),
        # its one funnel moved the tool 0.3 cm from where the reset left it
        "max_end_beyond_start_tool_still_cm": None,
        "funnels_moved_tool": 1,
        "max_tool_displacement_cm": 0.3,
        "tool_out_of_stand_trials": 1,
    }


_NOISE_KEYS = (
    "noise_profile",
    "funnels_converged",
    "false_convergences",
    "false_convergence_rate",
    "funnels_started_inside_roa",
    "certificate_violations",
    "certificate_violation_rate",
    "max_excursion_cm",
    "max_end_beyond_start_cm",
    "max_end_beyond_start_tool_still_cm",
    "funnels_moved_tool",
    "max_tool_displacement_cm",
    "tool_out_of_stand_trials",
)


def test_a_trial_whose_start_could_not_be_set_up_is_left_out_of_the_region(
    client: TestClient,
) -> None:
    mid = _model(client)
    e = client.post("/experiments", json=_roa(mid)).json()
    # (+1 cm, 0) could not be set up: with it excluded (not failed) the region reaches the
    # grid's edge, as if every cell had converged.
    unreachable = {
        "outcome": "failed",
        "reason": "start not reachable: the set-up moved the tool 0.60 cm",
        "steps": [],
        "start_unreachable": True,
    }
    results = {
        (x, y): unreachable if (x, y) == (0.01, 0.0) else _funnel_result(True, 10)
        for x in (-0.01, 0.0, 0.01)
        for y in (-0.01, 0.0, 0.01)
    }
    _run_all(client, results)
    done = client.get(f"/experiments/{e['id']}").json()
    s = done["summary"]
    assert s["excluded_cases"] == 1
    assert s["excluded_cells"] == [{"row": 1, "col": 2, "reason": unreachable["reason"]}]
    assert s["radius_m"] == pytest.approx(0.015)
    listed = client.get("/trials", params={"limit": 100}).json()["items"]
    trials = [client.get(f"/trials/{t['id']}").json() for t in listed]  # lists carry no result
    assert sum(1 for t in trials if (t["result"] or {}).get("start_unreachable")) == 1


def test_a_failure_reason_alone_does_not_exclude_a_cell(client: TestClient) -> None:
    mid = _model(client)
    e = client.post("/experiments", json=_roa(mid)).json()
    failed = {"outcome": "failed", "reason": "start not reachable: typed by hand", "steps": []}
    results = {
        (x, y): failed if (x, y) == (0.01, 0.0) else _funnel_result(True, 10)
        for x in (-0.01, 0.0, 0.01)
        for y in (-0.01, 0.0, 0.01)
    }
    _run_all(client, results)
    s = client.get(f"/experiments/{e['id']}").json()["summary"]
    assert s["excluded_cases"] == 0
    assert s["radius_m"] == pytest.approx(0.005)
