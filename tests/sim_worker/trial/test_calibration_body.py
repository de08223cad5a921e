"""Calibrations are measured when the model is built and stored with the aspect: the body
conversion is exact and names the field of a malformed body; `demo-build` posts them; a worker
loading a model fetches them without touching the scene, and a funnel into an aspect stored
without one fails with the reason that says how to fix it."""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from planner import model_to_body
from sim_worker.cli import main as cli
from sim_worker.errors import InvalidArgument
from sim_worker.remote.client import ServiceClient
from sim_worker.servo import Calibration
from sim_worker.sim.scene import Scene
from sim_worker.trial.assets import MissingCalibration, assets_from_observations
from sim_worker.trial.calibration_body import calibration_from_body, calibration_to_body
from sim_worker.trial.demonstration import Demonstration, post_demonstration
from sim_worker.trial.execute import TrialExecutor
from tests.conftest import LiveServer

pytestmark = pytest.mark.sim

FUNNEL_ASPECTS = ("hand-beside-tool", "pregrasp")
NO_CALIBRATION = (
    "aspect hand-beside-tool has no calibration: rebuild the model with atg-worker demo-build"
)


def _same(a: Calibration, b: Calibration) -> None:
    np.testing.assert_array_equal(a.jacobian, b.jacobian)
    np.testing.assert_array_equal(a.static, b.static)
    assert a.epsilon == b.epsilon


def test_the_demonstration_calibrates_every_funnel_aspect(demo: Demonstration) -> None:
    assert sorted(demo.calibrations) == sorted(FUNNEL_ASPECTS)
    assets = demo.assets()
    for aspect in FUNNEL_ASPECTS:
        c = demo.calibrations[aspect]
        assert c.jacobian.shape == (4 * assets.targets[aspect].size, 7)
        assert 0 < c.static.sum() < c.static.size  # the background is static, the hand is not
        assert 0.0 < c.epsilon.residual_px < 10.0 and c.epsilon.potential > 0.0


def test_the_body_round_trip_is_exact_through_json(demo: Demonstration) -> None:
    for aspect in FUNNEL_ASPECTS:
        c = demo.calibrations[aspect]
        body = json.loads(json.dumps(calibration_to_body(c)))
        assert set(body) == {
            "jacobian",
            "static_keypoints",
            "epsilon_residual_px",
            "epsilon_potential",
        }
        assert body["jacobian"]["rows"] == c.jacobian.shape[0] and body["jacobian"]["cols"] == 7
        assert body["static_keypoints"] == np.flatnonzero(c.static).tolist()
        _same(calibration_from_body(body), c)


def _break(body: dict[str, Any], path: tuple[str, ...], value: Any) -> dict[str, Any]:
    broken = copy.deepcopy(body)
    node = broken
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return broken


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("epsilon_potential",), KeyError, "calibration.epsilon_potential"),
        (("epsilon_residual_px",), -1.0, "calibration.epsilon_residual_px"),
        (("epsilon_residual_px",), "2", "calibration.epsilon_residual_px"),
        (("jacobian", "cols"), 6, "calibration.jacobian.cols"),
        (("jacobian", "rows"), 2001, "calibration.jacobian.rows"),
        (("jacobian", "rows"), 1996, "calibration.jacobian.values"),
        (("jacobian", "values"), [[1.0] * 7], "calibration.jacobian.values"),
        (("jacobian", "values"), "nope", "calibration.jacobian.values"),
        (("static_keypoints",), [0, 500], "calibration.static_keypoints"),
        (("static_keypoints",), [True], "calibration.static_keypoints"),
        (("static_keypoints",), 3, "calibration.static_keypoints"),
    ],
)
def test_a_malformed_body_names_its_field(
    demo: Demonstration, path: tuple[str, ...], value: Any, field: str
) -> None:
    body = calibration_to_body(demo.calibrations["pregrasp"])
    with pytest.raises(InvalidArgument) as exc:
        calibration_from_body(_break(body, path, value))
    assert exc.value.field == field
    assert str(exc.value).startswith(field + ":")


def test_a_calibration_that_does_not_fit_the_aspects_target_is_refused(
    demo: Demonstration,
) -> None:
    c = demo.calibrations["pregrasp"]
    wrong = Calibration(c.epsilon, c.jacobian[:-4], c.static[:-1])
    observations = {a.name: a.observation for a in demo.aspects}
    with pytest.raises(InvalidArgument, match=r"calibration of pregrasp: jacobian.rows"):
        assets_from_observations(demo.model, observations, calibrations={"pregrasp": wrong})


def test_a_funnel_into_an_aspect_without_calibration_raises_the_contract_reason(
    demo: Demonstration,
) -> None:
    assets = dataclasses.replace(demo, calibrations={}).assets()
    with pytest.raises(MissingCalibration) as exc:
        assets.require_calibration("hand-beside-tool")
    assert str(exc.value) == NO_CALIBRATION


# -- against a real service -----------------------------------------------------------------


def test_a_calibration_round_trips_through_the_service(
    live_server: LiveServer, demo: Demonstration
) -> None:
    with ServiceClient(live_server.url) as client:
        model_id = client.create_model(model_to_body(demo.model, "calibration test")).id
        for a in demo.aspects:
            client.put_observation(model_id, a.name, a.observation.to_body())
        assert client.get_calibration(model_id, "pregrasp") is None
        sent = calibration_to_body(demo.calibrations["pregrasp"])
        stored = client.put_calibration(model_id, "pregrasp", sent)
        assert stored.aspect == "pregrasp" and stored.updated_at is not None
        got = client.get_calibration(model_id, "pregrasp")
        assert got is not None
        _same(calibration_from_body(got), demo.calibrations["pregrasp"])
        flags = {a.name: a.has_calibration for a in client.get_model(model_id).aspects}
        # Only pregrasp's calibration was put (the head views are aspects too, never calibrated).
        assert flags == {a.name: a.name == "pregrasp" for a in demo.aspects}
        assert len(flags) == len(demo.model.aspects) and flags["pregrasp"]
        # A new observation was not measured against this calibration: the service drops it.
        pregrasp = demo.aspect("pregrasp").observation.to_body()
        client.put_observation(model_id, "pregrasp", pregrasp)
        assert client.get_calibration(model_id, "pregrasp") is None


def test_demo_build_posts_the_calibrations_it_measured(
    live_server: LiveServer,
    demo: Demonstration,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["demo-build", "--service", live_server.url, "--out", str(tmp_path)]
    code = cli.main([*argv, "--noise-profile", "ideal"])
    out = capsys.readouterr().out
    assert code == 0, out
    model_id = int(out.strip().splitlines()[-1])
    with ServiceClient(live_server.url) as client:
        assert client.get_calibration(model_id, "tool-in-view") is None
        for aspect in FUNNEL_ASPECTS:
            body = client.get_calibration(model_id, aspect)
            assert body is not None, aspect
            # The same demonstration in the same world measures the same calibration.
            _same(calibration_from_body(body), demo.calibrations[aspect])
            obs = client.get_observation(model_id, aspect)
            assert obs.model_dump(mode="json") == demo.aspect(aspect).observation.to_body()


def test_demo_build_by_default_builds_and_calibrates_in_the_realistic_world(
    live_server: LiveServer,
    demo: Demonstration,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = cli.main(["demo-build", "--service", live_server.url, "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0, out
    model_id = int(out.strip().splitlines()[-1])
    with ServiceClient(live_server.url) as client:
        for aspect in FUNNEL_ASPECTS:
            body = client.get_calibration(model_id, aspect)
            assert body is not None, aspect
            noisy = calibration_from_body(body)
            # Measured on the robot's noisy frames: a larger ε than the noise-free one.
            assert noisy.epsilon.residual_px > demo.calibrations[aspect].epsilon.residual_px
            joints = client.get_observation(model_id, aspect).joint_positions
            ideal = demo.aspect(aspect).observation.joint_positions
            assert ideal is not None and not np.allclose(joints, ideal, rtol=0, atol=1e-4)


def test_demo_build_refuses_an_unknown_noise_profile(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["demo-build", "--service", "http://x", "--noise-profile", "noisy"])
    assert exc.value.code != 0
    assert "--noise-profile: invalid choice: 'noisy'" in capsys.readouterr().err


def _loaded_without_touching_the_scene(
    client: ServiceClient, scene: Scene, model_id: int
) -> TrialExecutor:
    """An executor that has loaded the model, and a check that loading moved nothing."""
    scene.reset(object_offset_m=(0.01, -0.02))
    before = (scene.data.qpos.copy(), scene.data.qvel.copy(), scene.data.time)
    calls: list[str] = []
    spied = {name: getattr(scene, name) for name in ("reset", "move_joints", "set_joint_positions")}
    for name, method in spied.items():

        def spy(*args: Any, _name: str = name, _method: Any = method, **kw: Any) -> Any:
            calls.append(_name)
            return _method(*args, **kw)

        setattr(scene, name, spy)
    executor = TrialExecutor(client, scene=scene)
    try:
        executor._load(model_id)
    finally:
        for name in spied:
            delattr(scene, name)
    assert calls == []
    np.testing.assert_array_equal(scene.data.qpos, before[0])
    np.testing.assert_array_equal(scene.data.qvel, before[1])
    assert scene.data.time == before[2]
    return executor


def test_a_worker_loads_the_stored_calibrations_without_resetting_the_world(
    live_server: LiveServer, sim_scene: Scene, demo: Demonstration
) -> None:
    with ServiceClient(live_server.url) as client:
        model_id = post_demonstration(client, demo)
        executor = _loaded_without_touching_the_scene(client, sim_scene, model_id)
        assets = executor._assets[model_id]
        assert sorted(assets.epsilons) == sorted(FUNNEL_ASPECTS)
        for aspect in FUNNEL_ASPECTS:
            c = demo.calibrations[aspect]
            np.testing.assert_array_equal(assets.aspect_jacobians[aspect], c.jacobian)
            np.testing.assert_array_equal(assets.static[aspect], c.static)
            assert assets.epsilons[aspect] == c.epsilon


def test_a_model_stored_without_calibration_gives_a_failed_trial_with_the_reason(
    live_server: LiveServer, sim_scene: Scene, demo: Demonstration
) -> None:
    with ServiceClient(live_server.url) as client:
        model_id = post_demonstration(client, dataclasses.replace(demo, calibrations={}))
        executor = _loaded_without_touching_the_scene(client, sim_scene, model_id)
        client.create_trial(
            {
                "model_id": model_id,
                "start": "tool-in-view",
                "goal": "pregrasp",
                "structure": "funnel-slide-funnel",
                "seed": 3,
            }
        )
        claimed = client.claim("w", lease_s=60)
        assert claimed is not None
        result = executor.run(claimed.trial.model_dump(mode="json"))
    assert result.outcome == "failed"
    assert result.reason == NO_CALIBRATION
