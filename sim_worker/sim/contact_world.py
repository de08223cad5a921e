"""The contact world: the tool-stand scene with collisions, a free tool and an arm under gravity.

Built from the same MJCF as the ideal world, edited with mujoco.MjSpec at load, so the ideal
world's file stays the one source of the geometry. The object itself arrives already free, with
its collision parts (sim_worker/sim/object_mjcf.py). The edits:
- the robot's arm and hand collide with the tool, the stand, the table and the floor (never with
  themselves or the torso); the tool collides with the stand, the table and the floor;
- the floor collides as an unbounded plane at the drawn floor's top (the drawn box ends 3 m out:
  a tool that rolled off its edge would fall for the rest of the trial), with rolling friction;
- an object on the stand rests its hidden peg in a socket of the stand's post, sized from the
  peg (collision-only geoms in group 3, which the renderer does not draw);
- the arm loses its gravity compensation and gets finite position gains and torque limits, so
  its actuators hold it against gravity with a tracking error.
World frame as in the scene: X forward, Y left, Z up, metres.
"""

from __future__ import annotations

import mujoco

from sim_worker.errors import SceneError
from sim_worker.sim.robot_body import RobotDescription

STAND_BODY = "tool_stand"

# Collision bits: robot geoms touch world geoms (table, floor, stand, tool); tool geoms also
# touch world geoms. Robot-robot and world-world pairs never collide.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 2
WORLD_CONTYPE, WORLD_CONAFFINITY = 2, 1
TOOL_CONTYPE, TOOL_CONAFFINITY = 2, 3
HIDDEN_GROUP = 3  # mjvOption draws groups 0-2 by default

FLOOR_GEOM = "floor"  # drawn only; its collision is FLOOR_PLANE_GEOM
FLOOR_PLANE_GEOM = "floor_plane"
ENV_COLLISION_GEOMS = ("table_top",)
STAND_COLLISION_GEOMS = ("stand_base",)  # the post's collision is the socket's boxes

# The socket: this much clearance per side around the object's peg.
SOCKET_CLEARANCE_M = 0.0005
POST_HALF_WIDTH_M = 0.026
POST_BOTTOM_Z_M = 0.02  # top of the stand's base, stand frame
POST_TOP_Z_M = 0.10  # stand frame

# Materials (an object's come from its spec): rubber-padded fingers, a plastic stand, a wooden
# table. MuJoCo takes the larger friction of the two geoms in contact.
FRICTION_ROBOT = 0.8
FRICTION_STAND = 0.3
FRICTION_TABLE = 0.5

# Stiff, critically damped contacts: time constant 2 timesteps (the stable minimum at 2 ms)
# and impedance near 1, so resting penetrations stay far below a millimetre.
CONTACT_SOLREF = (0.004, 1.0)
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
CONTACT_CONDIM = 3
TOOL_CONDIM = 4  # torsional friction too, so a tool lying on the table does not spin freely
TORSIONAL_FRICTION_M = 0.005
ROLLING_FRICTION_M = 0.0001
# The floor adds rolling friction (MuJoCo uses the larger condim of the two geoms): a round
# handle knocked off the table comes to rest on it instead of rolling on at a constant speed.
# Nowhere else: on the tool, it holds a pushed tool tilted in its socket (it creeps back upright
# while the camera watches); on the table, it changes how a toppled tin comes to rest.
FLOOR_CONDIM = 6


# The forearm's six-axis load cell (Robonaut 2 has one in each forearm): a MuJoCo force sensor
# at the wrist body's origin, which reads the force the forearm exerts on the wrist and
# everything beyond it (the hand and its fingers), in the wrist's frame. The robot names its
# wrist body (RobotDescription.wrist_body).
WRIST_LOAD_CELL_SITE = "wrist_load_cell"
WRIST_FORCE_SENSOR = "wrist_force"


def _geom(spec: mujoco.MjSpec, name: str) -> mujoco.MjsGeom:
    geom = spec.geom(name)
    if geom is None:
        raise SceneError(f"the scene has no geom {name!r} the contact world needs")
    return geom


def _collide(
    geom: mujoco.MjsGeom,
    contype: int,
    conaffinity: int,
    friction: float,
    condim: int = CONTACT_CONDIM,
) -> None:
    geom.contype = contype
    geom.conaffinity = conaffinity
    geom.friction = [friction, TORSIONAL_FRICTION_M, ROLLING_FRICTION_M]
    geom.condim = condim
    geom.solref = list(CONTACT_SOLREF)
    geom.solimp = list(CONTACT_SOLIMP)


def _collision_floor(spec: mujoco.MjSpec) -> None:
    """Draw the floor box but collide with an unbounded plane at its top face."""
    floor = _geom(spec, FLOOR_GEOM)
    floor.contype = floor.conaffinity = 0
    plane = spec.worldbody.add_geom(
        name=FLOOR_PLANE_GEOM,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        pos=[floor.pos[0], floor.pos[1], floor.pos[2] + floor.size[2]],
        size=[0.0, 0.0, 1.0],
        group=HIDDEN_GROUP,
        rgba=[0.0, 0.0, 0.0, 0.0],
    )
    _collide(plane, WORLD_CONTYPE, WORLD_CONAFFINITY, FRICTION_TABLE, FLOOR_CONDIM)


def _hidden_box(
    body: mujoco.MjsBody,
    name: str,
    pos: tuple[float, float, float],
    half: tuple[float, float, float],
    contype: int,
    conaffinity: int,
    friction: float,
) -> mujoco.MjsGeom:
    geom = body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=list(pos),
        size=list(half),
        group=HIDDEN_GROUP,
        rgba=[0.0, 0.0, 0.0, 0.0],
    )
    _collide(geom, contype, conaffinity, friction)
    return geom


def _add_socket(stand: mujoco.MjsBody, hole_x_m: float, hole_y_m: float, depth_m: float) -> None:
    """Replace the solid post's collision by a post with a hole_x_m x hole_y_m (half-widths)
    socket depth_m deep in its top."""
    if not (0.0 < hole_x_m < POST_HALF_WIDTH_M and 0.0 < hole_y_m < POST_HALF_WIDTH_M):
        raise SceneError(
            f"the object's peg needs a socket of half-widths {hole_x_m:.4f} x {hole_y_m:.4f} m; "
            f"the stand's post is {POST_HALF_WIDTH_M} m"
        )
    if not 0.0 < depth_m < POST_TOP_Z_M - POST_BOTTOM_Z_M:
        raise SceneError(
            f"the object's peg reaches {depth_m:.4f} m into the post; it must reach in, "
            f"less than {POST_TOP_Z_M - POST_BOTTOM_Z_M:.3f} m"
        )
    floor_z = POST_TOP_Z_M - depth_m
    w = POST_HALF_WIDTH_M
    args = (WORLD_CONTYPE, WORLD_CONAFFINITY, FRICTION_STAND)
    _hidden_box(
        stand,
        "socket_floor",
        (0.0, 0.0, (POST_BOTTOM_Z_M + floor_z) / 2),
        (w, w, (floor_z - POST_BOTTOM_Z_M) / 2),
        *args,
    )
    wall_z, wall_half_z = (floor_z + POST_TOP_Z_M) / 2, depth_m / 2
    side_x, thick_x = (hole_x_m + w) / 2, (w - hole_x_m) / 2
    side_y, thick_y = (hole_y_m + w) / 2, (w - hole_y_m) / 2
    for sign, tag in ((1.0, "pos"), (-1.0, "neg")):
        _hidden_box(
            stand, f"socket_x_{tag}", (sign * side_x, 0.0, wall_z), (thick_x, w, wall_half_z), *args
        )
        _hidden_box(
            stand,
            f"socket_y_{tag}",
            (0.0, sign * side_y, wall_z),
            (hole_x_m, thick_y, wall_half_z),
            *args,
        )


def peg_socket_m(
    peg_half_m: tuple[float, float, float], peg_z_m: float
) -> tuple[float, float, float]:
    """The socket (hole half-width x, y; depth) of a box peg with half-sizes peg_half_m centred
    peg_z_m above the post's top (object frame)."""
    return (
        peg_half_m[0] + SOCKET_CLEARANCE_M,
        peg_half_m[1] + SOCKET_CLEARANCE_M,
        peg_half_m[2] - peg_z_m,
    )


def _physical_arm(spec: mujoco.MjSpec, robot: RobotDescription) -> None:
    for name in robot.arm_bodies:
        body = spec.body(name)
        if body is None:
            raise SceneError(f"the scene has no arm body {name!r}")
        body.gravcomp = 0.0
    for name, servo in zip(robot.arm_actuators, robot.servos, strict=True):
        actuator = spec.actuator(name)
        if actuator is None:
            raise SceneError(f"the scene has no actuator {name!r}")
        actuator.set_to_position(kp=servo.kp, kv=servo.kv)
        actuator.inheritrange = 1.0  # ctrlrange = the joint's range, as in the ideal world
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-servo.max_torque_nm, servo.max_torque_nm]


def _wrist_load_cell(spec: mujoco.MjSpec, wrist_body: str) -> None:
    wrist = spec.body(wrist_body)
    if wrist is None:
        raise SceneError(f"the scene has no arm body {wrist_body!r}")
    wrist.add_site(name=WRIST_LOAD_CELL_SITE, pos=[0.0, 0.0, 0.0], group=HIDDEN_GROUP)
    spec.add_sensor(
        name=WRIST_FORCE_SENSOR,
        type=mujoco.mjtSensor.mjSENS_FORCE,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=WRIST_LOAD_CELL_SITE,
    )


def contact_spec(
    spec: mujoco.MjSpec, socket_m: tuple[float, float, float] | None, robot: RobotDescription
) -> mujoco.MjSpec:
    """Edit the scene spec in place into the contact world; returns it. socket_m: the socket
    (see peg_socket_m) of the object on the stand, None when it rests on the table (the scene
    then has no stand geoms). robot: whose arm collides and holds itself against gravity."""
    for name in robot.collision_geoms:
        _collide(_geom(spec, name), ROBOT_CONTYPE, ROBOT_CONAFFINITY, FRICTION_ROBOT)
    for name in ENV_COLLISION_GEOMS:
        _collide(_geom(spec, name), WORLD_CONTYPE, WORLD_CONAFFINITY, FRICTION_TABLE)
    _collision_floor(spec)
    if socket_m is not None:
        for name in STAND_COLLISION_GEOMS:
            _collide(_geom(spec, name), WORLD_CONTYPE, WORLD_CONAFFINITY, FRICTION_STAND)
        stand = spec.body(STAND_BODY)
        if stand is None:
            raise SceneError(f"the scene has no body {STAND_BODY!r}")
        _add_socket(stand, *socket_m)
    _physical_arm(spec, robot)
    _wrist_load_cell(spec, robot.wrist_body)
    return spec
