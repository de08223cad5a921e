"""The funnel's joint command: each step is added to the last command, not to the sensed joints.

A position-controlled arm under gravity settles short of its command by a steady tracking error.
A step commanded from the sensed joints (sensed + step) lowers the command by that error at every
move, so the arm sinks by it each iteration; near the pose, where steps are as small as the
error, the hand drifts instead of converging (docs/decisions/0022-tracking-error-command.md).
A step added to the last command moves the sensed joints by the step, the error staying constant.
"""

from __future__ import annotations

import numpy as np


class JointCommand:
    """The joints (encoder frame) the funnel last commanded. It starts at the sensed joints (the
    funnel does not know the command before it), and restarts there when the arm lags the command
    by more than `max_lead_rad` (a contact blocks it: the command must not wind up against it)."""

    def __init__(self, sensed_q: np.ndarray, max_lead_rad: float) -> None:
        self._q = np.array(sensed_q, np.float64, copy=True)
        self.max_lead_rad = float(max_lead_rad)

    def after(self, sensed_q: np.ndarray, step_rad: np.ndarray) -> np.ndarray:
        """The command (7,) that moves the arm by step_rad from where it is (sensed_q); it
        becomes the last command."""
        sensed = np.asarray(sensed_q, np.float64)
        if float(np.linalg.norm(self._q - sensed)) > self.max_lead_rad:
            self._q = sensed.copy()
        self._q = self._q + np.asarray(step_rad, np.float64)
        return self._q.copy()
