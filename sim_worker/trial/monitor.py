"""The ground truth of a step, read only inside `scene.evaluation()`: to report a step's errors,
contact forces, the tool's displacement and the hand's excursion, never to decide."""

from __future__ import annotations

import numpy as np

from sim_worker.sim.scene import Scene


def _finite_or_none(value: float) -> float | None:
    return value if np.isfinite(value) else None


def errors_cm(scene: Scene, truth_m: np.ndarray | None) -> tuple[float | None, float | None]:
    """The hand's X-Y and 3-D distances (cm) from a demonstrated pose relative to the tool
    (ground truth, read in evaluation); None without a demonstrated pose."""
    if truth_m is None:
        return None, None
    with scene.evaluation():
        delta = scene.hand_relative_to_tool_m() - np.asarray(truth_m, float)
    return (
        _finite_or_none(float(np.linalg.norm(delta[:2]) * 100.0)),
        _finite_or_none(float(np.linalg.norm(delta) * 100.0)),
    )


class StepMonitor:
    """The ground truth of one step, read in evaluation after each of the robot's moves: the
    largest robot-vs-world contact force and the hand's largest distance from where the step
    started (a funnel moves many times)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.max_contact_force_n = 0.0
        self.max_excursion_m = 0.0
        with scene.evaluation():
            self._start_hand_m = scene.hand_position_m()

    def __call__(self) -> None:
        with self.scene.evaluation():
            force_n = self.scene.last_move.max_contact_force_n
            hand_m = self.scene.hand_position_m()
        self.max_contact_force_n = max(self.max_contact_force_n, float(force_n))
        excursion_m = float(np.linalg.norm(hand_m - self._start_hand_m))
        self.max_excursion_m = max(self.max_excursion_m, excursion_m)

    def tool_displacement_cm(self) -> float:
        with self.scene.evaluation():
            return self.scene.tool_displacement_cm()
