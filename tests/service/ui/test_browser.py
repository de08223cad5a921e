"""The browser view in a real browser: the Debian Chromium driven by Playwright against a real
`atg-service serve` on loopback, holding a model, a finished trial and an experiment.

The service has a token and open reads: the pages show without logging in, the form that writes
is refused until the token is given. Every request the pages make is recorded and must stay on
loopback. Screenshots of each page go to a tmp folder, or to docs/images/ui/ under
`make screenshots` (ATG_TEST_SCREENSHOTS=docs/images).
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

import httpx
import pytest
from playwright.sync_api import (
    Browser,
    Locator,
    Page,
    Request,
    Route,
    expect,
    sync_playwright,
)

from tests.conftest import LiveServer, chromium_binary, start_server, stop_server
from tests.service.factories import screwdriver
from tests.service.ui import seed

TOKEN = "ui-test-token"
LOOPBACK = {"127.0.0.1", "localhost", "::1"}

pytestmark = [
    pytest.mark.chromium,
    pytest.mark.skipif(chromium_binary() is None, reason="no chromium binary on PATH"),
]


@dataclass
class Stack:
    server: LiveServer
    api: httpx.Client
    seeded: seed.Seeded
    browser: Browser


def _serve_and_seed(folder: Path) -> tuple[LiveServer, httpx.Client, seed.Seeded]:
    env = {"ATG_API_TOKEN": TOKEN, "ATG_OPEN_READS": "true"}
    live = start_server(f"sqlite:///{folder / 'atg.db'}", folder / "server.log", env=env)
    api = httpx.Client(base_url=live.url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30)
    mid = seed.make_model(api)
    tid = seed.finished_trial(api, mid)
    other = seed.ok(api.post("/models", json=screwdriver("look-alike")), 201)["id"]
    identify = seed.identify_trial(api, mid, other)
    return live, api, seed.Seeded(mid, tid, seed.experiment(api, mid), identify)


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory, migrated_template: Path) -> Iterator[Stack]:
    """The service (started and seeded in a thread) and Chromium (launched meanwhile)."""
    folder = tmp_path_factory.mktemp("ui")
    shutil.copyfile(migrated_template, folder / "atg.db")  # migrating a new file takes seconds
    with ThreadPoolExecutor(max_workers=1) as pool, sync_playwright() as p:
        started = pool.submit(_serve_and_seed, folder)
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=["--no-sandbox"])
        live, api, seeded = started.result()
        try:
            yield Stack(live, api, seeded, browser)
        finally:
            api.close()
            stop_server(live)
            browser.close()


@pytest.fixture
def api(stack: Stack) -> httpx.Client:
    return stack.api


@pytest.fixture
def seeded(stack: Stack) -> seed.Seeded:
    return stack.seeded


@pytest.fixture
def page(stack: Stack) -> Iterator[Page]:
    """A fresh context (no cookies) whose every request is recorded; any that would leave
    loopback is aborted, and the test fails on it."""
    context = stack.browser.new_context(
        base_url=stack.server.url, viewport={"width": 1400, "height": 900}
    )
    seen: list[str] = []
    outside: list[str] = []

    def on_request(request: Request) -> None:
        seen.append(request.url)

    def guard(route: Route) -> None:
        host = urlparse(route.request.url).hostname or ""
        if route.request.url.startswith(("data:", "about:")) or host in LOOPBACK:
            route.continue_()
        else:
            outside.append(route.request.url)
            route.abort()

    context.on("request", on_request)
    context.route("**/*", guard)
    p = context.new_page()
    yield p
    context.close()
    assert seen, "the page made no request at all"
    assert outside == [], f"requests left loopback: {outside}"
    hosts = {urlparse(u).hostname for u in seen if not u.startswith("data:")}
    assert hosts <= LOOPBACK, hosts


def loaded_widths(images: Locator) -> list[int]:
    """Each image's natural width once it has loaded. The pages load images lazily, so each is
    scrolled into view first, as a reader would; an image out of view never loads, and
    `img.decode()` on it never settles, so the wait is Playwright's, which times out."""
    for i in range(images.count()):
        image = images.nth(i)
        image.scroll_into_view_if_needed()
        expect(image).to_have_js_property("complete", True)
    widths: list[int] = images.evaluate_all("imgs => imgs.map(i => i.naturalWidth)")
    return widths


Shot = Callable[[Page, str], None]


@pytest.fixture
def shot(screenshots_dir: Path) -> Shot:
    """shot(page, name): a full-page screenshot, screenshots_dir/ui/name.png."""
    folder = screenshots_dir / "ui"

    def take(page: Page, name: str) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(folder / f"{name}.png"), full_page=True)

    return take


def test_the_models_page_lists_the_model_with_its_counts(
    page: Page, seeded: seed.Seeded, shot: Shot
) -> None:
    page.goto("/ui/models")
    row = page.locator(f"#models tr[data-model-id='{seeded.model_id}']")
    cells = row.locator("td").all_inner_texts()
    assert cells[1:4] == ["screwdriver", "3", "2"]
    row.locator("a").click()
    page.wait_for_url(f"**/ui/models/{seeded.model_id}")
    page.goto("/ui/models")
    shot(page, "models")


def test_the_model_page_draws_every_aspect_and_edge_and_shows_markup_as_text(
    page: Page, api: httpx.Client, seeded: seed.Seeded, shot: Shot
) -> None:
    model = api.get(f"/models/{seeded.model_id}").json()
    page.goto(f"/ui/models/{seeded.model_id}")
    drawn = page.locator("svg.atg-graph g.node").evaluate_all(
        "nodes => nodes.map(n => n.dataset.aspect)"
    )
    assert drawn == [a["name"] for a in model["aspects"]]
    edges = page.locator("svg.atg-graph g.edge").evaluate_all(
        "edges => edges.map(e => [Number(e.dataset.edgeId), e.dataset.key])"
    )
    assert edges == [
        [e["id"], f"{e['source']}->{e['target']}:{e['action']}"] for e in model["edges"]
    ]
    for e in model["edges"]:
        label = (
            page.locator(f"svg.atg-graph g.edge[data-edge-id='{e['id']}'] text").text_content()
            or ""
        )
        assert e["action"] in label and f"εu={e['error_bound_m'] * 100:.2f} cm" in label
    # Every thumbnail is the aspect's stored picture, loaded from this service.
    sizes = page.locator("svg.atg-graph image").evaluate_all(
        "imgs => imgs.map(i => i.getBBox().width)"
    )
    assert len(sizes) == 3 and min(sizes) > 0
    for a in model["aspects"]:
        r = page.request.get(f"/ui/models/{seeded.model_id}/aspects/{a['name']}/image.png")
        assert (
            r.ok
            and r.body()
            == api.get(f"/models/{seeded.model_id}/aspects/{a['name']}/image.png").content
        )
    # The description holds a <script>: it reads as text and never runs.
    description = page.locator("#description")
    assert description.inner_text() == seed.DESCRIPTION
    assert description.locator("script, b").count() == 0
    assert page.title() != "pwned"
    analysis = api.get(f"/models/{seeded.model_id}/analysis").json()
    text = page.locator("#analysis").inner_text()
    assert f"Complete: {'yes' if analysis['complete'] else 'no'}" in text
    assert f"Sufficient: {'yes' if analysis['sufficient'] else 'no'}" in text
    shot(page, "model")


@pytest.mark.parametrize("structure", ["funnel-slide-funnel", "slide-slide"])
def test_the_plan_form_shows_the_plan_the_rest_call_returns(
    page: Page, api: httpx.Client, seeded: seed.Seeded, structure: str, shot: Shot
) -> None:
    body = {"goal": "pregrasp", "structure": structure, "start": "tool-in-view"}
    rest = api.post(f"/models/{seeded.model_id}/plan", json=body).json()
    page.goto(f"/ui/models/{seeded.model_id}")
    form = page.locator("#plan-form")
    form.locator("select[name=start]").select_option("tool-in-view")
    form.locator("select[name=goal]").select_option("pregrasp")
    form.locator("select[name=structure]").select_option(structure)
    form.locator("button[type=submit]").click()
    page.wait_for_selector("#plan")
    plan = page.locator("#plan")
    assert plan.get_attribute("data-structure") == rest["structure"]
    assert plan.get_attribute("data-start") == rest["start"]
    assert plan.get_attribute("data-goal") == rest["goal"]
    assert float(plan.get_attribute("data-success-probability") or "nan") == pytest.approx(
        rest["success_probability"], rel=1e-12
    )
    assert plan.get_attribute("data-guaranteed") == str(rest["guaranteed"]).lower()
    steps = page.locator("#plan-steps tbody tr").evaluate_all(
        "rows => rows.map(r => ({index: Number(r.dataset.index), kind: r.dataset.kind, "
        "action: r.dataset.action, source: r.dataset.source, target: r.dataset.target, "
        "certified: r.dataset.certified === 'true'}))"
    )
    keys = ("index", "kind", "action", "source", "target", "certified")
    assert steps == [{k: s[k] for k in keys} for s in rest["steps"]]
    broken = page.locator("#plan-broken li").all_inner_texts()
    assert broken == [f"step {b['index']}: {b['reason']}" for b in rest["broken"]]
    # Drawn on the graph: each slide of the plan is a plan edge, each funnel a ringed node.
    slides = {
        f"{s['source']}->{s['target']}:{s['action']}" for s in rest["steps"] if s["kind"] == "slide"
    }
    drawn = set(
        page.locator("svg.atg-graph g.plan-edge").evaluate_all("es => es.map(e => e.dataset.key)")
    )
    assert drawn == slides
    funnels = {s["target"] for s in rest["steps"] if s["kind"] == "funnel"}
    ringed = page.locator("svg.atg-graph g.plan-funnel").evaluate_all(
        "ns => ns.map(n => n.dataset.aspect)"
    )
    assert set(ringed) == funnels
    assert page.locator("svg.atg-graph g.plan-edge.broken").count() == (1 if rest["broken"] else 0)
    shot(page, f"model-plan-{structure}")


def test_the_trial_page_shows_each_step_with_its_images_and_the_belief(
    page: Page, api: httpx.Client, seeded: seed.Seeded, shot: Shot
) -> None:
    rest = api.get(f"/trials/{seeded.trial_id}").json()
    page.goto(f"/ui/trials/{seeded.trial_id}")
    assert page.locator("#trial-status").inner_text() == "done"
    assert page.locator("#trial-outcome").inner_text() == rest["result"]["outcome"]
    assert (
        page.locator("#trial-attempts").inner_text()
        == f"{rest['attempts']} of {rest['max_attempts']}"
    )
    steps = page.locator(".step")
    assert steps.count() == len(rest["result"]["steps"])
    for s in rest["result"]["steps"]:
        card = page.locator(f".step[data-index='{s['index']}']")
        if s["kind"] == "funnel":
            assert card.locator(".iterations").inner_text() == str(s["iterations"])
            assert card.locator(".excursion").inner_text() == f"{s['max_excursion_cm']:.2f} cm"
            assert card.locator(".force").inner_text() == f"{s['max_contact_force_n']:.2f} N"
            assert card.locator("svg.potential-chart").count() == 1
            images = card.locator("img")
            assert images.count() == 2
            assert loaded_widths(images) == [640, 640]
    # The chart is the trial's belief history: one point per create, predict and update.
    history = rest["belief_history"]
    assert len(history) == 1 + 2 * 2  # created, then predicted and updated for each slide
    assert page.locator("#belief-source").inner_text().startswith("From the trial's belief")
    series = page.locator("#belief-chart g.series").evaluate_all(
        "gs => gs.map(g => [g.dataset.aspect, "
        "Array.from(g.querySelectorAll('circle')).map(c => Number(c.dataset.p))])"
    )
    want = {
        a: [next(d["p"] for d in h["distribution"] if d["aspect"] == a) for h in history]
        for a in seed.ASPECTS
    }
    assert sorted(a for a, _ in series) == sorted(want)
    for aspect, ps in series:
        assert ps == pytest.approx(want[aspect], abs=1e-6), aspect
    last = {d["aspect"]: d["p"] for d in history[-1]["distribution"]}
    assert max(last, key=lambda a: last[a]) == rest["goal"]
    shot(page, "trial")


def test_the_trial_page_plays_the_trials_head_camera_video(
    page: Page, api: httpx.Client, seeded: seed.Seeded
) -> None:
    """Chromium itself decodes the stored WebM/VP9: its metadata (size, duration) and frames
    that it actually renders when played."""
    assert api.get(f"/trials/{seeded.trial_id}").json()["result"]["video"] == "video/webm"
    page.goto(f"/ui/trials/{seeded.trial_id}")
    video = page.locator("video#trial-video")
    assert video.count() == 1 and video.get_attribute("controls") is not None
    page.wait_for_function(
        "() => { const v = document.querySelector('#trial-video');"
        " return v.readyState >= 1 || v.error !== null; }",
        timeout=10_000,
    )
    facts = video.evaluate(
        "v => ({ready: v.readyState, error: v.error && v.error.message, duration: v.duration,"
        " width: v.videoWidth, height: v.videoHeight})"
    )
    assert facts["error"] is None, facts
    assert (facts["width"], facts["height"]) == (seed.TILE_W, seed.TILE_H)
    frames = 3 * seed.VIDEO_FRAMES_PER_VIEW
    assert facts["duration"] == pytest.approx(frames / 4, abs=0.3)  # 4 frames per second
    # evaluate() has no timeout of its own: a play() that never settles must not hang the suite.
    played = video.evaluate(
        "async v => { v.muted = true;"
        " const started = await Promise.race([v.play().then(() => 'playing', e => e.message),"
        "   new Promise(r => setTimeout(() => r('play() did not settle in 10 s'), 10000))]);"
        " await new Promise(r => setTimeout(r, 1000)); v.pause();"
        " return {started, time: v.currentTime,"
        "   shown: v.getVideoPlaybackQuality().totalVideoFrames}; }"
    )
    assert played["started"] == "playing", played
    assert played["time"] > 0.5 and played["shown"] >= 2, played


def test_an_identify_trial_page_shows_the_identification_and_the_belief_over_models(
    page: Page, api: httpx.Client, seeded: seed.Seeded, shot: Shot
) -> None:
    assert seeded.identify_trial_id is not None
    rest = api.get(f"/trials/{seeded.identify_trial_id}").json()
    page.goto(f"/ui/trials/{seeded.identify_trial_id}")
    assert page.locator("#trial-kind").inner_text().startswith("identify among models")
    rows = page.locator("#identification-actions tbody tr td:nth-child(2)").all_inner_texts()
    assert rows == [a["action"] for a in rest["result"]["identification"]["actions"]]
    models = page.locator("#model-belief-chart g.series").evaluate_all(
        "gs => gs.map(g => g.dataset.aspect)"
    )
    assert sorted(models) == ["look-alike", "screwdriver"]
    shot(page, "trial-identify")


def test_the_trials_page_filters_by_status_and_model(
    page: Page, api: httpx.Client, seeded: seed.Seeded, shot: Shot
) -> None:
    page.goto("/ui/trials")
    form = page.locator("#trial-filters")
    form.locator("select[name=status]").select_option("done")
    form.locator("select[name=model_id]").select_option(str(seeded.model_id))
    form.locator("button[type=submit]").click()
    page.wait_for_url(re.compile(r".*status=done.*"))
    shown = page.locator("#trials tbody tr").evaluate_all(
        "rows => rows.map(r => "
        "[Number(r.dataset.trialId), r.dataset.status, Number(r.dataset.modelId)])"
    )
    done = api.get("/trials", params={"status": "done", "limit": 500}).json()["items"]
    want = sorted(
        ([t["id"], "done", t["model_id"]] for t in done if t["model_id"] == seeded.model_id),
        reverse=True,
    )
    assert shown == want[:50] and seeded.trial_id in [t[0] for t in shown]
    page.goto("/ui/trials?status=queued")
    queued = page.locator("#trials tbody tr").evaluate_all(
        "rows => rows.map(r => r.dataset.status)"
    )
    assert set(queued) <= {"queued"}
    page.goto("/ui/trials")
    shot(page, "trials")


def test_the_experiment_page_follows_the_progress_and_then_shows_the_results(
    page: Page, api: httpx.Client, seeded: seed.Seeded, shot: Shot
) -> None:
    eid = seeded.experiment_id
    total = seed.GRID**2
    page.goto(f"/ui/experiments/{eid}")
    box = page.locator("#progress")
    assert box.get_attribute("data-status") == "running"
    assert box.get_attribute("data-finished") == "0"
    assert page.locator("#cases tbody tr").count() == total
    seen = [0]
    for batch in (3, 3):
        assert seed.finish_queued(api, batch) == batch
        want = seen[-1] + batch
        expect(box).to_have_attribute("data-finished", str(want), timeout=10_000)
        assert page.locator("#progress-text").inner_text() == f"{want} of {total} finished"
        # The finished cases' rows fill in without a reload.
        done_rows = page.locator("#cases tbody tr[data-status='done']")
        expect(done_rows).to_have_count(want)
        assert box.get_attribute("data-status") == "running"
        seen.append(want)
        if want == 3:
            shot(page, "experiment-running")
    assert seen == [0, 3, 6]
    # The last case finishes the experiment: the page reloads itself with the results.
    assert seed.finish_queued(api, total - 6) == total - 6
    page.wait_for_selector("#summary", timeout=15_000)
    assert page.locator("#experiment-status").inner_text() == "done"
    rest = api.get(f"/experiments/{eid}").json()
    summary = dict(
        zip(
            page.locator("#summary th").all_inner_texts(),
            page.locator("#summary td").all_inner_texts(),
            strict=True,
        )
    )
    assert float(summary["radius_m"]) == pytest.approx(rest["summary"]["radius_m"], abs=5e-5)
    plots = page.locator("img[data-plot]")
    assert sorted(plots.evaluate_all("is => is.map(i => i.dataset.plot)")) == sorted(rest["plots"])
    assert min(loaded_widths(plots)) > 100
    cases = api.get(f"/experiments/{eid}/cases").json()["items"]
    links = page.locator("#cases tbody tr td:nth-child(3) a").evaluate_all(
        "as => as.map(a => a.getAttribute('href'))"
    )
    assert links == [f"/ui/trials/{c['trial_id']}" for c in cases]
    shot(page, "experiment")
    page.locator("#cases tbody tr td:nth-child(3) a").first.click()
    page.wait_for_url(f"**/ui/trials/{cases[0]['trial_id']}")
    assert page.locator("#trial-status").inner_text() == "done"


def test_an_unknown_id_gives_a_404_page(page: Page, shot: Shot) -> None:
    for path in (
        "/ui/models/999999",
        "/ui/trials/999999",
        "/ui/experiments/999999",
        "/ui/models/x",
    ):
        response = page.goto(path)
        assert response is not None and response.status == 404
        assert "not found" in page.locator(".error-status").inner_text()
        assert "Traceback" not in page.content()
    shot(page, "not-found")


def test_a_write_without_the_token_is_refused_and_works_after_logging_in(
    page: Page, api: httpx.Client, seeded: seed.Seeded
) -> None:
    before = api.get("/trials").json()["total"]
    page.goto(f"/ui/models/{seeded.model_id}")
    with page.expect_response(lambda r: r.request.method == "POST") as refused:
        page.locator("#trial-form button[type=submit]").click()
    assert refused.value.status == 403
    assert "needs the API token" in page.locator(".error-message").inner_text()
    assert api.get("/trials").json()["total"] == before
    page.goto(f"/ui/login?next=/ui/models/{seeded.model_id}")
    page.fill("input[name=token]", "not-the-token")
    page.locator("form.card button[type=submit]").click()
    assert "not the service's API token" in page.locator(".error-message").inner_text()
    page.fill("input[name=token]", TOKEN)
    page.locator("form.card button[type=submit]").click()
    page.wait_for_url(f"**/ui/models/{seeded.model_id}")
    page.locator("#trial-form select[name=structure]").select_option("funnel-slide-funnel")
    page.locator("#trial-form button[type=submit]").click()
    page.wait_for_url(re.compile(r".*/ui/trials/\d+$"))
    tid = int(page.url.rsplit("/", 1)[1])
    assert api.get(f"/trials/{tid}").json()["status"] == "queued"
    assert api.get("/trials").json()["total"] == before + 1
