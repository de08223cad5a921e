"""The object library in the scene: every object loads, renders and builds its model; the
spec-built screwdriver is the old one; bad specs are refused by demo-build before anything
reaches the service (a real atg-service on loopback)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import mujoco
import numpy as np
import pytest
import yaml

from planner import model_to_body, screwdriver_model
from planner.noise_profile import IDEAL, PROFILES
from planner.objects import (
    SpecError,
    library_names,
    load_demonstration,
    load_object,
    object_from_wire,
)
from planner.objects.spec import HandPose
from sim_worker.cli import main as cli
from sim_worker.remote.local import LocalStack
from sim_worker.sim.robot import world_for
from sim_worker.sim.scene import Scene
from sim_worker.trial.demonstration import (
    DEMO_TOLERANCE_M,
    Demonstration,
    build_demonstration,
    check_reachable,
)
from sim_worker.vision.observation import Observation

pytestmark = pytest.mark.sim

LIBRARY = Path(__file__).resolve().parents[3] / "planner" / "objects" / "library"

# Recorded from the Python-defined screwdriver at commit 934a413 (before object specs): the
# slides' demonstrated σ̃, build seed 0.
RECORDED_SLIDES = {
    "ideal": (
        {"dx_m": 0.014630995280097037, "dy_m": -0.07010528255877943, "dz_m": 0.08463777441677423},
        {"dx_m": 9.62329567766318e-06, "dy_m": 0.06999388481649726, "dz_m": 4.5483705265469965e-06},
    ),
    "realistic": (
        {"dx_m": 0.013769660481009471, "dy_m": -0.06736538493990012, "dz_m": 0.08611092713406099},
        {
            "dx_m": 0.0001135970483017168,
            "dy_m": 0.06994881890376806,
            "dz_m": -9.587264858035294e-05,
        },
    ),
}
# What each aspect observed, as plain numbers (observation_content), recorded at commit ba5abb2
# from observations whose tool-in-view bodies still had 934a413's sha256 (the other two differ
# from it only in the joint readings' last bits).
RECORDED_OBSERVATIONS = Path(__file__).with_name("recorded") / "screwdriver_observations.json"


def observation_content(observation: Observation) -> dict[str, Any]:
    """An observation's content: sizes, intrinsics, descriptor kind, keypoint positions (N, 2)
    px, per-channel mean rgb levels, mean depth m, joints (7,) rad, hand truth (3,) m."""
    return {
        "width": observation.width,
        "height": observation.height,
        "intrinsics": observation.intrinsics.as_dict(),
        "descriptor_kind": observation.keypoints.kind,
        "keypoints_xy_px": observation.keypoints.xy_px.astype(float).tolist(),
        "rgb_mean": observation.rgb.reshape(-1, 3).mean(axis=0).tolist(),
        "depth_mean_m": float(observation.depth_m.astype(np.float64).mean()),
        "joint_positions_rad": np.asarray(observation.joint_positions).tolist(),
        "hand_pose_truth_m": np.asarray(observation.hand_pose_truth_m).tolist(),
    }


def assert_same_content(got: dict[str, Any], recorded: dict[str, Any], aspect: str) -> None:
    exact = ("width", "height", "intrinsics", "descriptor_kind")
    assert {k: got[k] for k in exact} == {k: recorded[k] for k in exact}, aspect
    xy, recorded_xy = np.asarray(got["keypoints_xy_px"]), np.asarray(recorded["keypoints_xy_px"])
    assert xy.shape == recorded_xy.shape, aspect
    # ORB on the same pixels finds the same keypoints; 0.05 px leaves room for float32 rounding
    # in its image pyramid on other SIMD kernels, far below the 1-px grid a moved view shifts.
    nearest = np.linalg.norm(recorded_xy[:, None, :] - xy[None, :, :], axis=2).min(axis=1)
    assert nearest.max() <= 0.05, aspect
    # Mean levels and depth of a rendered view: a moved arm or tool changes them by far more.
    np.testing.assert_allclose(got["rgb_mean"], recorded["rgb_mean"], atol=0.05, err_msg=aspect)
    assert got["depth_mean_m"] == pytest.approx(recorded["depth_mean_m"], abs=1e-6), aspect
    # Joint readings come out of IK, whose BLAS calls round differently per CPU (1e-15 rad
    # here); 1e-9 rad moves the hand by under a nanometre.
    np.testing.assert_allclose(
        got["joint_positions_rad"], recorded["joint_positions_rad"], rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(
        got["hand_pose_truth_m"], recorded["hand_pose_truth_m"], rtol=0, atol=1e-9
    )


@pytest.mark.recorded
@pytest.mark.parametrize("profile_name", sorted(RECORDED_SLIDES))
def test_the_spec_built_screwdriver_gives_the_recorded_model_and_observations(
    profile_name: str,
) -> None:
    profile = PROFILES[profile_name]
    with Scene(world=world_for(profile), object_spec=load_object("screwdriver")) as scene:
        demo = build_demonstration(scene, profile=profile, seed=0, calibrate=False)
    expected = model_to_body(screwdriver_model())
    # The head views come after the demonstrated chain: without them the body is the recorded one.
    spec = load_demonstration("screwdriver")
    views = {v.name for v in spec.views}
    looks = {v.action for v in spec.views} | {spec.home_view_action}
    body = model_to_body(demo.model)
    body["aspects"] = [a for a in body["aspects"] if a["name"] not in views]
    body["actions"] = [a for a in body["actions"] if a["name"] not in looks]
    body["edges"] = [e for e in body["edges"] if e["action"] not in looks]
    slides = [body["actions"][0].pop("parameters"), body["actions"][1].pop("parameters")]
    for action in expected["actions"][:2]:
        del action["parameters"]
    assert body == expected
    # The slides are differences of IK-reached hand positions: OpenBLAS kernels differ by CPU
    # in the last bits (4e-16 m seen); 1e-12 m is 1e4 ulps of a 7 cm slide, far below physics.
    for got, recorded in zip(slides, RECORDED_SLIDES[profile_name], strict=True):
        assert got.keys() == recorded.keys()
        assert got == {k: pytest.approx(v, rel=0, abs=1e-12) for k, v in recorded.items()}
    observations = json.loads(RECORDED_OBSERVATIONS.read_text())[profile_name]
    assert {a.name for a in demo.aspects} == set(observations) | views
    for aspect in demo.aspects:
        if aspect.name not in views:
            content = observation_content(aspect.observation)
            assert_same_content(content, observations[aspect.name], aspect.name)


@pytest.fixture(scope="module", params=library_names())
def built(request: pytest.FixtureRequest) -> Iterator[tuple[Scene, Demonstration]]:
    """One small ideal scene and uncalibrated demonstration per library object."""
    with Scene(160, 120, world="ideal", object_spec=load_object(request.param)) as scene:
        yield scene, build_demonstration(scene, profile=IDEAL, calibrate=False)


def test_each_library_object_renders_and_builds_its_model(
    built: tuple[Scene, Demonstration],
) -> None:
    scene, demo = built
    obj = scene.object_spec
    spec = load_demonstration(obj.name)
    assert demo.model.name == obj.name
    views = [v.name for v in spec.views] + [m.name for m in spec.manual]
    assert [a.name for a in demo.model.aspects] == [a.name for a in spec.aspects] + views
    n_chain = len(spec.edges)
    assert [e.action for e in demo.model.edges][:n_chain] == [e.action for e in spec.edges]
    assert [a.name for a in demo.aspects] == [a.name for a in spec.aspects] + views
    # Each head view still sees the object (it carries keypoints) and parks the arm.
    for aspect in demo.aspects[len(spec.aspects) :]:
        assert len(aspect.observation.keypoints) > 10, aspect.name
    chain = demo.aspects[: len(spec.aspects)]
    assert demo.object_spec == obj
    # The object is what the camera sees at the first aspect, and it carries keypoints.
    scene.reset()
    visible = set(np.unique(scene.render_segmentation()).tolist())
    assert scene.body_id(obj.name) in visible
    assert len(demo.aspects[0].observation.keypoints) > 10
    # Every later aspect's hand is where its spec puts it, relative to the grasp site.
    grasp = scene.tool_handle_position_m()
    for aspect, aspect_spec in zip(chain[1:], spec.aspects[1:], strict=True):
        assert isinstance(aspect_spec.hand, HandPose)
        goal = grasp + np.asarray(aspect_spec.hand.position_m)
        assert np.linalg.norm(aspect.hand_truth_m - goal) <= DEMO_TOLERANCE_M
    # The slides' σ̃ are the demonstrated offsets: the last is the final straight move.
    last = demo.model.action(spec.edges[-1].action).parameters
    move = chain[-1].hand_m - chain[-2].hand_m
    np.testing.assert_allclose([last["dx_m"], last["dy_m"], last["dz_m"]], move)


@pytest.mark.parametrize("name", library_names())
def test_each_library_object_rests_in_the_contact_world(name: str) -> None:
    obj = load_object(name)
    with Scene(64, 48, world="contact", object_spec=obj) as scene:
        tool = scene.body_id(name)
        assert scene.model.body_mass[tool] == pytest.approx(obj.mass_kg, rel=0.02)
        for _ in range(250):  # 0.5 s
            mujoco.mj_step(scene.model, scene.data)
        assert scene.tool_displacement_cm() < 0.01
        assert not scene.tool_out_of_stand()


def test_a_table_object_has_no_stand_and_a_stand_object_its_socket() -> None:
    with Scene(64, 48, world="contact", object_spec=load_object("tin-red")) as tin:
        assert mujoco.mj_name2id(tin.model, mujoco.mjtObj.mjOBJ_GEOM, "stand_base") < 0
        assert mujoco.mj_name2id(tin.model, mujoco.mjtObj.mjOBJ_GEOM, "socket_floor") < 0
    with Scene(64, 48, world="contact", object_spec=load_object("awl")) as awl:
        assert mujoco.mj_name2id(awl.model, mujoco.mjtObj.mjOBJ_GEOM, "socket_floor") >= 0


def test_an_extra_object_is_placed_on_the_table() -> None:
    tin = load_object("tin-blue")
    with Scene(160, 120, extra_objects=[(tin, (0.6, 0.15, 0.0))]) as scene:
        extra = scene.body_id("tin-blue")
        np.testing.assert_allclose(scene.data.xpos[extra], [0.6, 0.15, 0.70])
        assert extra in set(np.unique(scene.render_segmentation()).tolist())


def test_the_object_travels_with_the_model_body(built: tuple[Scene, Demonstration]) -> None:
    scene, demo = built
    posted: list[dict] = []

    class Recorder:  # the ServiceClient's two calls, answering as it does (a ModelOut's id)
        def create_model(self, body: dict) -> SimpleNamespace:
            posted.append(body)
            return SimpleNamespace(id=1)

        def put_observation(self, *args: object) -> dict:
            return {}

    from sim_worker.trial.demonstration import post_demonstration

    post_demonstration(Recorder(), demo)
    assert object_from_wire(json.loads(json.dumps(posted[0]["object"]))) == scene.object_spec


def test_an_unreachable_pose_is_a_spec_error_before_the_arm_moves(sim_scene: Scene) -> None:
    raw = yaml.safe_load((LIBRARY / "screwdriver" / "demo.yaml").read_text())
    raw["aspects"][2]["hand"]["position_m"] = [0.6, 0.0, 0.0]
    spec = load_demonstration(LIBRARY / "screwdriver")
    bad = spec.model_validate(raw)
    sim_scene.reset()
    before = sim_scene.joint_positions()
    with pytest.raises(SpecError) as info:
        check_reachable(sim_scene, bad, source="my-demo.yaml")
    assert info.value.file == "my-demo.yaml"
    assert info.value.field == "aspects.2.hand.position_m" and "IK residual" in str(info.value)
    np.testing.assert_array_equal(sim_scene.joint_positions(), before)


def _bad_object(tmp_path: Path, edit: str) -> Path:
    folder = tmp_path / edit
    folder.mkdir()
    raw = yaml.safe_load((LIBRARY / "screwdriver" / "object.yaml").read_text())
    if edit == "unknown-key":
        raw["parts"][1]["colour"] = "red"
    elif edit == "missing-mesh":
        raw["parts"][0] = {"name": "shaft", "type": "mesh", "mesh": "gone.stl", "collides": False}
    elif edit == "zero-size":
        raw["parts"][1]["size_m"] = [0.0]
    elif edit == "negative-size":
        raw["parts"][3]["size_m"] = [0.0045, -0.0045, 0.025]
    elif edit == "non-numeric":
        raw["friction"] = "grippy"
    (folder / "object.yaml").write_text(yaml.safe_dump(raw), encoding="utf-8")
    (folder / "demo.yaml").write_text((LIBRARY / "screwdriver" / "demo.yaml").read_text())
    return folder / "object.yaml"


BAD_OBJECTS = {
    "unknown-key": "parts.1.colour",
    "missing-mesh": "parts.0.mesh",
    "zero-size": "parts.1.size_m.0",
    "negative-size": "parts.3.size_m.1",
    "non-numeric": "friction",
}


def test_demo_build_refuses_every_bad_spec_and_posts_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    unreachable = tmp_path / "far-demo.yaml"
    raw = yaml.safe_load((LIBRARY / "screwdriver" / "demo.yaml").read_text())
    raw["aspects"][1]["hand"]["position_m"] = [0.0, -0.9, 0.0]
    unreachable.write_text(yaml.safe_dump(raw), encoding="utf-8")
    cases = [(str(_bad_object(tmp_path, edit)), field) for edit, field in BAD_OBJECTS.items()]
    with LocalStack(tmp_path / "stack") as stack:
        client = stack.start_service()
        common = ["demo-build", "--service", stack.url, "--noise-profile", "ideal"]
        for path, field in cases:
            code = cli.main([*common, "--object", path, "--out", str(tmp_path / "out")])
            err = capsys.readouterr().err
            assert code == 2, err
            assert f"{path}: {field}:" in err and err.count("\n") == 1, err
        code = cli.main([*common, "--demo", str(unreachable), "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert code == 2
        assert str(unreachable) in err and "aspects.1.hand.position_m" in err, err
        assert client.request("GET", "/models").json()["items"] == []
        client.close()
    assert not (tmp_path / "out").exists()


def test_the_worker_takes_the_scene_object_from_the_trial_the_model_or_its_name() -> None:
    from planner.objects import object_to_wire
    from sim_worker.trial.execute import TrialExecutor
    from sim_worker.trial.spec import TrialSpec

    executor = TrialExecutor(client=None)  # type: ignore[arg-type]  # object_for reads no service
    plain = TrialSpec.from_trial(
        {"start": "a", "goal": "b", "structure": "funnel-slide-funnel", "plan": {"steps": []},
         "servo_mode": "probe-gn", "max_iterations": 10}
    )  # fmt: skip
    swapped = TrialSpec.from_trial(
        {"start": "a", "goal": "b", "structure": "funnel-slide-funnel", "plan": {"steps": []},
         "servo_mode": "probe-gn", "max_iterations": 10, "scene_object": "tin-blue"}
    )  # fmt: skip
    awl = load_object("awl")

    def model(name: str, obj: dict | None = None) -> Any:
        """The model's name and object as the client's ModelOut carries them."""
        return SimpleNamespace(name=name, object=obj)

    assert executor.object_for(1, model("x", object_to_wire(awl)), plain) == awl
    assert executor.object_for(2, model("tin-red"), plain).name == "tin-red"
    assert executor.object_for(3, model("my-old-model"), plain).name == "screwdriver"
    assert executor.object_for(1, model("x"), swapped).name == "tin-blue"
    bad = model("x", {**object_to_wire(awl), "mass_kg": -1})
    with pytest.raises(SpecError, match=r"model 4: object: mass_kg"):
        executor.object_for(4, bad, plain)
