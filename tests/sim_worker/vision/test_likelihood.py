"""Observation likelihoods rank the right screwdriver aspect first (real rendering, real ORB)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from sim_worker.errors import InvalidArgument
from sim_worker.sim.scene import Scene
from sim_worker.trial.demonstration import Demonstration
from sim_worker.vision import likelihood
from sim_worker.vision.observation import observe
from sim_worker.vision.target import ServoTarget, as_target
from tests.sim_worker.servo_scene import aspect_configs, hand_offset_q, make_ik, observe_target

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def scene() -> Iterator[Scene]:
    with Scene(physics=False) as s:
        yield s


@pytest.fixture(scope="module")
def aspects(scene: Scene) -> dict[str, ServoTarget]:
    ik = make_ik(scene)
    return {name: observe_target(scene, q) for name, q in aspect_configs(scene, ik).items()}


@pytest.mark.parametrize("name", ["tool-in-view", "hand-beside-tool", "pregrasp"])
@pytest.mark.parametrize(
    ("hand_offset_m", "object_offset_m"),
    [((0.0, 0.0), (0.0, 0.0)), ((0.003, -0.002), (0.0, 0.0)), ((0.0, 0.0), (0.005, 0.004))],
)
def test_likelihoods_rank_the_observed_aspect_first(
    scene: Scene,
    aspects: dict[str, ServoTarget],
    name: str,
    hand_offset_m: tuple[float, float],
    object_offset_m: tuple[float, float],
) -> None:
    ik = make_ik(scene)
    q = aspect_configs(scene, ik)[name]
    if name != "tool-in-view":
        q = hand_offset_q(scene, ik, q, *hand_offset_m)
    current = observe_target(scene, q, object_offset_m)
    values = likelihood.observation_likelihoods(current, aspects)
    assert set(values) == set(aspects)
    assert all(v > 0.0 for v in values.values())
    ranked = sorted(values, key=values.__getitem__, reverse=True)
    assert ranked[0] == name
    # The head views (tool-from-left, ...) see the same parked scene from a head turned a few
    # degrees, so only the chain's other aspects must be far behind.
    chain = [n for n in ("tool-in-view", "hand-beside-tool", "pregrasp") if n != name]
    assert all(values[name] > 5.0 * values[other] for other in chain), values  # a distinct winner


def test_scores_count_inliers_not_just_matches(
    scene: Scene, aspects: dict[str, ServoTarget]
) -> None:
    from sim_worker.vision.matching import Matcher

    matcher = Matcher("orb")
    beside = aspects["hand-beside-tool"]
    same = likelihood.aspect_score(beside, beside, matcher)
    other = likelihood.aspect_score(beside, aspects["pregrasp"], matcher)
    assert same.inliers == same.matches == beside.size
    assert same.score == pytest.approx(1.0)
    assert other.inliers < other.matches  # the hand's descriptors match, displaced


def test_no_aspects_is_refused(aspects: dict[str, ServoTarget]) -> None:
    with pytest.raises(InvalidArgument, match="aspects"):
        likelihood.observation_likelihoods(aspects["pregrasp"], {})
    with pytest.raises(InvalidArgument, match="sharpness"):
        likelihood.observation_likelihoods(aspects["pregrasp"], aspects, sharpness=0.0)
    assert np.isfinite(
        list(likelihood.observation_likelihoods(aspects["pregrasp"], aspects).values())
    ).all()


@pytest.mark.parametrize("name", ["tool-in-view", "hand-beside-tool", "pregrasp"])
def test_likelihoods_rank_each_demonstrated_aspect_first(
    sim_scene: Scene, demo: Demonstration, name: str
) -> None:
    targets = {a.name: as_target(a.observation) for a in demo.aspects}
    q = demo.aspect(name).observation.joint_positions
    assert q is not None
    sim_scene.reset(object_offset_m=(0.003, -0.002), q_arm=q)  # the object moved a little
    current = as_target(observe(sim_scene, with_truth=False))
    values = likelihood.observation_likelihoods(current, targets)
    ranked = sorted(values, key=values.__getitem__, reverse=True)
    assert ranked[0] == name
    # The head views (tool-from-left, ...) see the same parked scene from a head turned a few
    # degrees, so only the chain's other aspects must be far behind.
    chain = [n for n in ("tool-in-view", "hand-beside-tool", "pregrasp") if n != name]
    assert all(values[name] > 5.0 * values[other] for other in chain), values


@pytest.mark.parametrize("method", ["crosscheck", "ratio"])
def test_matcher_finds_shuffled_descriptors_once_each(method: str) -> None:
    from sim_worker.errors import UnknownChoice
    from sim_worker.vision.matching import Matcher

    rng = np.random.default_rng(11)
    target = rng.integers(0, 256, size=(200, 32), dtype=np.uint8)
    order = rng.permutation(200)
    current = target[order].copy()
    current[:, 0] ^= 1  # one flipped bit: still the nearest neighbour
    m = Matcher("orb", method=method).match(current, target)
    assert m.current_index.size == 200
    np.testing.assert_array_equal(order[m.current_index], m.target_index)
    assert len(set(m.target_index.tolist())) == m.target_index.size
    with pytest.raises(InvalidArgument, match="current_descriptors"):
        Matcher("orb", method=method).match(current.astype(np.float32), target)
    with pytest.raises(UnknownChoice, match="surf"):
        Matcher("surf")
