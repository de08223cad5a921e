"""/docs works offline: headless Chromium renders Swagger UI from the service's own assets.

Every example in the OpenAPI document is a body its own schema accepts.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image
from pydantic import BaseModel

from planner import contract as schemas
from planner.contract import experiments as experiment_schemas
from planner.examples import screwdriver_model
from planner.wire import model_from_body
from tests.conftest import LiveServer

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--virtual-time-budget=5000",
]

pytestmark = [
    pytest.mark.chromium,
    pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary on PATH"),
]


def _chromium(args: list[str], profile: Path) -> subprocess.CompletedProcess[str]:
    assert CHROMIUM is not None
    return subprocess.run(
        [CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_the_docs_page_renders_offline(
    live_server: LiveServer, tmp_path: Path, screenshots_dir: Path
) -> None:
    html = live_server.url + "/docs"
    page = _chromium(["--dump-dom", html], tmp_path / "profile-dom")
    assert page.returncode == 0, page.stderr[-2000:]
    # Swagger UI builds the operation list in JS: these only exist if its bundle ran.
    assert "opblock" in page.stdout
    assert "/models/{model_id}/plan" in page.stdout
    assert "cdn.jsdelivr.net" not in page.stdout
    shot = tmp_path / "docs.png"
    done = _chromium(
        ["--window-size=1280,2000", f"--screenshot={shot}", html], tmp_path / "profile-shot"
    )
    assert done.returncode == 0 and shot.exists(), done.stderr[-2000:]
    pixels = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert pixels.std() > 10, "the screenshot is blank"
    assert (pixels < 128).mean() > 0.005, "no text on the page"
    # docs/images/docs-page.png under `make screenshots`
    target = screenshots_dir / "docs-page.png"
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(shot, target)


def test_redoc_is_served_from_local_assets(live_server: LiveServer) -> None:
    import httpx

    page = httpx.get(live_server.url + "/redoc").text
    assert "redoc" in page.lower() and "cdn.jsdelivr.net" not in page


def _schema_class(name: str) -> type[BaseModel]:
    for module in (schemas, experiment_schemas):
        cls = getattr(module, name, None)
        if isinstance(cls, type) and issubclass(cls, BaseModel):
            return cls
    raise AssertionError(f"no schema class named {name}")


def test_every_component_example_validates_against_its_schema(client: TestClient) -> None:
    components: dict[str, Any] = client.get("/openapi.json").json()["components"]["schemas"]
    checked = []
    for name, component in components.items():
        for example in component.get("examples", []):
            _schema_class(name).model_validate_json(json.dumps(example))
            checked.append(name)
    # The request bodies with a documented example, each checked above.
    assert {"AspectIn", "EdgeIn", "ModelIn", "PlanIn", "TrialIn", "ExperimentIn"} <= set(checked)


def test_the_model_example_is_the_papers_model_and_posts(client: TestClient) -> None:
    example = client.get("/openapi.json").json()["components"]["schemas"]["ModelIn"]["examples"][0]
    assert model_from_body(example) == screwdriver_model()
    assert client.post("/models", json=example).status_code == 201
