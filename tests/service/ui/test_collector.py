"""The collector pause nests, resumes after the last build, and never turns on a collector that
was off."""

from __future__ import annotations

import gc

from service.ui.collector import collector_paused


def test_the_collector_is_off_inside_and_back_on_after_the_outermost_pause() -> None:
    assert gc.isenabled()
    with collector_paused():
        assert not gc.isenabled()
        with collector_paused():
            assert not gc.isenabled()
        assert not gc.isenabled()
    assert gc.isenabled()


def test_a_pause_leaves_an_already_disabled_collector_off() -> None:
    gc.disable()
    try:
        with collector_paused():
            assert not gc.isenabled()
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_the_collector_resumes_when_the_build_raises() -> None:
    try:
        with collector_paused():
            raise RuntimeError("bad row")
    except RuntimeError:
        pass
    assert gc.isenabled()
