"""The topple: a manual action that tips the tin over through contacts, by its own controller,
so that its labelled face (the only difference between tin-red and tin-blue) faces up; and the
lying tin's own chain on to a pregrasp of it."""

from __future__ import annotations

import numpy as np
import pytest

import planner
from planner import Structure
from planner.enums import Controller
from planner.errors import UnreachableGoal
from planner.model import Action, ActionKind
from planner.noise_profile import IDEAL, PROFILES
from planner.objects import demonstrated_model, load_demonstration, load_object, slide_actions
from planner.objects.goals import goal_aspects
from sim_worker.actions.manual import MANUAL_CONTROLLERS, run_manual_action
from sim_worker.actions.topple import ToppleFailed, ToppleParameters, run_topple
from sim_worker.errors import SimError
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import PARK_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.demonstration import build_demonstration, demonstrable
from sim_worker.trial.execute import run_steps
from sim_worker.trial.filters import LocalFilter
from sim_worker.trial.result import FunnelRecord
from sim_worker.trial.spec import TrialSpec, steps_from_plan

pytestmark = pytest.mark.sim


def _topple_action(name: str = "tin-red") -> Action:
    spec = load_demonstration(name)
    model = demonstrated_model(name, spec, {a: (0.0, 0.0, 0.0) for a in slide_actions(spec)})
    action = model.action(next(m.action for m in spec.manual if m.controller == Controller.TOPPLE))
    assert action.controller == Controller.TOPPLE
    return action


def _label_normal(scene: Scene, name: str) -> np.ndarray:
    """The labelled face's outward normal in the world (the label is on the tin's -y face)."""
    spec = load_object(name)
    label = spec.part("label")
    assert label.pos_m[1] < -spec.part("body").size_m[1]  # outside the body's -y face
    rotation = scene.data.xmat[scene.body_id(name)].reshape(3, 3)
    return -rotation[:, 1]


@pytest.mark.parametrize("seed", [0, 3])
def test_the_topple_tips_the_tin_over_through_contacts_label_up(seed: int) -> None:
    profile = PROFILES["realistic"]
    errors = draw_trial_errors(profile, seed, 7)
    forces: list[float] = []
    with Scene(world="contact", object_spec=load_object("tin-red")) as scene:
        scene.reset(
            stand_jitter_m=errors.tool_xy_jitter_m, stand_yaw_rad=errors.tool_yaw_jitter_rad
        )
        robot = Robot(scene, profile, errors)
        before = scene.tool_handle_position_m()
        assert scene.tool_tilt_rad() < 0.05
        # standing, the labelled face looks sideways, away from the head camera at y = 0
        assert abs(_label_normal(scene, "tin-red")[2]) < 0.05

        def read_force() -> None:
            with scene.evaluation():
                forces.append(scene.last_move.max_contact_force_n)

        with robot.watching(read_force), scene.guarded():
            run_manual_action(robot, _topple_action())
        moved = scene.tool_handle_position_m() - before
        # the hand touched the tin, which fell to the robot's left (+y) onto its left face
        assert max(forces) > 0.5, forces
        assert moved[1] > 0.05 and moved[2] < -0.05, moved
        assert scene.tool_tilt_rad() > np.radians(80)
        assert _label_normal(scene, "tin-red")[2] > 0.95
        assert np.allclose(robot.joint_positions(), PARK_Q, atol=0.05)


def test_in_the_ideal_world_nothing_collides_and_the_tin_stays_standing() -> None:
    with Scene(world="ideal", object_spec=load_object("tin-blue")) as scene:
        scene.reset()
        robot = Robot(scene, IDEAL)
        before = scene.tool_handle_position_m()
        top = run_topple(robot, ToppleParameters.from_action(_topple_action("tin-blue").parameters))
        assert np.array_equal(scene.tool_handle_position_m(), before)
        # the targets are relative to the cloud's top: the tin is 18 cm tall
        assert top[2] - scene.table_top_z_m == pytest.approx(0.18, abs=0.01)


def test_a_topple_out_of_reach_is_refused_before_the_arm_moves() -> None:
    far = ToppleParameters(np.array([0.0, 0.0, 2.0]), np.zeros(3), np.array([0.0, 0.1, 0.0]), 2)
    with Scene(world="ideal", object_spec=load_object("tin-red")) as scene:
        scene.reset()
        with pytest.raises(ToppleFailed, match=r"topple: .* out of reach"):
            run_topple(Robot(scene, IDEAL), far)
        assert np.array_equal(scene.joint_positions(), PARK_Q)
    without_push = {"waypoints": 2.0} | {
        f"{v}_{axis}_m": 0.0 for v in ("approach", "start") for axis in ("dx", "dy", "dz")
    }
    with pytest.raises(ToppleFailed, match="missing 'push_dx_m'"):
        ToppleParameters.from_action(without_push)


def test_a_controller_that_is_not_a_manual_one_is_refused_by_name() -> None:
    with Scene(world="ideal", object_spec=load_object("tin-red")) as scene:
        scene.reset()
        robot = Robot(scene, IDEAL)
        with pytest.raises(SimError, match="'visual_servo' is not a manual one") as info:
            run_manual_action(robot, Action("servo", ActionKind.FUNNEL, controller="visual_servo"))
        assert all(c in str(info.value) for c in MANUAL_CONTROLLERS)
        assert np.array_equal(scene.joint_positions(), PARK_Q)


def test_a_toppled_tins_plan_reaches_the_lying_tin_pregrasp_through_contacts() -> None:
    """The model demonstrated through the real topple (realistic, build seed 0) plans from the
    toppled tin to pregrasp-toppled, and a trial (seed 0) that topples the tin runs that plan:
    every funnel converges and the hand ends within 0.5 cm of the demonstrated pose relative to
    the lying tin, which is still lying label up (ground truth for evaluation only)."""
    profile = PROFILES["realistic"]
    with Scene(world="contact", object_spec=load_object("tin-red")) as scene:
        demo = build_demonstration(scene, profile=profile, seed=0)
        model = demo.model
        goals = goal_aspects(model, "pregrasp")
        assert goals == ("pregrasp", "pregrasp-toppled")
        with pytest.raises(UnreachableGoal):
            planner.plan(model, "pregrasp", Structure.FUNNEL_SLIDE_FUNNEL, start="tool-toppled")
        steps = steps_from_plan(
            planner.plan(model, goals[1], Structure.FUNNEL_SLIDE_FUNNEL, start="tool-toppled")
        )
        errors = draw_trial_errors(profile, 0, 7)
        scene.reset(
            stand_jitter_m=errors.tool_xy_jitter_m, stand_yaw_rad=errors.tool_yaw_jitter_rad
        )
        robot = Robot(scene, profile, errors)
        spec = TrialSpec(
            start="tool-toppled",
            goal=goals[1],
            structure=Structure.FUNNEL_SLIDE_FUNNEL,
            steps=steps,
            noise_profile=profile,
        )
        with scene.guarded():
            run_manual_action(robot, model.action("topple"))
            record = run_steps(
                robot, demo.assets(), spec, LocalFilter(model), lambda _s: (), None, None
            )
        funnels = [s for s in record.steps if isinstance(s, FunnelRecord)]
        assert [f.aspect for f in funnels] == ["hand-beside-toppled", "pregrasp-toppled"]
        assert all(f.converged for f in funnels), record.failures
        assert record.succeeded and record.final_error_xy_cm is not None
        assert record.final_error_xy_cm <= 0.5
        assert scene.tool_tilt_rad() > np.radians(80)
        assert _label_normal(scene, "tin-red")[2] > 0.95


def test_where_nothing_collides_the_chain_after_the_topple_is_left_out() -> None:
    """In the ideal world the topple moves nothing, so there is no lying tin to demonstrate the
    chain relative to: the model leaves it out (and the standing tin's aspects are unchanged)."""
    spec = load_demonstration("tin-red")
    assert demonstrable(spec, "contact") is spec
    ideal = demonstrable(spec, "ideal")
    assert [m.then for m in ideal.manual] == [[], []]
    assert [m.model_copy(update={"then": []}) for m in spec.manual] == list(ideal.manual)
    assert ideal.aspects == spec.aspects and ideal.views == spec.views
    with Scene(160, 120, world="ideal", object_spec=load_object("tin-red")) as scene:
        model = build_demonstration(scene, calibrate=False).model
    names = {a.name for a in model.aspects}
    assert "tool-toppled" in names and not names & {f.name for m in spec.manual for f in m.then}
    assert goal_aspects(model, "pregrasp") == ("pregrasp",)
