"""Bad or huge input is refused cheaply (issue 25, the input half): one test per defect the
probe found, each of which fails on the code before the fix (the docstrings say how)."""

from __future__ import annotations

import functools
import http.server
import json
import os
import re
import struct
import subprocess
import sys
import threading
import time
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from planner.objects import SpecError, load_object, object_to_wire
from planner.objects.spec import InlineFile, ObjectSpec, TextureSpec
from service import media
from service.app import create_app
from service.settings import Settings
from tests.conftest import chromium_binary, start_server, stop_server
from tests.service.factories import b64, observation, png_bytes, result, screwdriver, trial
from tests.service.ui import seed
from tests.service.ui.test_pages import csrf_of

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "tok-bounded-input-0123456789abcdef"
Make = Callable[..., TestClient]


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def bomb_png(side_px: int = 16000) -> bytes:
    """A 1-bit greyscale PNG of side_px^2 pixels, all black: ~31 KB that decodes to gigabytes
    in an 8-bit colour decoder (the probe's texture)."""
    ihdr = struct.pack(">IIBBBBB", side_px, side_px, 1, 0, 0, 0, 0)
    rows = zlib.compress(b"\0" * ((1 + (side_px + 7) // 8) * side_px), 9)
    return (
        b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", rows) + _chunk(b"IEND", b"")
    )


def _object_with_texture(data: bytes, file: str = "handle.png") -> dict[str, Any]:
    wire = object_to_wire(load_object("awl"))
    wire["textures"]["handle"] = {"image": InlineFile.of(file, data).model_dump(), "specular": 0.1}
    return wire


# --- 3. a null potential in a servo record --------------------------------------------------


def test_a_servo_record_with_a_null_potential_does_not_break_the_trial_page(
    client: TestClient,
) -> None:
    """The schema allows null where no keypoint matched; views.py did float(None) -> 500."""
    mid = seed.make_model(client)
    tid = seed.ok(client.post("/trials", json=trial(mid)), 201)["id"]
    claimed = seed.claim(client)
    body = seed.trial_result()
    body["steps"][1]["records"] = [[None, None, None], [None, 0.0, None], [2.0, 10.0, 0.1]]
    seed.ok(client.post(f"/trials/{tid}/result", json={"lease_token": claimed["lease_token"],
                                                        "result": body}))  # fmt: skip
    r = client.get(f"/ui/trials/{tid}")
    assert r.status_code == 200, r.text[:500]
    assert 'class="card step"' in r.text


def _extreme_result() -> dict[str, Any]:
    """A result at the schema's edges: nulls wherever allowed, extreme and negative numbers,
    a step index far past the others, images named for steps that do not exist."""
    records = [[None, None, None], [-1e15, 0.0, 1e15], [1e15, 1e15, -1e15], [0.0, None, 0.0]]
    step: dict[str, Any] = {
        "index": 10_000, "kind": "funnel", "action": "servo", "aspect": "pregrasp",
        "records": records, "converged": None, "iterations": 0, "error_xy_cm": 1e5,
        "most_likely_aspect": None, "diverged": True, "guard_stopped": None,
        "guard_retries": 10, "max_contact_force_n": 1e9,
    }  # fmt: skip
    only_none = {"index": 0, "kind": "slide", "action": "slide-to-beside",
                 "aspect": "hand-beside-tool", "records": [[None, None, None]]}  # fmt: skip
    png = b64(png_bytes(4, 3))
    return {
        "outcome": "failed", "reason": "", "final_error_xy_cm": None,
        "steps": [only_none, step, {**step, "index": 0, "records": []}],
        "images": {"step10000-start": png, "step77-converged": png, "x": png},
        "noise_profile": None, "tool_out_of_stand": None, "replans": {"count": 0, "max": 0},
        "start_unreachable": True,
    }  # fmt: skip


def test_a_result_at_the_schemas_edges_shows_on_every_page(client: TestClient) -> None:
    """The UI never answers 500 for a stored result the schema accepts."""
    mid = seed.make_model(client)
    tid = seed.ok(client.post("/trials", json=trial(mid)), 201)["id"]
    claimed = seed.claim(client)
    seed.ok(client.post(f"/trials/{tid}/result", json={"lease_token": claimed["lease_token"],
                                                        "result": _extreme_result()}))  # fmt: skip
    for path in (f"/ui/trials/{tid}", "/ui/trials", f"/ui/models/{mid}", "/ui/models"):
        r = client.get(path)
        assert r.status_code == 200, (path, r.text[:500])


# --- 4. decompression bombs and images that are not one plain PNG ---------------------------


def test_a_texture_that_declares_too_many_pixels_is_refused_from_its_header(
    client: TestClient,
) -> None:
    """The probe stored a 31 KB 16000^2 PNG as a texture (201): the pixel cap applied to
    observations and results only."""
    bomb = bomb_png()
    assert len(bomb) < 64 * 1024
    started = time.perf_counter()
    r = client.post("/models", json={**screwdriver(), "object": _object_with_texture(bomb)})
    assert r.status_code == 422, r.text[:300]
    assert r.json()["field"].startswith("object.textures.handle")
    assert "16000x16000 is too large" in r.json()["detail"]
    assert time.perf_counter() - started < 5.0  # the header, not a decode (3.7 s before)


def test_svg_bytes_named_png_are_not_a_texture(client: TestClient) -> None:
    """Only the file name's suffix was checked: an SVG named .png was stored."""
    svg = b'<svg xmlns="http://www.w3.org/2000/svg"><script>alert(1)</script></svg>'
    r = client.post("/models", json={**screwdriver(), "object": _object_with_texture(svg)})
    assert r.status_code == 422 and "missing PNG signature" in r.json()["detail"], r.text[:300]


def test_a_png_with_html_after_iend_is_refused_as_an_observation(client: TestClient) -> None:
    """Pillow decodes the image and ignores what follows IEND, so it was stored and served."""
    mid = seed.ok(client.post("/models", json=screwdriver()), 201)["id"]
    obs = observation()
    obs["rgb_png_b64"] = b64(png_bytes(8, 6) + b"<html><script>alert(1)</script></html>")
    r = client.put(f"/models/{mid}/aspects/pregrasp/observation", json=obs)
    assert r.status_code == 422 and "after IEND" in r.json()["detail"], r.text[:300]
    assert r.json()["field"] == "rgb_png_b64"


def test_the_header_check_refuses_what_a_decoder_should_not_see() -> None:
    from planner.objects.png import MAX_PIXELS, PngRefused, check_header

    good = png_bytes(8, 6)
    assert check_header(good).width_px == 8
    cases = {
        "bad CRC": good[:-5] + bytes([good[-5] ^ 1]) + good[-4:],
        "truncated": good[:40],
        "the first chunk is not IHDR": good[:8] + _chunk(b"tEXt", b"a\0b") + good[8:],
        "too large": bomb_png(8193),
    }
    for reason, data in cases.items():
        with pytest.raises(PngRefused) as info:
            check_header(data)
        assert reason in str(info.value), (reason, info.value)
    assert MAX_PIXELS == 8192 * 8192  # the same cap as observations


def test_the_worker_checks_a_texture_before_decoding_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """object_mjcf ran cv2.imdecode on any texture the spec held: 3.7 s and 1.6 GB for the
    probe's bomb. A spec built without validation (model_construct) still meets the check."""
    from sim_worker.errors import SceneError
    from sim_worker.sim.object_mjcf import _texture_png

    good = load_object("awl")
    texture = TextureSpec.model_construct(
        pattern=None, seed=None, base_rgb=None, specular=0.1,
        image=InlineFile.model_construct(file="b.png", sha256="0" * 64,
                                         data_base64=b64(bomb_png())),
    )  # fmt: skip
    spec = ObjectSpec.model_construct(**{**dict(good), "textures": {"handle": texture}})
    import sim_worker.sim.object_mjcf as object_mjcf

    def no_decode(*args: object) -> None:
        raise AssertionError("the worker decoded the bomb before checking its header")

    # Refused from its header: the decode (3.7 s and 1.6 GB before) is never reached.
    monkeypatch.setattr(object_mjcf.cv2, "imdecode", no_decode)
    with pytest.raises(SceneError, match="too large"):
        _texture_png(spec, "handle")


def test_a_worker_building_a_scene_at_the_texture_cap_stays_under_1_gb(tmp_path: Path) -> None:
    """Every accepted model: the largest textures an object may carry (MAX_TEXTURE_PIXELS, as
    two square images) and a worker's scene over it, in a fresh process: peak RSS <= 1 GB."""
    from planner.objects.spec import MAX_TEXTURE_PIXELS

    side = int((MAX_TEXTURE_PIXELS // 2) ** 0.5)
    script = f"""
import io, resource
from PIL import Image
from planner.objects import load_object, object_from_wire, object_to_wire
from planner.objects.spec import InlineFile
from sim_worker.sim.scene import Scene
buf = io.BytesIO(); Image.new("RGB", ({side}, {side}), (200, 100, 50)).save(buf, "PNG")
wire = object_to_wire(load_object("awl"))
image = InlineFile.of("big.png", buf.getvalue()).model_dump()
for name in ("handle", "steel"):
    wire["textures"][name] = {{"image": image, "specular": 0.1}}
del buf
Scene(object_spec=object_from_wire(wire), world="contact")
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""
    env = {**os.environ, "MUJOCO_GL": "egl"}
    out = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=120, check=True,
    )  # fmt: skip
    peak_mb = int(out.stdout.split()[-1]) / 1024
    assert peak_mb < 1024, peak_mb


def test_an_object_cannot_carry_more_texture_pixels_than_a_worker_can_hold() -> None:
    data = bomb_png(4096)  # within the per-image cap, over the per-object one
    with pytest.raises(SpecError, match="image pixels in all"):
        from planner.objects import object_from_wire

        object_from_wire(_object_with_texture(data))


# --- 5. checking images outside the write gate ------------------------------------------------


@pytest.fixture
def shared_loop_client(db_url: str) -> Iterator[TestClient]:
    """One event loop for every request (TestClient as a context manager), so that concurrent
    requests share the service's one write gate as they do under uvicorn."""
    app = create_app(Settings(database_url=db_url, migrate_on_start=False))
    with TestClient(app) as c:
        yield c
    app.state.sessions.dispose()


def test_checking_a_results_images_does_not_hold_the_write_gate(
    shared_loop_client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The image check ran inside the SQLite write gate: one result with 40 large images
    blocked every other write for 25 s. Here the check is held open until a concurrent write
    is done; with the check inside the gate that write waits for the hold (5 s) instead."""
    c = shared_loop_client
    mid = seed.ok(c.post("/models", json=screwdriver()), 201)["id"]
    tid = seed.ok(c.post("/trials", json=trial(mid)), 201)["id"]
    claimed = seed.claim(c)
    body = result()
    body["images"] = {"step1-start": b64(png_bytes(8, 6))}
    entered, release = threading.Event(), threading.Event()
    real = media.check_png

    def held_check(*args: Any, **kwargs: Any) -> tuple[int, int]:
        entered.set()
        release.wait(5.0)
        return real(*args, **kwargs)

    monkeypatch.setattr(media, "check_png", held_check)
    monkeypatch.setattr("service.operations.trials.check_png", held_check, raising=False)
    posted: dict[str, int] = {}

    def post_result() -> None:
        r = c.post(f"/trials/{tid}/result",
                   json={"lease_token": claimed["lease_token"], "result": body})  # fmt: skip
        posted["status"] = r.status_code

    worker = threading.Thread(target=post_result)
    worker.start()
    try:
        assert entered.wait(10.0), "the result's image check never ran"
        started = time.perf_counter()
        other = c.post("/models", json=screwdriver("another"))
        waited_s = time.perf_counter() - started
    finally:
        release.set()
        worker.join(20.0)
    assert other.status_code == 201, other.text[:300]
    assert waited_s < 2.5, f"a concurrent write waited {waited_s:.1f} s for the image check"
    assert posted["status"] == 200


# --- 6. spec files: aliases, depth, short errors ----------------------------------------------

BILLION_LAUGHS = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 9) + "]\n" for i in range(8)
)


def _spec_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "object.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_yaml_aliases_in_a_spec_file_are_a_spec_error_at_once(tmp_path: Path) -> None:
    """Nine levels of aliases ran demo-build for 58 s and 3 GB before a MemoryError."""
    path = _spec_file(tmp_path, BILLION_LAUGHS)
    assert path.stat().st_size < 2048
    started = time.perf_counter()
    with pytest.raises(SpecError) as info:
        load_object(path)
    assert time.perf_counter() - started < 5.0  # at once: 58 s and 3 GB before
    assert info.value.file == str(path) and info.value.field == "b.0"
    assert "aliases" in info.value.message


@pytest.mark.parametrize("nesting", ["[" * 50_000 + "]" * 50_000, "- " * 50_000 + "x"])
def test_50000_levels_of_nesting_are_a_spec_error_not_a_recursion_error(
    tmp_path: Path, nesting: str
) -> None:
    with pytest.raises(SpecError) as info:
        load_object(_spec_file(tmp_path, nesting))
    assert len(str(info.value)) < 500


def test_a_spec_error_quotes_only_an_excerpt_of_the_input(tmp_path: Path) -> None:
    """spec_error_from appended the whole input (got '...') to the message."""
    text = "name: " + "x" * 50_000 + "\n"
    with pytest.raises(SpecError) as info:
        load_object(_spec_file(tmp_path, text))
    assert info.value.field == "name" and len(str(info.value)) < 1000


def test_the_worker_cli_reports_a_billion_laughs_spec_in_one_short_line(tmp_path: Path) -> None:
    path = _spec_file(tmp_path, BILLION_LAUGHS)
    started = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-m", "sim_worker.cli.main", "demo-build", "--service", "http://127.0.0.1:9",
         "--object", str(path)],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode != 0 and "Traceback" not in out.stderr, out.stderr[-2000:]
    assert "aliases" in out.stderr and len(out.stderr) < 1000, out.stderr[-2000:]
    assert time.perf_counter() - started < 30.0


# --- 8. the smaller ones -----------------------------------------------------------------------


def _login(client: TestClient) -> str:
    """Log in through the form; returns the session cookie's value."""
    page = client.get("/ui/login")
    r = client.post("/ui/login", data={"csrf": csrf_of(page.text), "token": TOKEN,
                                       "next": "/ui/models"}, follow_redirects=False)  # fmt: skip
    assert r.status_code == 303, r.text[:300]
    return str(client.cookies.get("atg_ui"))


def test_logout_revokes_the_session_on_the_server(make_client: Make) -> None:
    """The cookie was self-contained: after logout the old cookie and its CSRF token still
    queued trials for 12 h."""
    client = make_client(api_token=TOKEN)
    mid = seed.ok(client.post("/models", json=screwdriver(),
                              headers={"Authorization": f"Bearer {TOKEN}"}), 201)["id"]  # fmt: skip
    old = _login(client)
    page = client.get(f"/ui/models/{mid}")
    assert page.status_code == 200
    csrf = csrf_of(page.text)
    assert client.post("/ui/logout", data={"csrf": csrf}, follow_redirects=False).status_code == 303
    client.cookies.clear()
    client.cookies.set("atg_ui", old, path="/ui")
    form = {"csrf": csrf, "start": "tool-in-view", "goal": "pregrasp",
            "structure": "funnel-slide-funnel", "servo_mode": "paper", "seed": "1"}  # fmt: skip
    r = client.post(f"/ui/models/{mid}/trials", data=form, follow_redirects=False)
    assert r.status_code in (303, 403) and "/ui/trials/" not in r.headers.get("location", "")
    assert client.get("/trials", headers={"Authorization": f"Bearer {TOKEN}"}).json()["total"] == 0


def test_a_cross_site_navigation_does_not_replace_a_live_session(make_client: Make) -> None:
    """A link from another site carries no SameSite=strict cookie; the page answered with a
    fresh unauthenticated cookie, which overwrote the live one in the browser."""
    client = make_client(api_token=TOKEN)
    live = _login(client)
    client.cookies.clear()  # as the browser withholds it on a cross-site navigation
    for path in ("/ui/models", "/ui/login", "/ui/trials/1", "/ui/nowhere"):
        r = client.get(path, headers={"Sec-Fetch-Site": "cross-site"}, follow_redirects=False)
        assert "set-cookie" not in r.headers, path
    r = client.get("/ui/models", headers={"Sec-Fetch-Site": "cross-site"})
    assert 'http-equiv="refresh"' in r.text  # reloads itself, same-site, with the cookie
    client.cookies.set("atg_ui", live, path="/ui")
    assert client.get("/ui/models", headers={"Sec-Fetch-Site": "same-origin"}).status_code == 200


def test_wrong_ui_logins_are_throttled(make_client: Make) -> None:
    client = make_client(api_token=TOKEN)
    csrf = csrf_of(client.get("/ui/login").text)
    codes = [
        client.post("/ui/login", data={"csrf": csrf, "token": f"guess-{i}"}).status_code
        for i in range(6)
    ]
    assert codes == [403] * 5 + [429]
    # While throttled even the right token waits: guessing cannot go on.
    r = client.post("/ui/login", data={"csrf": csrf, "token": TOKEN}, follow_redirects=False)
    assert r.status_code == 429 and int(r.headers["retry-after"]) > 0


@pytest.mark.parametrize(
    "path", ["/ui/models?offset=%C2%B2", "/ui/models/%C2%B2", "/ui/trials/%C2%B2",
             "/ui/trials?offset=" + "9" * 5000, "/ui/experiments/%D9%A3x"],
)  # fmt: skip
def test_ids_and_offsets_take_ascii_digits_only(open_client: TestClient, path: str) -> None:
    """str.isdigit() accepts '²', which int() refuses: 500. 5000 digits exceed int()'s limit."""
    r = open_client.get(path)
    assert r.status_code in (404, 422), (path, r.status_code)


@pytest.fixture
def open_client(make_client: Make) -> TestClient:
    return make_client()


def test_the_host_header_is_checked_against_the_trusted_hosts(
    db_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Any Host was answered, so a DNS-rebinding page could reach a loopback service."""
    monkeypatch.delenv("ATG_TRUSTED_HOSTS", raising=False)
    settings = Settings(database_url=db_url, migrate_on_start=False)
    assert settings.trusted_hosts == ["localhost", "127.0.0.1", "[::1]"]
    with TestClient(create_app(settings), base_url="http://127.0.0.1:8000") as c:
        assert c.get("/healthz").status_code == 200
        assert c.get("/healthz", headers={"Host": "[::1]:8000"}).status_code == 200
        assert c.get("/healthz", headers={"Host": "evil.example"}).status_code == 400
        assert c.get("/ui/models", headers={"Host": "rebound.example:8000"}).status_code == 400
        c.app.state.sessions.dispose()
    monkeypatch.setenv("ATG_TRUSTED_HOSTS", json.dumps(["localhost", "atg.example.org"]))
    assert Settings().trusted_hosts == ["localhost", "atg.example.org"]


def test_a_texture_symlink_beside_a_spec_is_not_followed_outside_it(tmp_path: Path) -> None:
    secret = tmp_path / "outside" / "secret.png"
    secret.parent.mkdir()
    secret.write_bytes(png_bytes(4, 4))
    spec_dir = tmp_path / "spec"
    spec_dir.mkdir()
    text = (ROOT / "planner/objects/library/awl/object.yaml").read_text()
    text = text.replace(
        "handle: {pattern: blobs, seed: 106, base_rgb: [230, 190, 40], specular: 0.1}",
        "handle: {image: handle.png}",
    )
    (spec_dir / "object.yaml").write_text(text)
    (spec_dir / "handle.png").symlink_to(secret)
    with pytest.raises(SpecError) as info:
        load_object(spec_dir)
    assert info.value.field == "textures.handle.image" and "outside" in info.value.message
    (spec_dir / "handle.png").unlink()
    (spec_dir / "handle.png").write_bytes(png_bytes(4, 4))
    assert load_object(spec_dir).textures["handle"].image is not None


def test_a_long_description_is_refused_with_a_short_422(client: TestClient) -> None:
    """object.description took 15 MiB, and a 422 echoed the whole input back."""
    wire = object_to_wire(load_object("awl"))
    wire["description"] = "d" * (4 * 1024 * 1024)
    r = client.post("/models", json={**screwdriver(), "object": wire})
    assert r.status_code == 422 and r.json()["field"] == "object.description"
    assert len(r.content) < 2000
    r = client.post("/models", json={**screwdriver(), "description": "e" * (4 * 1024 * 1024)})
    assert r.status_code == 422 and len(r.content) < 2000, len(r.content)
    assert r.json()["detail"][0]["input"].startswith("'eeee")


@pytest.mark.chromium
@pytest.mark.skipif(chromium_binary() is None, reason="no chromium binary on PATH")
def test_in_a_real_browser_a_link_from_another_site_keeps_the_login(
    tmp_path: Path, migrated_template: Path
) -> None:
    """As a user meets it: log in, then follow a link to the view from another site (a page on
    localhost, while the view is on 127.0.0.1). The browser withholds the SameSite=strict
    cookie on that navigation; the view answered as to a stranger (the login page, and a fresh
    cookie with it)."""
    import shutil

    from playwright.sync_api import sync_playwright

    shutil.copyfile(migrated_template, tmp_path / "atg.db")
    site = tmp_path / "site"
    site.mkdir()
    live = start_server(f"sqlite:///{tmp_path / 'atg.db'}", tmp_path / "server.log",
                        env={"ATG_API_TOKEN": TOKEN})  # fmt: skip
    (site / "link.html").write_text(f'<a id="go" href="{live.url}/ui/models">the view</a>')
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
    other = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    other_site = f"http://localhost:{other.server_address[1]}"
    threading.Thread(target=other.serve_forever, daemon=True).start()
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium_binary(), args=["--no-sandbox"])
            page = browser.new_context(base_url=live.url).new_page()
            page.goto("/ui/login?next=/ui/models")
            page.fill("input[name=token]", TOKEN)
            page.locator("form.card button[type=submit]").click()
            page.wait_for_url("**/ui/models")
            assert page.locator("form[action='/ui/logout']").count() == 1
            page.goto(f"{other_site}/link.html")  # localhost is another site than 127.0.0.1
            page.click("#go")
            page.wait_for_url(re.compile(r"^http://127\.0\.0\.1:\d+/ui/models$"))
            page.wait_for_selector("form[action='/ui/logout']", timeout=10_000)
            page.goto("/ui/models")  # and the cookie the browser holds is still the login
            assert page.locator("form[action='/ui/logout']").count() == 1
            browser.close()
    finally:
        other.shutdown()
        other.server_close()
        stop_server(live)
