"""The issue's per-object targets, measured in process (like `atg-worker trial`).

For one object: build its model by demonstration in the profile's world, then run `cases`
seeded funnel-slide-funnel trials from the first aspect to the last, each with the paper's
kinematic slide noise: case k pushes the first slide by PAPER_SLIDE1_MAGNITUDES_M[k // 8 % 3]
and every later slide by PAPER_SLIDE2_MAGNITUDES_M[k % 3], both in direction 2πk/8, trial seed
k. Reported: how many converged into the last aspect (the trial's last funnel, into the goal,
converged; as the experiments count "converged to pregrasp"), how many succeeded outright (every
funnel converged), the mean final X-Y error (ground truth, all cases) and each aspect's
keypoints after the depth filter (the build's observations).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import planner
from planner import ServoMode, Structure
from planner.noise_profile import PROFILES, TOOLS_PROFILE
from planner.objects import load_pair
from planner.paper import PAPER_DIRECTIONS, PAPER_SLIDE1_MAGNITUDES_M, PAPER_SLIDE2_MAGNITUDES_M
from sim_worker.sim.robot import world_for
from sim_worker.sim.scene import Scene
from sim_worker.trial.demonstration import build_demonstration
from sim_worker.trial.execute import execute_plan
from sim_worker.trial.filters import LocalFilter
from sim_worker.trial.result import FunnelRecord
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_from_plan

#: The issue's targets.
CONVERGENCE_MIN = 0.95
MEAN_ERROR_XY_MAX_CM = 0.5
KEYPOINTS_MIN = 100


@dataclass(frozen=True, slots=True)
class CaseResult:
    """converged: the last funnel, into the goal, converged; succeeded: the whole trial did."""

    case: int
    converged: bool
    succeeded: bool
    final_error_xy_cm: float | None
    reason: str


@dataclass(frozen=True, slots=True)
class ObjectTargets:
    name: str
    profile: str
    keypoints: dict[str, int]
    cases: tuple[CaseResult, ...]
    seconds: float

    @property
    def convergence(self) -> float:
        return sum(c.converged for c in self.cases) / max(len(self.cases), 1)

    @property
    def mean_error_xy_cm(self) -> float:
        errors = [c.final_error_xy_cm for c in self.cases if c.final_error_xy_cm is not None]
        return sum(errors) / len(errors) if errors else math.nan

    def misses(self) -> list[str]:
        out = []
        if self.convergence < CONVERGENCE_MIN:
            out.append(f"convergence {self.convergence:.1%} < {CONVERGENCE_MIN:.0%}")
        if not self.mean_error_xy_cm <= MEAN_ERROR_XY_MAX_CM:
            out.append(f"mean X-Y {self.mean_error_xy_cm:.2f} cm > {MEAN_ERROR_XY_MAX_CM} cm")
        for aspect, n in self.keypoints.items():
            if n < KEYPOINTS_MIN:
                out.append(f"{aspect} {n} keypoints < {KEYPOINTS_MIN}")
        return out


def slide_noise(case: int, actions: list[str]) -> dict[str, tuple[float, float]]:
    """The case's kinematic noise (X-Y m) per slide action, in plan order."""
    angle = 2.0 * math.pi * (case % PAPER_DIRECTIONS) / PAPER_DIRECTIONS
    m1 = PAPER_SLIDE1_MAGNITUDES_M[(case // PAPER_DIRECTIONS) % len(PAPER_SLIDE1_MAGNITUDES_M)]
    m2 = PAPER_SLIDE2_MAGNITUDES_M[case % len(PAPER_SLIDE2_MAGNITUDES_M)]
    out = {}
    for i, action in enumerate(actions):
        m = m1 if i == 0 else m2
        out[action] = (m * math.cos(angle), m * math.sin(angle))
    return out


def measure_object(
    name_or_path: str | Path,
    demo_path: str | Path | None = None,
    cases: int = 24,
    profile_name: str = TOOLS_PROFILE,
    servo_mode: ServoMode = ServoMode.PROBE_GN,
    build_seed: int = 0,
    log: Callable[[str], None] = lambda _line: None,
) -> ObjectTargets:
    obj, demo_spec = load_pair(name_or_path, demo_path)
    profile = PROFILES[profile_name]
    started = time.monotonic()
    first, goal = demo_spec.aspects[0].name, demo_spec.aspects[-1].name
    slides = [e.action for e in demo_spec.edges]
    results = []
    with Scene(world=world_for(profile), object_spec=obj) as scene:
        demo = build_demonstration(scene, profile=profile, seed=build_seed, spec=demo_spec)
        model = demo.model
        keypoints = {a.name: len(a.observation.keypoints) for a in demo.aspects}
        log(f"{obj.name}: built; keypoints {keypoints}")
        assets = demo.assets()
        structure = Structure.FUNNEL_SLIDE_FUNNEL

        def replan(start: str) -> tuple[PlannedStep, ...]:
            return steps_from_plan(planner.plan(model, goal, structure, start=start))

        steps = replan(first)
        for case in range(cases):
            spec = TrialSpec(
                start=first,
                goal=goal,
                structure=structure,
                steps=steps,
                servo_mode=servo_mode,
                seed=case,
                slide_offsets_m=slide_noise(case, slides),
                noise_profile=profile,
            )
            record = execute_plan(scene, assets, spec, LocalFilter(model), replan)
            funnels = [s for s in record.steps if isinstance(s, FunnelRecord)]
            converged = bool(funnels and funnels[-1].aspect == goal and funnels[-1].converged)
            result = CaseResult(
                case,
                converged,
                record.succeeded,
                record.final_error_xy_cm,
                "; ".join(record.failures),
            )
            results.append(result)
            log(
                f"{obj.name} case {case}: converged={converged} succeeded={record.succeeded} "
                f"final X-Y {record.final_error_xy_cm} cm {result.reason}"
            )
    return ObjectTargets(
        obj.name, profile.name, keypoints, tuple(results), time.monotonic() - started
    )


TABLE_HEADER = (
    "| object | FSF converged into the last aspect | every funnel converged | mean final X-Y, "
    "cm | keypoints per aspect (after the depth filter) | targets missed |",
    "|---|---|---|---|---|---|",
)


def targets_row(t: ObjectTargets) -> str:
    """One markdown table row: object, converged, succeeded, mean X-Y, keypoints, misses."""
    fewest = min(t.keypoints.items(), key=lambda kv: kv[1])
    converged = sum(c.converged for c in t.cases)
    succeeded = sum(c.succeeded for c in t.cases)
    misses = "; ".join(t.misses()) or "none"
    return (
        f"| {t.name} | {converged}/{len(t.cases)} ({t.convergence:.0%}) | "
        f"{succeeded}/{len(t.cases)} | "
        f"{t.mean_error_xy_cm:.2f} | {', '.join(f'{k} {v}' for k, v in t.keypoints.items())} "
        f"(fewest {fewest[1]}) | {misses} |"
    )
