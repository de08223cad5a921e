"""The contact world keeps a knocked-out tool in a physical world (the floor holds it wherever it
lands, and it stops rolling there), and a state no physical world can reach fails loudly,
naming the physics instability, instead of becoming a trial's figure."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from sim_worker.errors import PhysicsUnstable, SimError
from sim_worker.sim import stepping
from sim_worker.sim.scene import PARK_Q, Scene
from sim_worker.trial.demonstration import Demonstration

pytestmark = pytest.mark.sim

# The tool lying on its side: its axis (the body's z) turned onto the world's -y.
LYING_QUAT = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])


def _lay_tool(scene: Scene, xyz_m: tuple[float, float, float], velocity_m_s: float = 0.0) -> None:
    """The tool lying at xyz_m (away from its stand), pushed along +x; the arm parked."""
    scene.reset()
    d = scene.data
    assert scene._tool_qpos_index is not None
    d.qpos[scene._tool_qpos_index] = [*xyz_m, *LYING_QUAT]
    d.qvel[scene._tool_dof_index] = 0.0
    d.qvel[scene._tool_dof_index[0]] = velocity_m_s
    mujoco.mj_forward(scene.model, d)


def _run(scene: Scene, seconds: float) -> None:
    for _ in range(round(seconds / scene.model.opt.timestep)):
        mujoco.mj_step(scene.model, scene.data)


def _tool(scene: Scene) -> tuple[np.ndarray, float]:
    assert scene._tool_qpos_index is not None
    speed = float(np.linalg.norm(scene.data.qvel[scene._tool_dof_index[:3]]))
    return scene.data.qpos[scene._tool_qpos_index[:3]].copy(), speed


def test_a_tool_pushed_along_the_floor_comes_to_rest(contact_scene: Scene) -> None:
    # Beyond the table's far edge (x = 1.00 m), where a tool knocked out of its stand lands.
    _lay_tool(contact_scene, (1.30, -0.40, 0.03), velocity_m_s=0.1)
    _run(contact_scene, 0.3)  # it lands and turns its slide into a roll
    start_m, rolling_m_s = _tool(contact_scene)
    assert rolling_m_s > 0.02
    _run(contact_scene, 4.0)
    end_m, speed_m_s = _tool(contact_scene)
    # Before: sliding and torsional friction only, it rolled on at a constant 6-7 cm/s (in a
    # trial, off the floor's edge and 846 m down).
    assert speed_m_s < 0.005, speed_m_s
    assert 0.0 < end_m[2] < 0.05 and abs(end_m[0] - start_m[0]) < 0.15, end_m


def test_the_floor_holds_a_tool_beyond_the_drawn_floor(contact_scene: Scene) -> None:
    # The drawn floor box ends 3 m out; the collision floor does not.
    _lay_tool(contact_scene, (3.5, 0.0, 0.05))
    _run(contact_scene, 1.0)
    end_m, speed_m_s = _tool(contact_scene)
    assert 0.0 < end_m[2] < 0.05 and speed_m_s < 0.01, (end_m, speed_m_s)
    contact_scene.move_joints(PARK_Q)  # a physical state: no instability raised


def test_a_non_finite_state_fails_the_move_naming_the_physics_instability(
    contact_scene: Scene, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT here
    contact_scene.reset()
    assert contact_scene._tool_qpos_index is not None
    contact_scene.data.qvel[contact_scene._tool_dof_index[0]] = np.nan
    with pytest.raises(PhysicsUnstable, match="physics instability") as caught:
        contact_scene.move_joints(PARK_Q)
    # MuJoCo resets mjData on a non-finite velocity; its warning is what is left of it.
    assert "mjWARN_BADQVEL" in str(caught.value)
    # A SimError: the trial executor reports it as the trial's failure reason.
    assert isinstance(caught.value, SimError)
    contact_scene.reset()  # a reset starts clean
    contact_scene.move_joints(PARK_Q)


def test_an_absurd_tool_speed_fails_the_move(contact_scene: Scene) -> None:
    _lay_tool(contact_scene, (0.55, -0.40, 0.73))
    contact_scene.data.qvel[contact_scene._tool_dof_index[2]] = 40.0
    with pytest.raises(PhysicsUnstable, match=r"the tool moves at \d+\.\d m/s"):
        contact_scene.move_joints(PARK_Q)


def test_a_reset_that_throws_the_tool_is_left_to_the_trial_to_report(
    contact_scene: Scene, demo: Demonstration, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The stand moved 5 cm onto the hand parked at pregrasp: the reset's contacts throw the tool
    # (docs/decisions/0010-physics-instability-check.md). The trial reports such a start as
    # unreachable (start_setup.unphysical_start), so the reset does not judge the tool's speed.
    monkeypatch.setattr(stepping, "MAX_TOOL_SPEED_M_S", 0.5)
    q = demo.assets().observations["pregrasp"].joint_positions
    contact_scene.reset(object_offset_m=(0.04, -0.03), q_arm=q)
    with contact_scene.evaluation():
        assert contact_scene.tool_out_of_stand()
    _, speed_m_s = _tool(contact_scene)
    assert speed_m_s > 0.5
