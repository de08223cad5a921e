"""The funnel: keypoint visual servoing maths, probing, calibration, the loop, the controllers.

One module per concept: `maths` (pure numpy), `observer` (a frame per iteration), `target_error`
(potential and relative residual), `broyden`, `probing`, `calibration`, `jacobian_layout`,
`controller` (the Protocol) with `paper`, `probe_gn` and `oracle`, `stops` (the loop's stop
tests), `loop` (run_funnel) and `result`. The names callers use are exported here.
"""

from sim_worker.servo.calibration import Calibration, calibrate_epsilon
from sim_worker.servo.config import Epsilon, FunnelConfig
from sim_worker.servo.controller import Controller, Proposal
from sim_worker.servo.jacobian_layout import jacobian_fits, to_paper_layout
from sim_worker.servo.loop import CONTROLLERS, run_funnel
from sim_worker.servo.modes import parse_servo_mode
from sim_worker.servo.observer import Frame, Observer, SceneLike, Snapshot
from sim_worker.servo.probing import Measurement, measure_at, static_keypoints
from sim_worker.servo.result import FunnelResult, IterationRecord
from sim_worker.servo.stops import Stop
from sim_worker.vision.target import ServoTarget, as_target, target_from_keypoints

__all__ = [
    "CONTROLLERS",
    "Calibration",
    "Controller",
    "Epsilon",
    "Frame",
    "FunnelConfig",
    "FunnelResult",
    "IterationRecord",
    "Measurement",
    "Observer",
    "Proposal",
    "SceneLike",
    "ServoTarget",
    "Snapshot",
    "Stop",
    "as_target",
    "calibrate_epsilon",
    "jacobian_fits",
    "measure_at",
    "parse_servo_mode",
    "run_funnel",
    "static_keypoints",
    "target_from_keypoints",
    "to_paper_layout",
]
