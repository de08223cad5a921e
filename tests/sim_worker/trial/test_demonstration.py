"""The scripted demonstration builds a model the planner certifies; posting is all-or-nothing."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

import planner
from planner.contract import ModelIn, ObservationIn
from planner.noise_profile import REALISTIC
from sim_worker.cli import main as cli
from sim_worker.errors import DemonstrationError, InvalidArgument, ServiceRejected
from sim_worker.sim.scene import Scene
from sim_worker.trial.assets import needs_calibration
from sim_worker.trial.calibration_body import calibration_from_body
from sim_worker.trial.demonstration import (
    DEMO_TOLERANCE_M,
    Demonstration,
    aspects_figure,
    build_demonstration,
    build_robot,
    model_robot,
    post_demonstration,
    save_aspect_images,
)
from sim_worker.vision.observation import Observation

pytestmark = pytest.mark.sim

ASPECT_NAMES = ("tool-in-view", "hand-beside-tool", "pregrasp")
VIEW_NAMES = ("tool-from-left", "tool-from-right", "tool-from-above", "tool-zoomed")
LOOKS = ("look-left", "look-right", "look-down", "look-zoom", "look-ahead")


def test_the_model_has_the_paper_names_and_demonstrated_parameters(demo: Demonstration) -> None:
    reference = planner.screwdriver_model()
    model = demo.model
    # The paper's chain, then the head views of the parked aspect (information gathering).
    assert model.aspects[:3] == reference.aspects
    assert [a.name for a in model.aspects[3:]] == list(VIEW_NAMES)
    chain = [e for e in model.edges if e.action not in LOOKS]
    assert tuple(chain) == reference.edges
    arm = [a for a in model.actions if a.name not in LOOKS]
    assert [a.name for a in arm] == [a.name for a in reference.actions]
    assert {a.controller for a in model.actions if a.name in LOOKS} == {"head_viewpoint"}
    for mine, theirs in zip(arm, reference.actions, strict=True):
        assert (mine.kind, mine.controller, mine.motor_resources) == (
            theirs.kind,
            theirs.controller,
            theirs.motor_resources,
        )
    # Slide 2 is the demonstrated straight move: 7 cm to the robot's left.
    slide2 = model.action("slide-to-pregrasp").parameters
    np.testing.assert_allclose(
        [slide2["dx_m"], slide2["dy_m"], slide2["dz_m"]], [0, 0.07, 0], atol=1e-3
    )
    # Slide 1 is relative to the cloud centre, which lies below and behind the handle.
    slide1 = model.action("slide-to-beside").parameters
    assert slide1["dy_m"] == pytest.approx(-0.07, abs=0.01)
    assert slide1["dz_m"] > 0.0


def test_slide_parameters_are_inferred_from_the_previous_aspect(demo: Demonstration) -> None:
    a1, a2, a3 = (demo.aspect(n) for n in ASPECT_NAMES)
    assert a1.cloud_centre_m is not None
    p1 = demo.model.action("slide-to-beside").parameters
    p2 = demo.model.action("slide-to-pregrasp").parameters
    np.testing.assert_allclose([p1["dx_m"], p1["dy_m"], p1["dz_m"]], a2.hand_m - a1.cloud_centre_m)
    np.testing.assert_allclose([p2["dx_m"], p2["dy_m"], p2["dz_m"]], a3.hand_m - a2.hand_m)


def test_the_planner_certifies_the_demonstrated_model(demo: Demonstration) -> None:
    result = planner.plan(demo.model, "pregrasp", "funnel-slide-funnel", start="tool-in-view")
    assert result.guaranteed
    assert [s.action for s in result.steps] == [
        "slide-to-beside",
        "servo",
        "slide-to-pregrasp",
        "servo",
    ]


def test_the_demonstrated_poses_are_the_intended_ones(demo: Demonstration) -> None:
    truth = {a.name: a.observation.hand_pose_truth_m for a in demo.aspects}
    beside, pregrasp = truth["hand-beside-tool"], truth["pregrasp"]
    assert beside is not None and pregrasp is not None
    np.testing.assert_allclose(beside, [0.0, -0.07, 0.0], atol=1e-3)
    np.testing.assert_allclose(pregrasp, [0.0, 0.0, 0.0], atol=1e-3)
    for a in demo.aspects:
        assert a.observation.joint_positions is not None
        assert len(a.observation.keypoints) > 100


def test_the_model_body_follows_the_contract(demo: Demonstration) -> None:
    body = planner.model_to_body(demo.model, "demo")
    assert set(body) == {"name", "description", "robot", "aspects", "actions", "edges"}
    assert body["robot"] == {"name": "torso", "actions": ["slide", "funnel"]}
    assert [a["name"] for a in body["aspects"]] == list(ASPECT_NAMES + VIEW_NAMES)
    assert body["actions"][0]["kind"] == "slide"
    assert set(body["actions"][0]["parameters"]) == {"dx_m", "dy_m", "dz_m"}
    assert body["edges"][0] == {
        "source": "tool-in-view",
        "target": "hand-beside-tool",
        "action": "slide-to-beside",
        "error_bound_m": 0.015,
        "successes": 0,
        "failures": 0,
    }


def test_aspect_images_are_saved(demo: Demonstration, tmp_path: Path) -> None:
    paths = save_aspect_images(demo, tmp_path / "aspects")
    assert sorted(p.name for p in paths) == sorted(
        [f"{n}.png" for n in ASPECT_NAMES + VIEW_NAMES] + ["aspects.png"]
    )
    figure = aspects_figure(demo)
    assert figure.shape == (240, 3 * 320 + 8, 3)


@pytest.fixture(scope="module")
def realistic(contact_world: Scene) -> tuple[Scene, Demonstration]:
    """The demonstration under the realistic profile, in its (contact) world, build seed 0;
    the scene is left as the demonstration left it (the module's tests read it)."""
    contact_world.truth_guarded = False
    contact_world.reset()
    return contact_world, build_demonstration(contact_world, profile=REALISTIC)


def test_the_demonstration_builds_in_the_realistic_world(
    realistic: tuple[Scene, Demonstration],
) -> None:
    # An arm under gravity misses each reach by its tracking error (about 1 mm at the hand);
    # the demonstrator corrects it, so the demonstrated poses are the intended ones there too.
    scene, demo = realistic
    with scene.evaluation():
        assert scene.robot_contact_force_n() == 0.0
        assert not scene.tool_out_of_stand()
    assert demo.noise_profile == REALISTIC and demo.seed == 0
    beside = demo.aspect("hand-beside-tool").observation.hand_pose_truth_m
    pregrasp = demo.aspect("pregrasp").observation.hand_pose_truth_m
    assert beside is not None and pregrasp is not None
    np.testing.assert_allclose(beside, [0.0, -0.07, 0.0], atol=DEMO_TOLERANCE_M)
    np.testing.assert_allclose(pregrasp, [0.0, 0.0, 0.0], atol=DEMO_TOLERANCE_M)
    result = planner.plan(demo.model, "pregrasp", "funnel-slide-funnel", start="tool-in-view")
    assert result.guaranteed
    assert sorted(demo.calibrations) == ["hand-beside-tool", "pregrasp"]
    for c in demo.calibrations.values():
        assert 0 < c.static.sum() < c.static.size and 0.0 < c.epsilon.residual_px < 10.0


def test_the_realistic_model_holds_what_the_robot_sensed(
    realistic: tuple[Scene, Demonstration],
) -> None:
    scene, demo = realistic
    offsets = np.asarray(build_robot(scene, REALISTIC, 0).errors.joint_encoder_offsets_rad)
    assert np.all(offsets != 0.0)
    for a in demo.aspects:
        joints = a.observation.joint_positions
        assert joints is not None
        # The stored joints are the encoders: the true joints plus the build's offsets.
        np.testing.assert_allclose(joints - a.joints_truth_rad, offsets, rtol=0, atol=1e-12)
        # The hand is the forward kinematics of the encoders, not the true site.
        assert np.linalg.norm(a.hand_m - a.hand_truth_m) > 1e-4
        # Noisy depth: missing pixels at the discontinuities, which the ideal sensor never has.
        assert np.count_nonzero(a.observation.depth_m == 0.0) > 100
    p2 = demo.model.action("slide-to-pregrasp").parameters
    hands = [demo.aspect(n).hand_m for n in ("hand-beside-tool", "pregrasp")]
    np.testing.assert_array_equal([p2["dx_m"], p2["dy_m"], p2["dz_m"]], hands[1] - hands[0])


def test_the_ideal_model_is_the_scene_seen_without_error(demo: Demonstration) -> None:
    assert demo.noise_profile.is_ideal()
    for a in demo.aspects:
        assert a.observation.joint_positions is not None
        np.testing.assert_array_equal(a.observation.joint_positions, a.joints_truth_rad)
        np.testing.assert_array_equal(a.hand_m, a.hand_truth_m)
        assert np.count_nonzero(a.observation.depth_m == 0.0) == 0


def test_realistic_calibrations_are_measured_through_the_noisy_robot(
    realistic: tuple[Scene, Demonstration], demo: Demonstration
) -> None:
    # Every ε is measured on the robot's own frames, so the sensor noise is inside it.
    _, noisy = realistic
    for aspect, ideal in demo.calibrations.items():
        assert noisy.calibrations[aspect].epsilon.residual_px > ideal.epsilon.residual_px


def test_a_build_is_reproducible_from_its_seed(realistic: tuple[Scene, Demonstration]) -> None:
    # The build's errors and frame noise come from its seed alone: the same seed builds the same
    # model, another seed draws other errors and measures another calibration.
    scene, demo = realistic
    again = build_demonstration(scene, profile=REALISTIC, seed=0)
    other = build_demonstration(scene, profile=REALISTIC, seed=1)
    assert sorted(again.calibrations) == sorted(
        a.name for a in demo.model.aspects if needs_calibration(a)
    )
    assert again.model == demo.model and other.model != demo.model
    for a, b in zip(again.aspects, demo.aspects, strict=True):
        assert a.observation.to_body() == b.observation.to_body()
    for aspect, c in demo.calibrations.items():
        np.testing.assert_array_equal(again.calibrations[aspect].jacobian, c.jacobian)
        np.testing.assert_array_equal(again.calibrations[aspect].static, c.static)
        assert again.calibrations[aspect].epsilon == c.epsilon
        assert other.calibrations[aspect].epsilon != c.epsilon


def test_a_scene_of_another_world_than_the_profiles_is_refused(sim_scene: Scene) -> None:
    with pytest.raises(InvalidArgument) as exc:
        build_demonstration(sim_scene, profile=REALISTIC)
    assert exc.value.field == "scene.world" and "'contact'" in str(exc.value)


class FakeClient:
    """Records calls; fails the n-th put_observation or put_calibration call when asked."""

    def __init__(self, fail_on_put: int | None = None) -> None:
        self.fail_on_put = fail_on_put
        self.calls: list[tuple[str, Any]] = []

    def put_calibration(self, model_id: int, aspect: str, body: dict[str, Any]) -> dict[str, Any]:
        self.calls.append(("calibration", aspect))
        calibration_from_body(body)  # what the worker must be able to parse back
        if self.fail_on_put is not None and len(self.calls) - 1 == self.fail_on_put:
            raise ServiceRejected(
                "PUT", f"/models/{model_id}/aspects/{aspect}/calibration", 404, "no such route"
            )
        return {}

    def create_model(self, body: dict[str, Any]) -> SimpleNamespace:
        self.calls.append(("create", ModelIn.model_validate(body).name))
        self.robot = body["robot"]
        return SimpleNamespace(id=7)

    def put_observation(self, model_id: int, aspect: str, body: ObservationIn) -> dict[str, Any]:
        self.calls.append(("put", aspect))
        Observation.from_body(body)  # what the service must be able to parse
        if self.fail_on_put is not None and len(self.calls) - 1 == self.fail_on_put:
            raise ServiceRejected(
                "PUT", f"/models/{model_id}/aspects/{aspect}/observation", 413, "too big"
            )
        return {}

    def delete_model(self, model_id: int) -> None:
        self.calls.append(("delete", model_id))


def test_posting_creates_the_model_then_each_observation_then_each_calibration(
    demo: Demonstration,
) -> None:
    client = FakeClient()
    assert post_demonstration(client, demo) == 7
    assert client.calls == (
        [("create", "screwdriver")]
        + [("put", n) for n in ASPECT_NAMES + VIEW_NAMES]
        + [("calibration", "hand-beside-tool"), ("calibration", "pregrasp")]
    )


def test_the_model_is_posted_with_the_robot_it_was_built_for(demo: Demonstration) -> None:
    client = FakeClient()
    post_demonstration(client, demo)
    assert client.robot == {"name": "torso", "actions": ["slide", "funnel"]}
    pusher = planner.Robot("pusher", (planner.ActionKind.SLIDE, planner.ActionKind.FUNNEL))
    client = FakeClient()
    post_demonstration(
        client, dataclasses.replace(demo, model=dataclasses.replace(demo.model, robot=pusher))
    )
    assert client.robot == {"name": "pusher", "actions": ["slide", "funnel"]}


def test_model_robot_follows_the_spec_funnels_only_where_the_servo_runs() -> None:
    from sim_worker.robots import load_robot

    assert model_robot() == planner.TORSO
    assert model_robot(load_robot("torso")) == planner.TORSO
    fetch = model_robot(load_robot("fetch"))
    assert fetch.name == "fetch"
    # its servo runs (decision 0049) and it has a gripper (grasp, lift, inspect, place)
    assert [str(k) for k in fetch.actions] == [
        "slide", "funnel", "grasp", "lift", "inspect", "place",
    ]  # fmt: skip


def test_a_failure_half_way_deletes_the_model(demo: Demonstration) -> None:
    client = FakeClient(fail_on_put=2)
    with pytest.raises(
        DemonstrationError, match="posting model 7 failed, so it was deleted"
    ) as exc:
        post_demonstration(client, demo)
    assert isinstance(exc.value.__cause__, ServiceRejected) and "413" in str(exc.value)
    assert client.calls[-1] == ("delete", 7)
    assert ("put", "pregrasp") not in client.calls


def test_a_calibration_the_service_refuses_deletes_the_model(demo: Demonstration) -> None:
    client = FakeClient(fail_on_put=len(ASPECT_NAMES + VIEW_NAMES) + 1)
    with pytest.raises(DemonstrationError, match="calibration -> 404"):
        post_demonstration(client, demo)
    assert client.calls[-2:] == [("calibration", "hand-beside-tool"), ("delete", 7)]


def test_demo_build_with_the_service_down_prints_one_line_and_exits_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code = cli.main(
        ["demo-build", "--service", "http://127.0.0.1:9", "--retry-s", "0", "--out", str(tmp_path)]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "not reachable" in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())


def test_an_unknown_flag_exits_non_zero(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["demo-build", "--service", "http://x", "--frobnicate"])
    assert exc.value.code != 0
    assert "unrecognized arguments: --frobnicate" in capsys.readouterr().err
