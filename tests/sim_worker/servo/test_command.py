"""The funnel's joint command (sim_worker/servo/command.py) on an arm that settles short of its
command by a steady tracking error, as a position-controlled arm under gravity does."""

from __future__ import annotations

import numpy as np

from sim_worker.servo.command import JointCommand

# a steady tracking error (rad) as large as the contact world's arm shows under gravity (5.18)
SAG_RAD = np.array([1.38, 0.35, 0.09, 0.82, 0.01, -0.32, 0.0]) * 1e-3


class SaggingArm:
    """Reaches its command less SAG_RAD, unless blocked: then it stays where it is."""

    def __init__(self) -> None:
        self.q = np.zeros(7)
        self.blocked = False

    def move(self, command: np.ndarray) -> np.ndarray:
        if not self.blocked:
            self.q = np.asarray(command, float) - SAG_RAD
        return self.q.copy()


def test_steps_added_to_the_command_move_the_arm_by_the_steps() -> None:
    step = np.array([1.3, 0.2, -0.1, 0.6, 0.0, -0.7, 0.2]) * 1e-3  # awl case 0's steps, about
    arm, naive = SaggingArm(), SaggingArm()
    arm.move(np.zeros(7))
    naive.move(np.zeros(7))
    start = arm.q.copy()
    command = JointCommand(arm.q, max_lead_rad=0.02)
    for _ in range(50):
        arm.move(command.after(arm.q, step))
        naive.move(naive.q + step)  # sensed + step: the arm sinks by its tracking error each time
    np.testing.assert_allclose(arm.q - start, 50 * step - SAG_RAD, atol=1e-12)
    # joint 0 asked for +65 mrad; commanded from the sensed joints it moved 4 mrad
    np.testing.assert_allclose(naive.q - start, 50 * (step - SAG_RAD), atol=1e-12)
    assert naive.q[0] - start[0] < 0.1 * (arm.q[0] - start[0])


def test_a_blocked_arm_does_not_wind_the_command_up() -> None:
    arm = SaggingArm()
    arm.move(np.zeros(7))
    command = JointCommand(arm.q, max_lead_rad=0.02)
    arm.blocked = True
    step = np.full(7, 0.003)
    leads = []
    for _ in range(100):
        target = command.after(arm.q, step)
        arm.move(target)
        leads.append(float(np.linalg.norm(target - arm.q)))
    assert max(leads) <= 0.02 + float(np.linalg.norm(step)) + 1e-12
    assert min(leads) < 0.01  # it restarted from the sensed joints
