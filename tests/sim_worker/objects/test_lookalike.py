"""The zoom tells the screwdriver from the awl where no other head view does (realistic world,
models at build seed 0, one trial seed: the measured ratios are in docs/objects.md)."""

from __future__ import annotations

import pytest

from sim_worker.objects.lookalike import LOOKALIKE_RATIO_MAX, ratio_table, view_ratios

pytestmark = pytest.mark.sim


def test_only_the_zoom_tells_the_screwdriver_from_the_awl() -> None:
    rows = {r.view: r for r in view_ratios("screwdriver", "awl", seeds=range(1))}
    assert list(rows) == [
        "tool-in-view",
        "tool-from-left",
        "tool-from-right",
        "tool-from-above",
        "tool-zoomed",
    ]
    # the default view cannot tell them apart (the object-library issue's look-alike bound) and
    # neither can turning the head; the zoom can, either object being the true one
    for view in ("tool-in-view", "tool-from-left", "tool-from-right", "tool-from-above"):
        assert rows[view].worst < LOOKALIKE_RATIO_MAX, view
    assert rows["tool-zoomed"].least > 10.0
    table = ratio_table(list(rows.values()))
    assert table[0].startswith("| pair | tool-in-view |") and len(table) == 3
