"""Fixtures for the sim_worker tests: one physics scene, one contact-world scene and one
demonstration per session.

MUJOCO_GL must be set before mujoco is imported anywhere; this conftest is imported first.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Iterator  # after MUJOCO_GL is set

import pytest

from sim_worker.sim.scene import Scene
from sim_worker.trial.demonstration import Demonstration, build_demonstration


@pytest.fixture(scope="session")
def sim_scene() -> Iterator[Scene]:
    """A 320x240 scene with physics (one renderer for the whole session). Tests reset it."""
    with Scene(width_px=320, height_px=240, physics=True) as scene:
        yield scene


@pytest.fixture(scope="session")
def demo(sim_scene: Scene) -> Demonstration:
    """The scripted demonstration with the tool at its nominal place."""
    return build_demonstration(sim_scene)


@pytest.fixture(scope="session")
def contact_world() -> Iterator[Scene]:
    """A 320x240 contact-world scene (collisions, a free tool) for the whole session."""
    with Scene(world="contact") as scene:
        yield scene


@pytest.fixture
def contact_scene(contact_world: Scene) -> Scene:
    """The session's contact-world scene as a fresh one is: reset (arm parked, tool at rest,
    head at rest) with the ground-truth guard off. A fresh scene's only other state (the tool's
    rest pose, the renderer) is the same for every scene of this world and size
    (test_contact_moves checks that a reset scene moves as a fresh one)."""
    contact_world.truth_guarded = False
    contact_world.reset()
    return contact_world
