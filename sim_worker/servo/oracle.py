"""oracle-gn, the benchmark's baseline: probe-gn's Gauss-Newton step with J_v re-measured by
finite differences (perturb each joint, re-observe, restore) before every step. The probes are
not counted as iterations. Slow; for benchmarks only.
"""

from __future__ import annotations

import numpy as np

from planner import ServoMode
from sim_worker.servo import maths
from sim_worker.servo.controller import ControllerSetup, Opening, Proposal, hold
from sim_worker.servo.observer import Frame
from sim_worker.servo.orientation import OrientationHold
from sim_worker.servo.probe_gn import (
    EpsilonStreak,
    gauss_newton_proposal,
    orientation_hold,
    self_motion_hold,
)
from sim_worker.servo.probing import measure_at
from sim_worker.servo.self_motion import SelfMotionHold


class OracleGnController:
    """Gauss-Newton on a J_v measured afresh at every observation."""

    mode = ServoMode.ORACLE_GN
    error_name = "hand median residual px"

    def __init__(self, setup: ControllerSetup) -> None:
        self._setup = setup
        size = setup.observer.target.size
        self.jacobian = (
            np.array(setup.jacobian, np.float64, copy=True)
            if setup.jacobian is not None
            else np.zeros((maths.GN_ROWS_PER_KEYPOINT * size, setup.n_joints))
        )
        self.static = setup.static
        self._streak = EpsilonStreak(setup.config.epsilon_frames)
        self._hold: OrientationHold | None = None
        self._self_motion: SelfMotionHold | None = None

    def start(self, frame: Frame, q: np.ndarray, max_iterations: int) -> Opening:
        self._hold = orientation_hold(self._setup.scene, q)
        self._self_motion = self_motion_hold(self._setup.scene, q)
        return Opening([])

    def learn(self, before: Frame, after: Frame, delta_q_rad: np.ndarray) -> None:
        """Nothing to learn: J_v is measured again before the next step."""

    def propose(self, frame: Frame, q: np.ndarray, potential: float) -> Proposal:
        setup = self._setup
        measured = measure_at(setup.scene, setup.observer, q, setup.config.probe_rad, base=frame)
        self.jacobian = measured.jacobian
        self.static = measured.static if setup.static is None else setup.static
        if frame.matched < setup.config.min_matched:
            return hold(setup.n_joints, float("nan"))
        proposal = gauss_newton_proposal(
            frame,
            setup.observer.target_v,
            self.jacobian,
            self.static,
            setup.config,
            q,
            self._hold,
            setup.observer.camera_px,
            self._self_motion,
        )
        return self._streak.judge(proposal, setup.n_joints)
