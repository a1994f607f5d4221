"""The MuJoCo world of a scenario: the robot on its table, objects, obstacles, a human hand.

Built with ``mujoco.MjSpec`` on top of the robot's own MJCF (:meth:`Robot.mjcf`), so the
kinematics are exactly those of the robot description:

* the robot's bodies get gravity compensation (``gravcomp = 1``) and its position servos
  are replaced by torque motors driven by :class:`~safetouch.sim.robot.MujocoRobot`;
* a table whose edge holds the trunk, as in the paper (the base sits on it);
* obstacles (spheres, capsules) and the object to reach (a small sphere that does not
  collide), all fixed;
* a two-finger gripper on the robot's tool (:func:`drive_gripper` closes it on the object
  once the hand has reached it; the fingers only show the grasp: they collide with
  nothing and weigh 5 g each, so the arm's dynamics and the collision checks are those of
  the robot description);
* a person's hand: a mocap "wrist" the script moves, and a hand body hanging on three
  spring-damper slides (the scenario's ``stiffness``, ``damping``, ``mass``), so no
  rigid mocap ever pushes the robot: a pressing hand is pushed along its slide by a force
  motor, so the press force is what the script asks for (quasi-statically) and the
  contact is real MuJoCo contact; a moving or pinching hand gives way on its springs.

Collision bits: robot geoms contype 1 / conaffinity 2 (no self-collision), world
objects and the human contype 2 / conaffinity 1 (they touch the robot, not each other).

:func:`add_scenery` dresses a world for pictures (head light, sky, key and fill lights,
a floor — whatever it lacks); :func:`build_world` applies it, and the report's renderer
applies it to any recorded MJCF (a bare robot, an older recording).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from safetouch.errors import ScenarioError
from safetouch.model.robot import Robot
from safetouch.sim.scenario import HumanSpec, ObstacleSpec, Scenario

HUMAN_RADIUS = 0.03  # m, a fingertip-sized sphere at the end of the hand
HUMAN_TRAVEL = 0.12  # m, slide range of the hand on its springs, each way
EFFORT = 150.0  # N·m, torque limit of the arm's motors
OBJECT_RADIUS = 0.02  # m, the object to reach (a sphere at the scenario's target)
GRASP_DISTANCE = 0.01  # m, the gripper closes once the tool is this near the object
FINGER_RADIUS = 0.007  # m, a finger: a capsule along the hand's approach direction
FINGER_OPEN = 0.05  # m, finger axis to tool point, open
FINGER_TRAVEL = FINGER_OPEN - OBJECT_RADIUS - FINGER_RADIUS  # m, open → on the object


@dataclass(frozen=True, eq=False)
class World:
    """A compiled world and the ids the simulation needs.

    Attributes:
        model: the MuJoCo model.
        xml: its MJCF text (for rendering again).
        robot_qpos: (n,) qpos addresses of the robot joints.
        robot_dof: (n,) dof addresses of the robot joints.
        robot_act: (n,) actuator ids of the robot's torque motors.
        robot_geoms: geom ids of the robot.
        cuff_geoms: geom id → cuff name.
        obstacle_geoms: geom id of each obstacle, scenario order.
        human_mocap: mocap index of the human wrist, or -1.
        human_act: actuator id of the human's push motor, or -1.
        human_geom: geom id of the human hand, or -1.
        human_push_qpos: qpos address of the hand's push slide, or -1.
        human_push_dof: dof address of the hand's push slide, or -1.
        target_site: site id of the object to reach, or -1.
        tool_site: site id of the robot's tool frame.
        gripper_act: actuator ids of the gripper's two fingers (ctrl: closing travel, m).
        gripper_qpos: qpos addresses of the fingers' slides (0 open, ``FINGER_TRAVEL``
            closed on the object).
        partners: names of what the robot may touch: ``human`` (the hand), each
            obstacle, ``table``, ``floor``.
        geom_partner: (ngeom,) index into ``partners`` of each geom (-1: a robot geom
            or nothing the robot can touch).
        base_geoms: geom ids of the robot's base (bolted to the table: its contact with
            the table is not a collision).
    """

    model: mujoco.MjModel
    xml: str
    robot_qpos: np.ndarray
    robot_dof: np.ndarray
    robot_act: np.ndarray
    robot_geoms: np.ndarray
    cuff_geoms: dict[int, str]
    obstacle_geoms: tuple[int, ...]
    human_mocap: int
    human_act: int
    human_geom: int
    human_push_qpos: int
    human_push_dof: int
    target_site: int
    tool_site: int = -1
    gripper_act: tuple[int, ...] = ()
    gripper_qpos: tuple[int, ...] = ()
    partners: tuple[str, ...] = ()
    geom_partner: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    base_geoms: frozenset[int] = frozenset()


def _add_obstacle(world: mujoco.MjsBody, ob: ObstacleSpec) -> None:
    g = world.add_geom()
    g.name = ob.name
    g.contype, g.conaffinity = 2, 1
    g.rgba = [0.2, 0.45, 0.85, 1.0] if ob.known else [0.85, 0.25, 0.25, 1.0]
    a, b = np.asarray(ob.a, float), np.asarray(ob.b, float)
    if ob.kind == "sphere":
        g.type = mujoco.mjtGeom.mjGEOM_SPHERE
        g.size = [ob.radius, 0, 0]
        g.pos = a
    else:
        g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        g.fromto = np.concatenate([a, b])
        g.size = [ob.radius, 0, 0]


def _texture(
    spec: mujoco.MjSpec,
    name: str,
    kind: mujoco.mjtTexture,
    builtin: mujoco.mjtBuiltin,
    rgb1: tuple[float, float, float],
    rgb2: tuple[float, float, float],
    size: int,
    **extra: Any,
) -> None:
    """Add a square builtin texture (two colours, ``size`` px a side; ``extra`` as
    ``MjSpec.add_texture`` takes it)."""
    spec.add_texture(
        name=name,
        type=kind,
        builtin=builtin,
        rgb1=list(rgb1),
        rgb2=list(rgb2),
        width=size,
        height=size,
        **extra,
    )


def add_scenery(spec: mujoco.MjSpec, floor_z: float | None = None) -> None:
    """Dress ``spec`` for pictures with what it lacks; nothing here collides.

    Shadow map 2048 px and 4× offscreen multisampling; a head light (dimmer when the world
    has lights of its own); a sky gradient unless it has a skybox; a key and a fill light
    (directional, the key casting shadows) unless it has lights; and, when ``floor_z`` (m)
    is given and it has no plane, a checkered floor at that height.
    """
    spec.visual.quality.shadowsize = 2048
    spec.visual.quality.offsamples = 4
    lit = len(spec.lights) > 0
    head = spec.visual.headlight
    # Enough ambient light that shadows stay readable; less when the world has lights.
    head.ambient = [0.3] * 3 if lit else [0.35] * 3
    head.diffuse = [0.25] * 3 if lit else [0.45] * 3
    head.specular = [0.05] * 3
    if not any(t.type == mujoco.mjtTexture.mjTEXTURE_SKYBOX for t in spec.textures):
        sky, gradient = mujoco.mjtTexture.mjTEXTURE_SKYBOX, mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
        _texture(spec, "_st_sky", sky, gradient, (0.92, 0.94, 0.97), (0.62, 0.68, 0.76), 256)
    world = spec.worldbody
    if not lit:
        directional = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        key = world.add_light(name="_st_key", pos=[1.5, -1.0, 3.0], dir=[-0.45, 0.3, -1.0])
        key.type, key.castshadow = directional, True
        key.diffuse, key.specular = [0.55] * 3, [0.15] * 3
        fill = world.add_light(name="_st_fill", pos=[-1.5, 1.5, 2.5], dir=[0.4, -0.4, -1.0])
        fill.type, fill.castshadow = directional, False
        fill.diffuse, fill.specular = [0.22, 0.22, 0.24], [0.0] * 3
    has_plane = any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in spec.geoms)
    if floor_z is not None and not has_plane:
        _texture(
            spec,
            "_st_grid",
            mujoco.mjtTexture.mjTEXTURE_2D,
            mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
            (0.86, 0.86, 0.84),
            (0.76, 0.77, 0.76),
            512,
            mark=mujoco.mjtMark.mjMARK_EDGE,
            markrgb=[0.6, 0.6, 0.6],
        )
        material = spec.add_material(name="_st_floor", texrepeat=[8, 8])
        material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "_st_grid"
        world.add_geom(
            name="_st_floor",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[3, 3, 0.05],
            pos=[0, 0, floor_z],
            material="_st_floor",
            contype=0,
            conaffinity=0,
            group=0,
        )


def _add_gripper(spec: mujoco.MjSpec, tool: str) -> None:
    """Two fingers on slides either side of the tool point, on a palm bar behind it,
    closing across the hand's approach direction (the tool site's offset from its body,
    i.e. from the last joint). Each finger has a position servo (critically damped, ~0.2 s)
    whose ctrl is its travel toward the tool point (m); nothing of it collides."""
    site = spec.site(tool)
    hand = site.parent
    p = np.asarray(site.pos, float)
    ahead = p / np.linalg.norm(p) if np.linalg.norm(p) > 1e-9 else np.array([0.0, 0.0, 1.0])
    side = np.cross(ahead, [0.0, 0.0, 1.0])
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([1, 0, 0])
    grey = [0.25, 0.25, 0.28, 1.0]
    palm = hand.add_body(name="gripper_palm", pos=p - 0.03 * ahead)
    palm.gravcomp = 1.0
    reach = FINGER_OPEN + FINGER_RADIUS
    palm.add_geom(
        name="gripper_palm", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.009, 0, 0],
        fromto=np.concatenate([-reach * side, reach * side]), mass=0.005, rgba=grey,
        contype=0, conaffinity=0,
    )  # fmt: skip
    for name, sign in (("left", 1.0), ("right", -1.0)):
        finger = hand.add_body(name=f"gripper_{name}", pos=p + sign * FINGER_OPEN * side)
        finger.gravcomp = 1.0
        finger.add_joint(
            name=f"gripper_{name}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=-sign * side,
            range=[0.0, FINGER_TRAVEL], limited=1,
        )  # fmt: skip
        finger.add_geom(
            name=f"gripper_{name}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[FINGER_RADIUS, 0, 0], fromto=np.concatenate([-0.03 * ahead, 0.03 * ahead]),
            mass=0.005, rgba=grey, contype=0, conaffinity=0,
        )  # fmt: skip
        servo = spec.add_actuator(name=f"gripper_{name}", target=f"gripper_{name}")
        servo.trntype = mujoco.mjtTrn.mjTRN_JOINT
        servo.set_to_position(kp=20.0, kv=0.6)
        servo.ctrlrange, servo.ctrllimited = [0.0, FINGER_TRAVEL], 1


def drive_gripper(world: World, data: mujoco.MjData, target: np.ndarray | None) -> None:
    """Close the gripper on the object once the tool is within ``GRASP_DISTANCE`` of
    ``target`` (m, base frame; None: no object given yet); once closed it stays closed."""
    act = world.gripper_act
    if not act or target is None:
        return
    ctrl = data.ctrl
    if not ctrl[act[0]] > 0.0:  # still open: close once near (closed: no distance to take)
        gap = data.site_xpos[world.tool_site] - target
        if not math.sqrt(gap.dot(gap)) <= GRASP_DISTANCE:  # np.linalg.norm's arithmetic
            return
    for a in act:  # (two scalar stores: cheaper than a fancy-indexed one)
        ctrl[a] = FINGER_TRAVEL


def _slide(
    body: mujoco.MjsBody, name: str, axis: list[float], lo: float, k: float, d: float
) -> None:
    j = body.add_joint()
    j.name = name
    j.type = mujoco.mjtJoint.mjJNT_SLIDE
    j.axis = axis
    j.range = [lo, HUMAN_TRAVEL]
    j.limited = 1
    j.stiffness = [k, 0.0, 0.0]
    j.damping = [d, 0.0, 0.0]


def _add_person(spec: mujoco.MjSpec, world: mujoco.MjsBody, h: HumanSpec) -> None:
    """A person's hand: a mocap wrist (the script moves it) and the hand body hanging on
    three slides — two across the push, one along it (the wrist's z axis) — each a spring
    of ``h.stiffness`` N/m and a damper of ``h.arm_damping`` N·s/m, like an arm giving way.
    A pressing hand's push slide has no joint spring: a force motor pushes with the
    scripted force, and :class:`~safetouch.sim.human.HumanScript` adds the arm's spring
    once the hand is pushed back behind its rest position (q < 0). The hand's mass
    ``h.mass`` kg is split 60/40 between fingertip and forearm."""
    wrist = world.add_body()
    wrist.name = "human_wrist"
    wrist.mocap = True
    wrist.pos = [0.0, -1.0, 1.0]
    hand = wrist.add_body()
    hand.name = "human_hand"
    hand.gravcomp = 1.0
    k, d = h.stiffness, h.arm_damping
    _slide(hand, "human_side_x", [1, 0, 0], -HUMAN_TRAVEL, k, d)
    _slide(hand, "human_side_y", [0, 1, 0], -HUMAN_TRAVEL, k, d)
    _slide(hand, "human_push", [0, 0, 1], -HUMAN_TRAVEL, 0.0 if h.scripted_press else k, d)
    arm = hand.add_geom()
    arm.name = "human_forearm"
    arm.type = mujoco.mjtGeom.mjGEOM_CAPSULE
    arm.fromto = [0, 0, -0.25, 0, 0, -0.05]
    arm.size = [0.025, 0, 0]
    arm.rgba = [0.93, 0.78, 0.66, 1]
    arm.contype = arm.conaffinity = 0
    arm.mass = 0.4 * h.mass
    tip = hand.add_geom()
    tip.name = "human_tip"
    tip.type = mujoco.mjtGeom.mjGEOM_SPHERE
    tip.size = [HUMAN_RADIUS, 0, 0]
    tip.mass = 0.6 * h.mass
    tip.rgba = [0.93, 0.78, 0.66, 1]
    tip.contype, tip.conaffinity = 2, 1
    tip.solref = [0.01, 1.0]
    push = spec.add_actuator()
    push.name = "human_push"
    push.target = "human_push"
    push.trntype = mujoco.mjtTrn.mjTRN_JOINT
    push.gainprm[0] = 1.0
    push.ctrllimited = 0


def build_world(robot: Robot, scenario: Scenario) -> World:
    """Compose and compile the world of ``scenario`` around ``robot``.

    Raises:
        ScenarioError: MuJoCo rejects the model (the message names the element).
    """
    spec = mujoco.MjSpec.from_string(robot.mjcf())
    spec.option.timestep = scenario.physics_dt
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    for b in spec.bodies:
        if b.name in robot.link_names:
            b.gravcomp = 1.0
    for act in list(spec.actuators):
        spec.delete(act)
    for j in robot.description.joints:
        a = spec.add_actuator()
        a.name = f"motor_{j.name}"
        a.target = j.name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        a.biastype = mujoco.mjtBias.mjBIAS_NONE
        a.gainprm[0] = 1.0
        a.ctrlrange = [-EFFORT, EFFORT]
        a.ctrllimited = 1
    world = spec.worldbody
    # Light, floor and the table whose edge holds the trunk (paper fig. 1).
    light = world.add_light()
    light.pos, light.dir = [0.3, -0.6, 2.5], [0.0, 0.3, -1.0]
    light.diffuse = [0.8, 0.8, 0.8]
    floor = world.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [3, 3, 0.05]
    floor.pos = [0, 0, -scenario.table_height]
    floor.rgba = [0.85, 0.85, 0.82, 1]
    floor.contype, floor.conaffinity = 2, 1
    table = world.add_geom()
    table.name = "table"
    table.type = mujoco.mjtGeom.mjGEOM_BOX
    half_h = scenario.table_height / 2 - 0.01
    table.size = [0.6, 0.45, half_h]
    table.pos = [0.0, 0.45, -0.13 - half_h]
    table.rgba = [0.55, 0.42, 0.3, 1]
    table.contype, table.conaffinity = 2, 1
    for ob in scenario.obstacles:
        _add_obstacle(world, ob)
    if scenario.target is not None:
        s = world.add_site()
        s.name = "object"
        s.type = mujoco.mjtGeom.mjGEOM_SPHERE
        s.size = [OBJECT_RADIUS, 0, 0]
        s.pos = list(scenario.target)
        s.rgba = [0.1, 0.7, 0.2, 1]
    _add_gripper(spec, robot.description.tool_name)
    if scenario.human is not None:
        _add_person(spec, world, scenario.human)
    for k in list(spec.keys):
        spec.delete(k)
    add_scenery(spec)
    try:
        model = spec.compile()
    except ValueError as e:  # pragma: no cover - a scenario error surfaces here
        raise ScenarioError(scenario.source, "", f"MuJoCo rejects the world: {e}") from e
    xml = spec.to_xml()
    jid = [model.joint(j.name).id for j in robot.description.joints]
    robot_bodies = {model.body(name).id for name in robot.link_names}
    robot_bodies.add(model.body(robot.description.base.name).id)
    robot_geoms = np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] in robot_bodies])
    cuffs = {model.geom(f"cuff_{c.name}").id: c.name for c in robot.description.cuffs}
    human = scenario.human is not None
    partners = ("human", *(ob.name for ob in scenario.obstacles), "table", "floor")
    geom_partner = np.full(model.ngeom, -1, int)
    for g in range(model.ngeom):
        name = model.geom(g).name
        if human and model.geom_bodyid[g] == model.body("human_hand").id:
            geom_partner[g] = 0
        elif name in partners:
            geom_partner[g] = partners.index(name)
    base = model.body(robot.description.base.name).id
    push = model.joint("human_push") if human else None
    return World(
        model=model,
        xml=xml,
        robot_qpos=np.array([model.jnt_qposadr[j] for j in jid]),
        robot_dof=np.array([model.jnt_dofadr[j] for j in jid]),
        robot_act=np.array(
            [model.actuator(f"motor_{j.name}").id for j in robot.description.joints]
        ),
        robot_geoms=robot_geoms,
        cuff_geoms=cuffs,
        obstacle_geoms=tuple(model.geom(ob.name).id for ob in scenario.obstacles),
        human_mocap=int(model.body("human_wrist").mocapid[0]) if human else -1,
        human_act=model.actuator("human_push").id if human else -1,
        human_geom=model.geom("human_tip").id if human else -1,
        human_push_qpos=int(push.qposadr[0]) if push is not None else -1,
        human_push_dof=int(push.dofadr[0]) if push is not None else -1,
        target_site=model.site("object").id if scenario.target is not None else -1,
        tool_site=model.site(robot.description.tool_name).id,
        gripper_act=tuple(model.actuator(f"gripper_{n}").id for n in ("left", "right")),
        gripper_qpos=tuple(int(model.joint(f"gripper_{n}").qposadr[0]) for n in ("left", "right")),
        partners=partners,
        geom_partner=geom_partner,
        base_geoms=frozenset(int(g) for g in robot_geoms if model.geom_bodyid[g] == base),
    )
