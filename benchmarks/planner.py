"""Planner timings on seeded random models; the last line printed is one JSON object.

plan: 1,000 aspects / 10,000 edges, random reachable (start, goal) pairs, warm cache (the compiled
graph exists) and cold (cache cleared before each call, so compilation is included).
predict / belief_update: 10 models x 1,000 aspects = 10,000 hypotheses, warm.
next_action: 10 models x 20 aspects x 5 actions, horizon 1, warm.
All times are medians (p50) in milliseconds.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable

import numpy as np

from planner import (
    Structure,
    UnreachableGoal,
    next_action,
    plan,
    predict,
    uniform_belief,
    update_appearance,
)
from planner.cache import clear
from planner.examples import random_model

SEED = 20240611


def _p50_ms(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def main() -> None:
    rng = np.random.default_rng(SEED)
    big = random_model(rng, "big", 1000, 10_000, 10)
    pairs: list[tuple[str, str]] = []
    while len(pairs) < 200:
        s, g = rng.integers(1000, size=2)
        try:
            plan(big, f"x{g}", Structure.FUNNEL_SLIDE_FUNNEL, start=f"x{s}")
        except UnreachableGoal:
            continue
        pairs.append((f"x{s}", f"x{g}"))
    it = iter(pairs * 2)

    def warm() -> None:
        s, g = next(it)
        plan(big, g, Structure.FUNNEL_SLIDE_FUNNEL, start=s)

    plan_p50 = _p50_ms(warm, 200)
    cold_it = iter(pairs)

    def cold() -> None:
        clear()
        s, g = next(cold_it)
        plan(big, g, Structure.FUNNEL_SLIDE_FUNNEL, start=s)

    plan_cold_p50 = _p50_ms(cold, 30)

    models = [random_model(rng, f"m{i}", 1000, 3000, 5) for i in range(10)]
    belief = predict(uniform_belief(models), models, "a0")  # compiles the joint structure
    label = models[3].aspects[7].appearance
    predict_p50 = _p50_ms(lambda: predict(belief, models, "a1"), 300)
    update_p50 = _p50_ms(lambda: update_appearance(belief, models, label, delta=0.1), 300)

    labels = ["red", "green", "blue", "yellow"]
    small = [random_model(rng, f"s{i}", 20, 40, 5, labels=labels) for i in range(10)]
    small_belief = uniform_belief(small)
    next_action(small_belief, small)
    next_p50 = _p50_ms(lambda: next_action(small_belief, small), 300)

    print(
        json.dumps(
            {
                "aspects": 1000,
                "edges": 10_000,
                "plan_p50_ms": round(plan_p50, 4),
                "plan_cold_p50_ms": round(plan_cold_p50, 4),
                "hypotheses": len(belief.hypotheses),
                "belief_update_p50_ms": round(update_p50, 4),
                "predict_p50_ms": round(predict_p50, 4),
                "next_action_p50_ms": round(next_p50, 4),
            }
        )
    )


if __name__ == "__main__":
    main()
