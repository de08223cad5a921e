"""A real `atg-service serve` (uvicorn) on a loopback port, driven over HTTP with httpx."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import httpx
from fastapi.testclient import TestClient

from tests.conftest import LiveServer, start_server, stop_server
from tests.service.factories import result, screwdriver, trial


def test_the_worker_protocol_over_real_http(live_server: LiveServer) -> None:
    with httpx.Client(base_url=live_server.url, timeout=10) as http:
        assert http.get("/healthz").json() == {"status": "ok", "database": "ok"}
        mid = http.post("/models", json=screwdriver()).json()["id"]
        tid = http.post("/trials", json=trial(mid)).json()["id"]
        claim = http.post("/workers/claim", json={"worker_id": "live", "lease_s": 60}).json()
        assert claim["trial"]["id"] == tid
        token = claim["lease_token"]
        assert http.post(f"/trials/{tid}/heartbeat", json={"lease_token": token}).status_code == 200
        r = http.post(f"/trials/{tid}/result", json={"lease_token": token, "result": result()})
        assert r.status_code == 200 and r.json()["status"] == "done"
        assert http.get(f"/trials/{tid}/images/final.png").headers["content-type"] == "image/png"
        assert http.get("/openapi.json").json()["info"]["title"] == "atg"


def test_the_service_creates_and_migrates_a_new_database_file(tmp_path: Path) -> None:
    path = tmp_path / "new.db"
    server = start_server(f"sqlite:///{path}", tmp_path / "log", env={"ATG_API_TOKEN": "t"})
    try:
        assert path.exists()
        r = httpx.post(f"{server.url}/models", json=screwdriver())
        assert r.status_code == 401
    finally:
        stop_server(server)


def test_db_upgrade_command(tmp_path: Path) -> None:
    path = tmp_path / "cli.db"
    cmd = [
        sys.executable,
        "-m",
        "service.cli",
        "db",
        "upgrade",
        "--database-url",
        f"sqlite:///{path}",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert "is at head" in done.stdout
    assert path.exists()


def test_a_bad_database_url_exits_non_zero_without_a_traceback(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "service.cli", "db", "upgrade", "--database-url", "nosuch://x"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 1
    assert "Traceback" not in done.stderr and done.stderr.startswith("atg-service:")


def test_healthz_is_503_when_the_database_cannot_be_opened(tmp_path: Path) -> None:
    from service.app import create_app
    from service.settings import Settings

    missing = tmp_path / "no" / "such" / "dir" / "atg.db"
    app = create_app(Settings(database_url=f"sqlite:///{missing}", migrate_on_start=False))
    with TestClient(app) as client:
        r = client.get("/healthz")
    app.state.sessions.dispose()
    assert r.status_code == 503
    assert r.json()["detail"].startswith("database: ")
