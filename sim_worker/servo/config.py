"""The funnel's parameters and its ε-region thresholds."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner import ServoMode


@dataclass(frozen=True, slots=True)
class Epsilon:
    """ε-region thresholds: potential (px^2 + rad^2, the paper's test) and the hand's median
    relative residual (px, probe-gn's and oracle-gn's test, `target_error.HandError`)."""

    potential: float
    residual_px: float = np.inf


@dataclass(frozen=True, slots=True)
class FunnelConfig:
    """Controller parameters. Angles rad, image quantities px."""

    step_size: float = 1.0  # c in dtau = -c J# phi (paper) or the GN step fraction
    max_step_rad: float = 0.02  # safety limit on ||dtau|| per iteration
    mu: float = 0.1  # paper: Broyden update rate during servoing (the paper's 0.1)
    gn_online_mu: float | None = None  # probe-gn: online Broyden rate (None: off; it adds noise)
    max_matched: int = 150  # paper: K cap, strongest first (the potential costs K^2 pairs)
    gn_max_matched: int = 500  # probe-gn: the GN step is O(K), the small hand needs every match
    match_method: str = "ratio"  # "ratio" (one knn pass, faster) or "crosscheck"
    min_matched: int = 8  # fewer matches than this is "lost"
    lost_patience: int = 5  # consecutive lost iterations before giving up
    max_depth_m: float = 1.5  # depth filter: farther keypoints are background
    controllable_px_per_rad: float = 20.0  # row norm of (x, y) in J_v that makes a keypoint "hand"
    random_scale_px_per_rad: float = 50.0  # paper: scale of the random initial J_v
    probe_rad: float = 0.01  # probe-gn: size of one orthogonal probe move
    probe_when_memorised: bool = False  # probe-gn: probe even when a J_v is given
    gn_damping: float = 0.1  # Marquardt damping: lambda in A + lambda diag(A)
    gn_channel_weights: tuple[float, float, float, float] = (1.0, 1.0, 0.0, 1.0)  # x, y, angle, z
    gn_distal_joints: tuple[int, ...] = (4, 5, 6)  # the wrist: what moves the hand, not the forearm
    gn_proximal_weight: float = 1.0  # weight of keypoints only the other joints move (forearm)
    depth_ref_m: float = 0.6  # depth at which one metre of depth counts as fx px
    # calibrated for hand-beside-tool at 320x240 (calibrate_epsilon, 2 mm ring); per aspect,
    # calibrate again
    epsilon: Epsilon = field(default_factory=lambda: Epsilon(potential=1.3, residual_px=1.6))
    # Divergence: the error (the hand's median residual px for gn; phi, a squared distance, for
    # paper, against divergence_factor^2) has not set a new minimum for `divergence_window`
    # iterations and the median of its last values is above `divergence_factor` x max(that
    # minimum, its ε threshold): `safety.DivergenceWatch`.
    divergence_window: int = 6
    divergence_factor: float = 2.0
    # The hand's excursion from where the funnel started, by forward kinematics of the sensed
    # joints: a step that would take it further is not made. The largest region of attraction a
    # funnel is asked to cover is 3 cm (hand-beside-tool); 1 cm more allows for overshoot and a
    # curved path. A runaway is meant to be stopped earlier, by the divergence test.
    max_excursion_m: float = 0.04
    # On a robot with a forearm load cell (`loop.LoadCellScene`) each step is a guarded move at the
    # robot's threshold; a trip undoes the step and stops the funnel. False: plain moves (the
    # comparison of tests and benches).
    contact_guard: bool = True
    # A step is added to the last joint command (`command.JointCommand`); when the sensed joints
    # lag that command by more than this the arm is not following (a contact blocks it), and the
    # command restarts from the sensed joints. Well above the arm's steady tracking error under
    # gravity and a largest step, so a free arm never restarts
    # (docs/decisions/0022-tracking-error-command.md).
    max_command_lead_rad: float = 0.02
    # The ε-test's evidence (`target_error.HandError.seen_enough`): fractions of the target's hand
    # and static keypoints that must be matched.
    min_hand_fraction: float = 0.5
    min_static_fraction: float = 0.25
    # The Gauss-Newton modes' ε-test passes only on `epsilon_frames` consecutive frames, the arm
    # held still after the first: one noisy frame below ε is not evidence of the pose.
    epsilon_frames: int = 3
    # ... and with the hand's orientation (forward kinematics of the sensed joints) within this of
    # its orientation at the funnel's start: the residual barely sees a turn of the small hand
    # combined with a shift of its grasp site, so a turned hand is not at the pose
    # (docs/decisions/0016-epsilon-test.md).
    epsilon_max_rotation_rad: float = math.radians(1.0)
    # ... and with the hand's 3-D displacement from the target relative to the object
    # (`target_error.hand_shift_m`) below this: between the aspects' 2 mm ε radius and the
    # tightest false-convergence bound, 5 mm (its readings at both:
    # docs/decisions/0016-epsilon-test.md).
    epsilon_shift_m: float = 0.003
    # ... and with the static keypoints moving together (`target_error.reference_refusal`): more
    # than `reference_outliers_max` of them beyond `reference_outlier_px` from the others' median
    # image displacement and within it of each other, or seeing a depth more than
    # `reference_depth_outlier_m` from the target's where they should be, and the reference is
    # not one object at rest. Each bound is the second-largest deviation measured with the tool
    # at rest, rounded up (docs/decisions/0017-epsilon-test-reference-check.md): the largest is
    # often a gross mismatch, hence one outlier is allowed. Gross mismatches persist over held
    # frames, so only outliers that moved together count.
    reference_outlier_px: float = 6.0
    reference_depth_outlier_m: float = 0.01
    reference_outliers_max: int = 1
    # Weight of the orientation hold in the Gauss-Newton step (`orientation.OrientationHold`): a
    # turn of 1 rad from the start costs as much as this many px at every used keypoint (573: one
    # degree as ten pixels, a nearly hard hold). 0 leaves the orientation to the image alone.
    gn_rotation_px_per_rad: float = 10.0 * math.degrees(1.0)
    # Weight of the self-motion hold (`self_motion.SelfMotionHold`): the arm's elbow swivel away
    # from the funnel's start costs this many px per rad at every used keypoint. 0: no hold.
    gn_self_motion_px_per_rad: float = 100.0

    def max_matched_for(self, mode: ServoMode) -> int:
        """The keypoint cap of a mode's observations: the paper's potential is quadratic in K."""
        return self.max_matched if mode is ServoMode.PAPER else self.gn_max_matched
