"""A scenario against its robot: the checks :func:`parse_scenario` runs after the fields.

Everything here needs the robot (its joints, limits, link capsules, cuffs and reach) or
the controller configuration, and runs before anything is simulated; every problem is a
:class:`~safetouch.errors.ScenarioError` naming the file, the field and what is wrong.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from safetouch.errors import ConfigError, SafetouchError, ScenarioError
from safetouch.fields import FieldReader, did_you_mean, kind_of
from safetouch.model.lie import FloatArray
from safetouch.sim.scenario import HumanSpec, Scenario, SkinSpec

if TYPE_CHECKING:
    from safetouch.model.robot import Robot


@functools.lru_cache(maxsize=8)
def _shipped_robot(name: str) -> Robot:
    from safetouch.model.robot import load_robot

    return load_robot(name)


def _robot(scenario: Scenario) -> Robot:
    from safetouch.model.robot import available_robots, load_robot

    name = scenario.robot
    try:
        if name in available_robots() and not Path(name).exists():
            return _shipped_robot(name)
        return load_robot(name)
    except SafetouchError as e:
        raise ScenarioError(scenario.source, "robot", str(e)) from e


def _controller_config(scenario: Scenario, robot: Robot) -> None:
    """The controller configuration with the scenario's overrides must be valid."""
    from safetouch.control.config import ControllerConfig, parse_config, to_dict

    r = FieldReader(scenario.source, ScenarioError)
    data = to_dict(ControllerConfig())
    for section, changes in scenario.config.items():
        data.setdefault(section, {}).update(changes)
    data["cycle"]["rate_hz"] = scenario.control_rate
    cuffs = [c.name for c in robot.description.cuffs]
    r.keys(data["regions"], cuffs, "config.regions", f"cuff of {robot.name}")
    try:
        cfg = parse_config(data, "config")
    except ConfigError as e:
        field_, _, problem = str(e).removeprefix("config: ").partition(": ")
        raise r.fail(f"config.{field_}", problem) from e
    # HapticController's own condition, checked here so that the file is named.
    worst = float(np.max(robot.velocity_limit / robot.acceleration_limit))
    if worst > cfg.safety.stop_time + 1e-9:
        raise r.fail(
            "config.safety.stop_time",
            f"{cfg.safety.stop_time:g} s is shorter than the {worst:.3g} s {robot.name} "
            "needs to stop from full speed",
        )


def check_timing(r: FieldReader, sc: Scenario) -> None:
    """The control period is a whole number of physics steps; the target and the press
    come before the end; a press starts after the hand's approach."""
    steps = 1.0 / sc.control_rate / sc.physics_dt
    if round(steps) < 1 or abs(steps - round(steps)) > 1e-6 * steps:
        raise r.fail(
            "control_rate",
            f"{sc.control_rate:g} Hz: the control period {1 / sc.control_rate:g} s is not a "
            f"whole number of physics steps (physics_dt {sc.physics_dt:g} s)",
        )
    if sc.target is not None and sc.target_time >= sc.duration:
        raise r.fail(
            "target_time",
            f"{sc.target_time:g} s is not before the end of the run ({sc.duration:g} s): the "
            "target would never be given",
        )
    h = sc.human
    if h is not None and h.press_start >= sc.duration:
        raise r.fail(
            "human.press_start",
            f"{h.press_start:g} s is not before the end of the run ({sc.duration:g} s)",
        )
    if h is not None and h.scripted_press and h.press_start < h.approach:
        raise r.fail(
            "human.press_start",
            f"{h.press_start:g} s is before the hand is in place (approach {h.approach:g} s)",
        )


def parse_skin(r: FieldReader, data: dict[str, Any]) -> SkinSpec:
    """The ``[skin]`` table: ``seed`` (an integer ≥ 0) and ``[[skin.faults]]`` (``t`` s,
    ``pad``, ``fault`` as :meth:`~safetouch.skin.pad_model.PadFault.parse` reads it)."""
    from safetouch.errors import SkinError
    from safetouch.skin.pad_model import PadFault

    t = r.table(data, "skin", "", "[skin]")
    r.keys(t, ("seed", "faults"), "skin")
    seed = t.get("seed")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or seed < 0):
        raise r.fail("skin.seed", f"expected an integer ≥ 0, got {seed!r} ({kind_of(seed)})")
    raw = t.get("faults", [])
    if not isinstance(raw, list) or not all(isinstance(f, dict) for f in raw):
        raise r.fail("skin.faults", f"expected an array of tables [[skin.faults]], got {raw!r}")
    faults = []
    for i, f in enumerate(raw):
        w = f"skin.faults[{i}]"
        r.keys(f, ("t", "pad", "fault"), w)
        pad = f.get("pad")
        if not isinstance(pad, int) or isinstance(pad, bool) or pad < 0:
            raise r.fail(f"{w}.pad", f"expected a pad index ≥ 0, got {pad!r} ({kind_of(pad)})")
        text = r.string(f, "fault", w)
        try:
            PadFault.parse(text)
        except SkinError as e:
            raise r.fail(f"{w}.fault", f"{text!r}: {e}") from e
        faults.append((r.number(f, "t", w, 0.0, 0.0, 1e4, "s"), pad, text))
    return SkinSpec(seed=seed, faults=tuple(faults))


def _check_start(r: FieldReader, scenario: Scenario, robot: Robot) -> FloatArray:
    q = np.asarray(scenario.start, float)
    if q.shape != (robot.dof,):
        raise r.fail(
            "start",
            f"{q.size} values, the robot {robot.name} has {robot.dof} joints "
            f"({', '.join(robot.joint_names)})",
        )
    for i, (v, lo, hi, name) in enumerate(
        zip(q, robot.lower, robot.upper, robot.joint_names, strict=True)
    ):
        if not lo - 1e-12 <= v <= hi + 1e-12:
            raise r.fail(
                f"start[{i}]",
                f"joint {name}: {v:.6g} rad is outside its limits [{lo:.6g}, {hi:.6g}] rad",
            )
    return q


def _check_human(r: FieldReader, h: HumanSpec, robot: Robot, frames: FloatArray) -> None:
    cuffs = {c.name: c for c in robot.description.cuffs}
    if not h.scripted_press and not h.cuff:
        return
    if h.cuff not in cuffs:
        raise r.fail(
            "human.cuff",
            f"no cuff named {h.cuff!r} on {robot.name}{did_you_mean(h.cuff, cuffs)} "
            f"(cuffs: {', '.join(cuffs)})",
        )
    if not h.scripted_press:
        return
    cuff = cuffs[h.cuff]
    links = robot.link_names
    R = frames[links.index(cuff.link), :3, :3] if cuff.link in links else np.eye(3)
    axis = R @ cuff.axis
    d = np.asarray(h.direction) / np.linalg.norm(h.direction)
    if np.linalg.norm(d - (d @ axis) * axis) < 1e-6:
        raise r.fail(
            "human.direction",
            f"{list(h.direction)} runs along the axis of {h.cuff} at the start: a push "
            "needs a part across the cuff",
        )


def _robot_geometry(robot: Robot, frames: FloatArray) -> list[tuple[str, Any, Any, float]]:
    """(name, a, b, radius) of every capsule of the robot in the base frame at ``frames``:
    the link capsules of the exported model, and each cuff cylinder as the largest
    capsule inside it (so an overlap found is certain)."""
    d = robot.description
    out: list[tuple[str, Any, Any, float]] = []
    placed = [(d.base, np.eye(4)), *zip(d.links, frames, strict=True)]
    T_of = {link.name: T for link, T in placed}
    for link, T in placed:
        for c in link.capsules:
            out.append(
                (
                    f"link {link.name}",
                    T[:3, :3] @ c.a + T[:3, 3],
                    T[:3, :3] @ c.b + T[:3, 3],
                    c.radius,
                )
            )
    for cuff in d.cuffs:
        T = T_of[cuff.link]
        inset = min(cuff.radius, cuff.length / 2)
        a = cuff.origin + inset * cuff.axis
        b = cuff.origin + (cuff.length - inset) * cuff.axis
        out.append((f"cuff {cuff.name}", T[:3, :3] @ a + T[:3, 3], T[:3, :3] @ b + T[:3, 3], inset))
    return out


def _check_obstacles(r: FieldReader, scenario: Scenario, robot: Robot, frames: FloatArray) -> None:
    from safetouch.model.geometry import segment_distance

    geometry = _robot_geometry(robot, frames)
    a = np.array([g[1] for g in geometry])
    b = np.array([g[2] for g in geometry])
    radii = np.array([g[3] for g in geometry])
    for i, o in enumerate(scenario.obstacles):
        oa, ob = np.broadcast_to(o.a, a.shape), np.broadcast_to(o.b, b.shape)
        depth = radii + o.radius - segment_distance(oa, ob, a, b)
        k = int(np.argmax(depth))
        if depth[k] > 0:
            raise r.fail(
                f"obstacles[{i}]",
                f"{o.name!r} overlaps the {geometry[k][0]} at the start by {depth[k]:.3g} m: "
                "move it or change start",
            )


def _check_target(r: FieldReader, scenario: Scenario, robot: Robot, q: FloatArray) -> None:
    from safetouch.errors import SingularPoseError, UnreachableError

    target = np.asarray(scenario.target, float)
    where = f"{[round(float(x), 6) for x in target]}"
    for o in scenario.obstacles:
        from safetouch.model.geometry import segment_distance

        gap = float(segment_distance(target, target, np.asarray(o.a), np.asarray(o.b)))
        gap -= o.radius
        if gap < 0:
            raise r.fail("target", f"{where} lies inside the obstacle {o.name!r} (by {-gap:.3g} m)")
    d = robot.description
    lu, lf = d.upper_arm_length, d.forearm_length
    if not d.closed_form:  # no closed form: a necessary condition, the reach of the chain
        reach = lu + lf + d.hand_length
        far = float(np.linalg.norm(target - robot.shoulder_centre(q))) - reach
        if far > 0:
            raise r.fail(
                "target",
                f"{where} is out of reach by {far:.3g} m (the tool reaches at most "
                f"{reach:.3g} m from the shoulder)",
            )
        return
    shell = (
        f"the wrist centre must lie {abs(lu - lf):.3g}–{lu + lf:.3g} m from the shoulder, "
        f"the tool {d.hand_length:.3g} m beyond it, the hand keeping its start orientation"
    )
    T = robot.fk(q).copy()
    T[:3, 3] = target
    try:
        free = robot.feasible_arm_angles(T, wrist_rule=False)
    except UnreachableError as e:
        raise r.fail("target", f"{where} is out of reach by {e.distance:.3g} m ({shell})") from e
    except SingularPoseError as e:
        raise r.fail("target", f"{where} is on a singularity of the arm ({e})") from e
    if free.size == 0:
        raise r.fail(
            "target",
            f"{where} is within reach but at no arm angle within the joint limits "
            "(with the hand's start orientation)",
        )


def check_scenario(scenario: Scenario, robot: Robot | None = None) -> None:
    """Check a scenario against its robot, before anything is simulated.

    The checks: the robot loads; the controller configuration with the overrides of
    ``[config.*]`` is valid (ranges, time scales, ``regions`` naming the robot's cuffs,
    ``safety.stop_time``); ``start`` has one angle per joint, each within its limits;
    the person's cuff exists and the push direction is not along it; no obstacle
    overlaps the robot's capsules or cuffs at the start (depth in m); the target is not
    inside an obstacle, within the arm's reach — the shoulder–wrist distance in
    ``[|l_u − l_f|, l_u + l_f]``, with the hand's start orientation — and reachable at
    some arm angle within the joint limits; the skin's faulty pads exist.

    Args:
        scenario: the scenario (``parse_scenario`` calls this; a hand-made
            :class:`Scenario` should be checked too).
        robot: the robot it runs on; None loads ``scenario.robot``.

    Raises:
        ScenarioError: naming ``scenario.source``, the field and the problem.
    """
    r = FieldReader(scenario.source, ScenarioError)
    robot = robot if robot is not None else _robot(scenario)
    _controller_config(scenario, robot)
    q = _check_start(r, scenario, robot)
    frames = robot.joint_frames(q)
    if scenario.human is not None:
        _check_human(r, scenario.human, robot, frames)
    _check_obstacles(r, scenario, robot, frames)
    pads = sum(c.pad_count for c in robot.description.cuffs)
    for i, (_, pad, _) in enumerate(scenario.skin.faults):
        if pad >= pads:
            raise r.fail(
                f"skin.faults[{i}].pad", f"{pad}: {robot.name}'s skin has pads 0…{pads - 1}"
            )
    if scenario.target is not None:
        _check_target(r, scenario, robot, q)
