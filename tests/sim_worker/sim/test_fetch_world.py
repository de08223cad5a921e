"""The Fetch's contact world: the vendored files unedited, atg's changes made at load."""

from __future__ import annotations

import hashlib
import re

import mujoco
import numpy as np
import pytest

from planner.objects import load_object
from sim_worker.robots.library import library_root
from sim_worker.sim.fetch_world import fetch_world_model, load_fetch

FETCH_DIR = library_root() / "fetch"

pytestmark = pytest.mark.sim


def test_every_vendored_file_matches_its_provenance_hash() -> None:
    provenance = (FETCH_DIR / "mjcf" / "PROVENANCE.md").read_text(encoding="utf-8")
    listed = dict(re.findall(r"`([0-9a-f]{64})`\s+\|\s+`([^`]+)`", provenance)[::1])
    hashes = {name: digest for digest, name in listed.items()}
    files = sorted(p for p in (FETCH_DIR / "mjcf").iterdir() if p.suffix != ".md")
    assert len(files) == 21  # robot.xml, shared.xml, block.png and 18 meshes
    for path in files:
        assert hashes[path.name] == hashlib.sha256(path.read_bytes()).hexdigest(), path.name


def test_the_world_has_the_fetch_edited_for_grasping() -> None:
    fetch = load_fetch()
    m = fetch_world_model(load_object("screwdriver"), fetch)
    names = {m.joint(i).name for i in range(m.njnt)}
    assert not names & {"robot0:slide0", "robot0:slide1", "robot0:slide2"}
    assert "shoulder_pitch" not in names  # the torso is gone
    assert m.neq == 0 and m.nmocap == 1  # no mocap weld; only the stand's carrier
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.impratio == 10.0
    for name in fetch.arm.arm_actuators:
        assert m.actuator(name).trnid[0] >= 0
    for joint in fetch.finger_joints:
        dof = m.jnt_dofadr[m.joint(joint).id]
        assert m.dof_damping[dof] == 20.0 and m.dof_armature[dof] == 1.0
    for actuator in fetch.finger_actuators:
        assert list(m.actuator(actuator).forcerange) == [-40.0, 40.0]
    assert all(m.body_gravcomp[m.body(b).id] == 1.0 for b in fetch.arm.arm_bodies)
    base = m.body("robot0:base_link").pos
    np.testing.assert_allclose(base, fetch.base_pos_m)


def test_a_torso_scene_is_not_changed_by_building_the_fetch() -> None:
    from sim_worker.sim.assembly import load_model
    from sim_worker.sim.worlds import World

    before = load_model(World.CONTACT)
    fetch_world_model(load_object("screwdriver"), load_fetch())
    after = load_model(World.CONTACT)
    assert before.nq == after.nq and np.array_equal(before.body_pos, after.body_pos)
