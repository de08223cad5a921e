"""The README's Python client example runs as written against a real service on loopback, and
the client refuses a body the contract refuses before sending it."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

from planner.contract import TrialIn
from sim_worker.errors import InvalidRequest, ServiceRejected
from sim_worker.remote.client import ServiceClient
from tests.conftest import LiveServer

README = Path(__file__).resolve().parents[3] / "README.md"


def _python_example() -> str:
    text = README.read_text(encoding="utf-8")
    section = text[text.index("### From Python") :]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match is not None, "the README's client section has no python block"
    return match.group(1)


def test_the_readme_client_example_creates_plans_and_queues(live_server: LiveServer) -> None:
    code = _python_example().replace("http://127.0.0.1:8000", live_server.url)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {})
    guaranteed, queued = out.getvalue().splitlines()
    assert guaranteed.startswith("True [(<ActionKind.SLIDE: 'slide'>, 'slide-to-beside'")
    assert queued.endswith(" queued")
    with ServiceClient(live_server.url) as atg:
        (trial,) = atg.list_trials().items
        assert (trial.model_id, trial.noise["profile"], trial.status) == (1, "realistic", "queued")


def test_the_client_refuses_a_bad_body_naming_the_field_and_sends_nothing(
    live_server: LiveServer,
) -> None:
    with ServiceClient(live_server.url) as atg:
        with pytest.raises(InvalidRequest, match=r"TrialIn\.structure"):
            atg.create_trial({"model_id": 1, "start": "a", "goal": "b", "structure": "loop"})
        with pytest.raises(ServiceRejected) as refused:
            atg.create_trial(TrialIn(model_id=9, start="a", goal="b", structure="slide-slide"))
        assert refused.value.status == 404
        assert atg.list_trials().total == 0
