"""The /ui routes without a browser (TestClient over a real SQLite file): escaping, 404 pages,
the token and the session cookie, CSRF on every form, and pages that agree with the REST API."""

from __future__ import annotations

import re
from collections.abc import Callable
from html import escape as html_escape

import pytest
from fastapi.testclient import TestClient

from service.ui import session as sess
from service.ui.access import CSRF_FAILED, WRITE_NEEDS_TOKEN
from tests.service.factories import chain_model, grasping, screwdriver, trial
from tests.service.ui import seed

TOKEN = "s3cret"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
Make = Callable[..., TestClient]


def escape(text: str) -> str:
    """As Jinja2 escapes: ' as &#39;, " as &#34;."""
    return html_escape(text, quote=False).replace("'", "&#39;").replace('"', "&#34;")


def csrf_of(html: str) -> str:
    found = re.search(r'name="csrf" value="([^"]+)"', html)
    assert found is not None, "no CSRF field on the page"
    return found.group(1)


@pytest.fixture
def open_client(make_client: Make) -> TestClient:
    """No token: everyone reads and writes, as over REST."""
    return make_client()


@pytest.fixture
def seeded(open_client: TestClient) -> seed.Seeded:
    mid = seed.make_model(open_client)
    return seed.Seeded(
        mid, seed.finished_trial(open_client, mid), seed.experiment(open_client, mid)
    )


def test_a_description_with_markup_is_escaped(open_client: TestClient, seeded: seed.Seeded) -> None:
    html = open_client.get(f"/ui/models/{seeded.model_id}").text
    assert "<script>document.title" not in html and "<b>screwdriver</b>" not in html
    assert "&lt;script&gt;document.title = &#34;pwned&#34;&lt;/script&gt;" in html
    assert "&lt;b&gt;screwdriver&lt;/b&gt; &amp; its stand" in html


def test_a_worker_reason_with_markup_is_escaped_on_the_trial_page(open_client: TestClient) -> None:
    mid = seed.make_model(open_client)
    tid = seed.ok(open_client.post("/trials", json=trial(mid)), 201)["id"]
    claimed = seed.claim(open_client)
    result = seed.funnel_result([0.5, 0.5])  # far: fails, with a reason
    result["reason"] = '<img src=x onerror="alert(1)">'
    body = {"lease_token": claimed["lease_token"], "result": result}
    seed.ok(open_client.post(f"/trials/{tid}/result", json=body))
    html = open_client.get(f"/ui/trials/{tid}").text
    assert "<img src=x" not in html
    assert "&lt;img src=x onerror=&#34;alert(1)&#34;&gt;" in html
    # Its worker never stepped the trial's belief: the chart falls back to the steps' reports.
    assert "this trial has no belief history" in html
    # It posted no video: no player, and the page's video route is a 404.
    assert "<video" not in html
    assert open_client.get(f"/ui/trials/{tid}/video").status_code == 404


def test_the_trial_page_has_a_player_for_the_trials_video(
    open_client: TestClient, seeded: seed.Seeded
) -> None:
    html = open_client.get(f"/ui/trials/{seeded.trial_id}").text
    src = f"/ui/trials/{seeded.trial_id}/video"
    assert f'<video id="trial-video" controls preload="metadata" src="{src}">' in html
    served = open_client.get(src)
    assert served.status_code == 200 and served.headers["content-type"] == "video/webm"
    assert served.content == seed.trial_video()


def test_the_belief_chart_is_the_trials_belief_history(
    open_client: TestClient, seeded: seed.Seeded
) -> None:
    html = open_client.get(f"/ui/trials/{seeded.trial_id}").text
    history = open_client.get(f"/trials/{seeded.trial_id}").json()["belief_history"]
    assert len(history) == 5 and "every create, predict and update" in html
    pregrasp = [
        next(d["p"] for d in h["distribution"] if d["aspect"] == "pregrasp") for h in history
    ]
    drawn = re.search(r'data-aspect="pregrasp">(.*?)</g>', html, re.S)
    assert drawn is not None
    assert [float(v) for v in re.findall(r'data-p="([0-9.]+)"', drawn.group(1))] == pytest.approx(
        pregrasp, abs=1e-6
    )


def test_pages_send_a_policy_that_loads_nothing_from_elsewhere(
    open_client: TestClient, seeded: seed.Seeded
) -> None:
    r = open_client.get(f"/ui/models/{seeded.model_id}")
    policy = r.headers["content-security-policy"]
    assert "default-src 'self'" in policy and "script-src 'self'" in policy
    assert re.search(r"(src|href)=\"(https?:)?//", r.text) is None


UNKNOWN = (
    "/ui/models/999",
    "/ui/models/abc",
    "/ui/models/0",
    "/ui/models/99999999999999999999",
    "/ui/trials/999",
    "/ui/experiments/999",
    "/ui/experiments/999/progress.json",
    "/ui/trials/1/images/nosuch.png",
    "/ui/models/1/aspects/nosuch/image.png",
    "/ui/no/such/page",
)


def test_an_unknown_id_or_path_is_a_404_page(open_client: TestClient, seeded: seed.Seeded) -> None:
    for path in UNKNOWN:
        r = open_client.get(path)
        assert r.status_code == 404, (path, r.text)
        assert "Traceback" not in r.text
        if not path.endswith(".json"):
            assert r.headers["content-type"].startswith("text/html"), path
    # Known, but still running: no figure yet.
    r = open_client.get(f"/ui/experiments/{seeded.experiment_id}/plots/heatmap.png")
    assert r.status_code == 409 and "Traceback" not in r.text


def test_the_plan_form_shows_the_rest_plan_and_its_broken_step(
    open_client: TestClient, seeded: seed.Seeded
) -> None:
    mid = seeded.model_id
    page = open_client.get(f"/ui/models/{mid}").text
    form = {"csrf": csrf_of(page), "start": "tool-in-view", "goal": "pregrasp",
            "structure": "slide-slide", "belief": ""}  # fmt: skip
    html = open_client.post(f"/ui/models/{mid}/plan", data=form).text
    rest = open_client.post(
        f"/models/{mid}/plan",
        json={"goal": "pregrasp", "structure": "slide-slide", "start": "tool-in-view"},
    ).json()
    rows = re.findall(
        r'<tr class="[^"]*" data-index="(\d+)" data-kind="(\w+)" data-action="([^"]+)"', html
    )
    assert rows == [(str(s["index"]), s["kind"], s["action"]) for s in rest["steps"]]
    assert rest["broken"] and rest["broken"][0]["reason"].replace("ε", "") in html.replace("ε", "")


def test_the_plan_form_takes_a_belief_and_names_a_bad_field(
    open_client: TestClient, seeded: seed.Seeded
) -> None:
    mid = seeded.model_id
    token = csrf_of(open_client.get(f"/ui/models/{mid}").text)
    belief = "tool-in-view: 0.6, hand-beside-tool: 0.4"
    form = {"csrf": token, "start": "(belief)", "belief": belief,
            "goal": "pregrasp", "structure": "funnel-slide-funnel"}  # fmt: skip
    r = open_client.post(f"/ui/models/{mid}/plan", data=form)
    rest = open_client.post(
        f"/models/{mid}/plan",
        json={"goal": "pregrasp", "structure": "funnel-slide-funnel",
              "belief": {"tool-in-view": 0.6, "hand-beside-tool": 0.4}},
    ).json()  # fmt: skip
    assert r.status_code == 200 and f'data-start="{rest["start"]}"' in r.text
    form.update(belief="no colon here")
    r = open_client.post(f"/ui/models/{mid}/plan", data=form)
    assert r.status_code == 422 and "belief must be" in r.text
    form.update(start="tool-in-view", goal="nosuch")
    r = open_client.post(f"/ui/models/{mid}/plan", data=form)
    assert r.status_code == 422 and "nosuch" in r.text and "pregrasp" in r.text


def test_every_form_needs_this_sessions_csrf_token(
    make_client: Make, open_client: TestClient, seeded: seed.Seeded
) -> None:
    mid = seeded.model_id
    token = csrf_of(open_client.get(f"/ui/models/{mid}").text)
    other = make_client()
    other_token = csrf_of(other.get(f"/ui/models/{mid}").text)
    assert other_token != token
    plan = {"start": "tool-in-view", "goal": "pregrasp", "structure": "slide-slide"}
    queue = {**plan, "structure": "funnel-slide-funnel", "servo_mode": "paper", "seed": "1"}
    before = open_client.get("/trials").json()["total"]
    for path, form in ((f"/ui/models/{mid}/plan", plan), (f"/ui/models/{mid}/trials", queue),
                       ("/ui/logout", {})):  # fmt: skip
        for bad in ({}, {"csrf": ""}, {"csrf": other_token}):
            r = open_client.post(path, data={**form, **bad}, follow_redirects=False)
            assert r.status_code == 403 and escape(CSRF_FAILED) in r.text, (path, bad)
    # Without any session cookie the form is refused too (a cross-site post carries none).
    fresh = make_client()
    r = fresh.post(f"/ui/models/{mid}/trials", data={**queue, "csrf": token})
    assert r.status_code == 403
    assert open_client.get("/trials").json()["total"] == before
    r = open_client.post(f"/ui/models/{mid}/trials", data={**queue, "csrf": token},
                         follow_redirects=False)  # fmt: skip
    assert r.status_code == 303 and re.fullmatch(r"/ui/trials/\d+", r.headers["location"])
    assert open_client.get("/trials").json()["total"] == before + 1


def test_a_form_must_be_urlencoded(open_client: TestClient, seeded: seed.Seeded) -> None:
    r = open_client.post(f"/ui/models/{seeded.model_id}/trials", json={"csrf": "x"})
    assert r.status_code == 415


def test_with_a_token_and_closed_reads_only_the_login_shows(
    make_client: Make, seeded: seed.Seeded
) -> None:
    client = make_client(api_token=TOKEN)
    for path in ("/ui/models", f"/ui/models/{seeded.model_id}", f"/ui/trials/{seeded.trial_id}",
                 "/ui/trials", f"/ui/experiments/{seeded.experiment_id}", "/ui/experiments",
                 f"/ui/models/{seeded.model_id}/aspects/pregrasp/image.png"):  # fmt: skip
        r = client.get(path, follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"].startswith("/ui/login"), path
    assert client.get(f"/ui/experiments/{seeded.experiment_id}/progress.json").status_code == 401
    login = client.get("/ui/login?next=/ui/trials")
    assert login.status_code == 200 and 'type="password"' in login.text
    assert "screwdriver" not in login.text
    token = csrf_of(login.text)
    r = client.post("/ui/login", data={"csrf": token, "token": "wrong", "next": "/ui/trials"})
    assert r.status_code == 403 and "not the service&#39;s API token" in r.text
    assert client.get("/ui/models", follow_redirects=False).status_code == 303
    r = client.post("/ui/login", data={"csrf": token, "token": TOKEN, "next": "/ui/trials"},
                    follow_redirects=False)  # fmt: skip
    assert r.status_code == 303 and r.headers["location"] == "/ui/trials"
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "Path=/ui" in cookie
    assert client.get(f"/ui/models/{seeded.model_id}").status_code == 200
    page = client.get(f"/ui/models/{seeded.model_id}").text
    r = client.post("/ui/logout", data={"csrf": csrf_of(page)}, follow_redirects=False)
    assert r.status_code == 303
    assert client.get("/ui/models", follow_redirects=False).status_code == 303


def test_a_forged_or_stale_session_cookie_is_not_a_login(
    make_client: Make, seeded: seed.Seeded
) -> None:
    client = make_client(api_token=TOKEN)
    wrong_key = sess.signing_key("another-token", b"")
    client.cookies.set(sess.COOKIE, sess.encode(sess.new_session(True), wrong_key), path="/ui")
    assert client.get("/ui/models", follow_redirects=False).status_code == 303
    key = sess.signing_key(TOKEN, b"")
    stale = sess.UiSession("c", True, 0)
    assert sess.decode(sess.encode(stale, key), key) is None
    good = sess.encode(sess.new_session(True), key)
    assert sess.decode(good, key) is not None
    body, signature = good.split(".")
    assert sess.decode(body + "." + signature[::-1], key) is None
    assert sess.decode("garbage", key) is None and sess.decode("a.b", key) is None


def test_with_open_reads_pages_show_but_a_write_needs_the_token(
    make_client: Make, seeded: seed.Seeded
) -> None:
    client = make_client(api_token=TOKEN, open_reads=True)
    page = client.get(f"/ui/models/{seeded.model_id}")
    assert page.status_code == 200
    form = {"csrf": csrf_of(page.text), "start": "tool-in-view", "goal": "pregrasp",
            "structure": "funnel-slide-funnel", "servo_mode": "paper", "seed": "2"}  # fmt: skip
    before = client.get("/trials", headers=AUTH).json()["total"]
    r = client.post(f"/ui/models/{seeded.model_id}/trials", data=form)
    assert r.status_code == 403 and escape(WRITE_NEEDS_TOKEN) in r.text
    assert client.get("/trials", headers=AUTH).json()["total"] == before
    # The plan form is a read: it works without the token.
    plan = {"csrf": form["csrf"], "start": "tool-in-view", "goal": "pregrasp",
            "structure": "funnel-slide-funnel"}  # fmt: skip
    assert client.post(f"/ui/models/{seeded.model_id}/plan", data=plan).status_code == 200


def test_login_only_follows_a_next_inside_the_view(make_client: Make) -> None:
    client = make_client(api_token=TOKEN)
    for target in ("//evil.example/x", "https://evil.example/", "/docs", "/ui\\..\\x"):
        token = csrf_of(client.get("/ui/login").text)  # each login starts a new session
        r = client.post("/ui/login", data={"csrf": token, "token": TOKEN, "next": target},
                        follow_redirects=False)  # fmt: skip
        assert r.headers["location"] == "/ui/models", target


def test_the_lists_agree_with_the_rest_api(open_client: TestClient, seeded: seed.Seeded) -> None:
    html = open_client.get("/ui/models").text
    assert re.findall(r'data-model-id="(\d+)"', html) == [str(seeded.model_id)]
    done = open_client.get(f"/ui/trials?status=done&model_id={seeded.model_id}").text
    assert re.findall(r'data-trial-id="(\d+)"', done) == [str(seeded.trial_id)]
    queued = open_client.get("/ui/trials?status=queued").text
    rest = open_client.get("/trials", params={"status": "queued", "limit": 500}).json()["items"]
    shown = [int(i) for i in re.findall(r'data-trial-id="(\d+)"', queued)]
    assert shown == sorted((t["id"] for t in rest), reverse=True)[:50]
    assert open_client.get("/ui/trials?status=bogus").status_code == 422
    assert (
        "status must be one of queued, leased, done, dead"
        in open_client.get("/ui/trials?status=bogus").text
    )


def test_the_progress_json_matches_the_experiment(
    open_client: TestClient, seeded: seed.Seeded
) -> None:
    eid = seeded.experiment_id
    seed.finish_queued(open_client, 4)
    body = open_client.get(f"/ui/experiments/{eid}/progress.json").json()
    rest = open_client.get(f"/experiments/{eid}").json()
    assert (body["status"], body["progress"]) == (rest["status"], rest["progress"])
    assert body["progress"]["finished"] == 4
    cases = open_client.get(f"/experiments/{eid}/cases").json()["items"]
    keys = ("trial_id", "status", "outcome", "converged", "iterations", "final_error_xy_cm")
    assert body["cases"] == [{k: c[k] for k in keys} for c in cases]
    seed.finish_queued(open_client, seed.GRID**2 - 4)
    html = open_client.get(f"/ui/experiments/{eid}").text
    assert 'id="summary"' in html and "experiment.js" not in html
    for name in ("heatmap", "surface"):
        r = open_client.get(f"/ui/experiments/{eid}/plots/{name}.png")
        assert r.status_code == 200 and r.content.startswith(b"\x89PNG")


def test_a_large_graph_draws_every_aspect_and_edge_and_lays_a_plan_over_them(
    open_client: TestClient,
) -> None:
    body = chain_model("chain", 120)  # deeper than the layered layout takes: the grid one
    body["edges"] += [
        {"source": f"a{i}", "target": f"a{(i * 7 + 3) % 120}", "action": "slide",
         "error_bound_m": 0.001}
        for i in range(0, 120, 3)
        if (i * 7 + 3) % 120 not in (i, i + 1)
    ]  # fmt: skip
    model = seed.ok(open_client.post("/models", json=body), 201)
    html = open_client.get(f"/ui/models/{model['id']}").text
    assert re.findall(r'<g class="node" data-aspect="([^"]+)"', html) == [
        a["name"] for a in model["aspects"]
    ]
    drawn = [int(i) for i in re.findall(r'<g class="edge" data-edge-id="(\d+)"', html)]
    assert drawn == [e["id"] for e in model["edges"]]
    # Too many edges to label: each keeps its numbers in a tooltip.
    assert html.count('class="edge-label"') == 0 and html.count("<title>a0 → a1: slide") == 1
    token = csrf_of(html)
    form = {"csrf": token, "start": "a0", "goal": "a119", "structure": "funnel-slide-funnel"}
    planned = open_client.post(f"/ui/models/{model['id']}/plan", data=form).text
    rest = open_client.post(
        f"/models/{model['id']}/plan",
        json={"goal": "a119", "structure": "funnel-slide-funnel", "start": "a0"},
    ).json()
    slides = [f"{s['source']}-&gt;{s['target']}:{s['action']}" for s in rest["steps"]
              if s["kind"] == "slide"]  # fmt: skip
    assert re.findall(r'<g class="plan-edge[^"]*" data-key="([^"]+)"', planned) == slides
    # The drawing itself is the cached one: the plan only adds its layer.
    assert planned.count('<g class="edge"') == len(model["edges"])


def test_an_identify_trial_shows_its_identification_and_the_belief_over_models(
    open_client: TestClient,
) -> None:
    first = seed.ok(open_client.post("/models", json=screwdriver("sd-a")), 201)["id"]
    second = seed.ok(open_client.post("/models", json=screwdriver("sd-b")), 201)["id"]
    tid = seed.identify_trial(open_client, first, second)
    rest = open_client.get(f"/trials/{tid}").json()
    html = open_client.get(f"/ui/trials/{tid}").text
    assert 'id="identification"' in html and "max_actions after 2 actions" in html
    chart = re.search(r'id="model-belief-chart">(.*?)</svg>', html, re.S)
    assert chart is not None
    history = rest["belief_history"]
    for model_id, name in ((first, "sd-a"), (second, "sd-b")):
        want = [sum(d["p"] for d in h["distribution"] if d["model_id"] == model_id)
                for h in history]  # fmt: skip
        series = re.search(rf'data-aspect="{name}">(.*?)</g>', chart.group(1), re.S)
        assert series is not None, name
        drawn = [float(v) for v in re.findall(r'data-p="([0-9.]+)"', series.group(1))]
        assert drawn == pytest.approx(want, abs=1e-6)
    assert 'data-aspect="sd-a:pregrasp"' in html  # the joint belief names model and aspect


def test_the_static_assets_are_served_from_memory_and_nothing_else(
    open_client: TestClient,
) -> None:
    css = open_client.get("/ui/static/ui.css")
    assert css.status_code == 200 and css.headers["content-type"].startswith("text/css")
    js = open_client.get("/ui/static/experiment.js")
    assert js.status_code == 200 and js.headers["content-type"].startswith("text/javascript")
    for name in ("nope.css", "..%2Frender.py", "__init__.py", "%2e%2e%2f%2e%2e%2fapp.py"):
        assert open_client.get(f"/ui/static/{name}").status_code == 404, name


def test_a_plan_past_pregrasp_lays_its_gripper_edges_over_the_graph(
    open_client: TestClient,
) -> None:
    model = seed.ok(open_client.post("/models", json=grasping(successes=3)), 201)
    html = open_client.get(f"/ui/models/{model['id']}").text
    robot = "robot <strong>fetch</strong>, which can slide, funnel, grasp, lift, inspect, place"
    assert robot in html and '<td class="num">6.5 s</td>' in html  # lift-tool's own cost
    form = {"csrf": csrf_of(html), "start": "tool-in-view", "goal": "placed",
            "structure": "funnel-slide-funnel", "belief": ""}  # fmt: skip
    planned = open_client.post(f"/ui/models/{model['id']}/plan", data=form).text
    rows = re.findall(r'<tr class="[^"]*" data-index="(\d+)" data-kind="(\w+)"', planned)
    assert [kind for _, kind in rows] == [
        "slide", "funnel", "slide", "funnel", "grasp", "lift", "place",
    ]  # fmt: skip
    overlaid = re.findall(r'<g class="plan-edge[^"]*" data-key="([^"]+)"', planned)
    assert overlaid[-3:] == [
        "pregrasp-&gt;grasped:grasp-handle",
        "grasped-&gt;lifted:lift-tool",
        "lifted-&gt;placed:place-tool",
    ]


def test_a_plan_the_robot_cannot_run_is_named_on_the_page_not_a_500(
    open_client: TestClient,
) -> None:
    body = screwdriver("slides-only")
    body["robot"] = {"name": "pusher", "actions": ["slide"]}
    body["actions"] = [a for a in body["actions"] if a["kind"] == "slide"]
    model = seed.ok(open_client.post("/models", json=body), 201)
    html = open_client.get(f"/ui/models/{model['id']}").text
    form = {"csrf": csrf_of(html), "start": "tool-in-view", "goal": "pregrasp",
            "structure": "funnel-slide-funnel", "belief": ""}  # fmt: skip
    r = open_client.post(f"/ui/models/{model['id']}/plan", data=form)
    assert r.status_code in (200, 422) and "Traceback" not in r.text
    assert "robot pusher can do slide" in r.text
