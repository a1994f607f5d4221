"""Case families: distributions over scenario fields (``safetouch/sweep/families/*.toml``).

A family file names the person's ``kind`` (``press``, ``moving``, ``pinch`` or ``none``) and
gives a value or a distribution for every field that matters (docs/validation.md):

- a number, a string, a boolean: that value;
- ``[lo, hi]`` (two numbers): uniform in [lo, hi] (integers if both are integers;
  log-uniform for the person's ``stiffness``);
- a list of strings (or booleans): one of them, equally likely.

:func:`sample_case` draws case ``index`` of a sweep with seed ``seed`` as the tables of an
ordinary scenario file (``[skin] seed`` included), deterministic for (family, seed,
index), and checks it with the scenario loader (:func:`~safetouch.sim.scenario.
parse_scenario`): a draw the loader refuses (a target out of reach, an obstacle on the
arm) is drawn again, at most :data:`MAX_DRAWS` times.
"""

from __future__ import annotations

import functools
import math
import tomllib
import zlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from safetouch.errors import ScenarioError, SweepError
from safetouch.sweep.toml_out import dumps

if TYPE_CHECKING:
    from safetouch.model.robot import Robot

__all__ = ["Family", "available_families", "load_family", "sample_case"]

PERSONS = ("press", "moving", "pinch", "none")
#: Draws of one case before the sampler gives up (its family's ranges are too tight).
MAX_DRAWS = 60
_SECTIONS = ("setups", "target", "obstacles", "person", "skin", "config", "checks")
_TOP = ("name", "description", "kind", "duration", "control_rate", *_SECTIONS)


@dataclass(frozen=True)
class Family:
    """A parsed family file: ``person`` its ``kind``; ``data`` its tables as read."""

    name: str
    description: str
    person: str
    source: str
    data: dict[str, Any]


def available_families() -> list[str]:
    """Names of the shipped families."""
    root = resources.files("safetouch") / "sweep" / "families"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def _fail(source: str, field: str, problem: str) -> SweepError:
    return SweepError(f"{source}: {field}: {problem}" if field else f"{source}: {problem}")


def load_family(name_or_path: str | Path) -> Family:
    """A shipped family by name (``touches``) or a family TOML file by path.

    Raises:
        SweepError: an unknown name or missing file, invalid TOML, an unknown field or
            person kind, a setup without ``robot``/``start`` (the file and field named).
    """
    key = str(name_or_path)
    if key in available_families():
        res = resources.files("safetouch") / "sweep" / "families" / f"{key}.toml"
        text, source = res.read_text("utf-8"), f"{key}.toml"
    elif Path(key).is_file():
        text, source = Path(key).read_text("utf-8"), key
    else:
        raise SweepError(
            f"unknown family {key!r}: not one of {', '.join(available_families())} and no such file"
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise _fail(source, "", f"invalid TOML: {e}") from e
    for k in data:
        if k not in _TOP:
            raise _fail(source, k, f"unknown field (allowed: {', '.join(_TOP)})")
    person = data.get("kind", "none")
    if person not in PERSONS:
        raise _fail(source, "kind", f"{person!r}: expected one of {', '.join(PERSONS)}")
    setups = data.get("setups")
    if not isinstance(setups, list) or not setups:
        raise _fail(source, "setups", "expected at least one [[setups]] table")
    for i, s in enumerate(setups):
        for need in ("robot", "start"):
            if need not in s:
                raise _fail(source, f"setups[{i}].{need}", "missing")
        if person == "pinch":
            for need in ("finger", "finger_direction", "target"):
                if need not in s:
                    raise _fail(source, f"setups[{i}].{need}", "missing (a pinch needs it)")
    name = data.get("name") or Path(source).stem
    return Family(name, str(data.get("description", "")), person, source, data)


@functools.lru_cache(maxsize=8)
def _shipped_robot(name: str) -> Robot:
    from safetouch.model.robot import load_robot

    return load_robot(name)


class _Draw:
    """The random draws of one case attempt, with the family's value rules."""

    def __init__(self, rng: np.random.Generator, source: str) -> None:
        self.rng = rng
        self.source = source

    def value(self, spec: Any, field: str, log: bool = False) -> Any:
        rng = self.rng
        if isinstance(spec, list) and len(spec) == 2 and all(_num(x) for x in spec):
            lo, hi = spec
            if lo > hi:
                raise _fail(self.source, field, f"[{lo}, {hi}]: lo is above hi")
            if isinstance(lo, int) and isinstance(hi, int):
                return int(rng.integers(lo, hi + 1))
            if log and lo > 0:
                return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
            return float(rng.uniform(lo, hi))
        if isinstance(spec, list):
            if not spec:
                raise _fail(self.source, field, "an empty list: nothing to choose from")
            return spec[int(rng.integers(len(spec)))]
        return spec

    def get(self, table: dict[str, Any], key: str, default: Any, where: str) -> Any:
        return self.value(table.get(key, default), f"{where}.{key}", log=key == "stiffness")

    def unit(self) -> np.ndarray:
        v = self.rng.normal(size=3)
        out: np.ndarray = v / np.linalg.norm(v)
        return out

    def jitter(self, base: Any, spread: float) -> np.ndarray:
        b = np.asarray(base, float)
        return b + self.rng.uniform(-spread, spread, size=b.shape)


def _num(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _r(v: Any, digits: int = 6) -> list[float]:
    return [round(float(x), digits) for x in np.asarray(v, float).ravel()]


def _start(d: _Draw, setup: dict[str, Any], robot: Robot) -> np.ndarray:
    q = d.jitter(setup["start"], float(setup.get("start_spread", 0.0)))
    out: np.ndarray = np.clip(q, robot.lower + 1e-3, robot.upper - 1e-3)
    return out


def _target(d: _Draw, fam: Family, setup: dict[str, Any], hand: np.ndarray) -> list[float] | None:
    t = fam.data.get("target", {})
    if "target" in setup:
        return _r(d.jitter(setup["target"], float(setup.get("target_spread", 0.0))))
    if d.rng.uniform() >= float(t.get("share", 1.0)):
        return None
    return _r(hand + d.unit() * d.get(t, "distance", [0.05, 0.2], "target"))


def _obstacles(d: _Draw, fam: Family, anchors: list[np.ndarray]) -> list[dict[str, Any]]:
    spec = fam.data.get("obstacles", {})
    w = "obstacles"
    out: list[dict[str, Any]] = []
    for i in range(int(d.get(spec, "count", 0, w))):
        kind = d.get(spec, "kinds", ["sphere", "capsule"], w)
        radius = d.get(spec, "radius", [0.02, 0.05], w)
        near = anchors[int(d.rng.integers(len(anchors)))]
        a = near + d.unit() * d.get(spec, "distance", [0.12, 0.3], w)
        a[2] = max(a[2], radius)  # on or above the table top
        ob: dict[str, Any] = {"name": f"ob{i}", "kind": kind, "a": _r(a)}
        if kind == "capsule":
            ob["b"] = _r(a + d.unit() * d.get(spec, "length", [0.1, 0.3], w))
        ob["radius"] = round(radius, 4)
        ob["known"] = bool(d.rng.uniform() < float(spec.get("known_share", 0.5)))
        out.append(ob)
    return out


def _person(
    d: _Draw, fam: Family, setup: dict[str, Any], robot: Robot, q: np.ndarray, duration: float
) -> dict[str, Any] | None:
    p = fam.data.get("person", {})
    w = "person"
    cuffs = p.get("cuffs") or [c.name for c in robot.description.cuffs]
    h: dict[str, Any] = {}
    if fam.person == "press":
        h["cuff"] = d.value(cuffs, "person.cuffs")
        h["direction"] = _r(d.unit(), 4)
        h["along"] = round(d.get(p, "along", [0.2, 0.8], w), 4)
        h["force"] = round(d.get(p, "force", [5.0, 30.0], w), 3)
        h["approach"] = round(d.get(p, "approach", [0.2, 0.4], w), 3)
        h["press_start"] = round(h["approach"] + d.get(p, "delay", [0.0, 0.4], w), 3)
        h["ramp"] = round(d.get(p, "ramp", [0.1, 0.3], w), 3)
        h["hold"] = round(d.get(p, "hold", [0.3, 1.5], w), 3)
        h["follow"] = bool(d.get(p, "follow", True, w))
        if "press_speed" in p:  # how fast the hand arrives at the cuff (m/s)
            h["press_speed"] = round(d.get(p, "press_speed", 0.2, w), 3)
    elif fam.person == "moving":
        # aim at a point of the upper arm or forearm at the start; come from `gap` away
        shoulder, elbow, wrist = robot.shoulder_centre(q), robot.elbow(q), robot.wrist_centre(q)
        a, b = (elbow, wrist) if d.rng.uniform() < 0.5 else (shoulder, elbow)
        aim = a + d.rng.uniform(0.3, 0.8) * (b - a)
        direction = d.unit()
        if direction[2] > 0.3:  # come level or from above: the forearm behind stays up
            direction[2] = -direction[2]
        gap = d.get(p, "gap", [0.1, 0.2], w)
        start = aim - gap * direction
        start[2] = max(start[2], 0.08)
        speed = d.get(p, "speed", [0.2, 0.6], w)
        h.update(moving=True, direction=_r(direction, 4), start=_r(start), speed=round(speed, 3))
        h["press_start"] = round(d.get(p, "press_start", [0.3, 0.8], w), 3)
        h["hold"] = round(gap / speed + d.get(p, "overrun", [0.05, 0.2], w), 3)
    elif fam.person == "pinch":
        finger = d.jitter(setup["finger"], float(setup.get("finger_spread", 0.0)))
        direction = d.jitter(setup["finger_direction"], float(setup.get("direction_spread", 0.0)))
        h.update(pinch=True, start=_r(finger), direction=_r(direction / np.linalg.norm(direction)))
    else:
        return None
    h["stiffness"] = round(d.get(p, "stiffness", [1000.0, 5000.0], w), 1)
    if "damping" in p:
        h["damping"] = round(d.get(p, "damping", 20.0, w), 2)
    h["mass"] = round(d.get(p, "mass", [0.3, 0.8], w), 3)
    if h.get("press_start", 0.0) >= duration:
        h["press_start"] = round(0.5 * duration, 3)
    return h


def _skin(d: _Draw, fam: Family, robot: Robot, duration: float) -> dict[str, Any]:
    s = fam.data.get("skin", {})
    out: dict[str, Any] = {"seed": int(d.rng.integers(0, 2**31 - 1))}
    pads = sum(c.pad_count for c in robot.description.cuffs)
    faults = []
    if d.rng.uniform() < float(s.get("fault_share", 0.0)):
        kind = d.get(s, "fault_kinds", ["open:x", "short:y", "stuck:z1", "saturated:ix"], "skin")
        t = min(d.get(s, "fault_time", [0.0, 1.0], "skin"), 0.9 * duration)
        faults.append({"t": round(t, 3), "pad": int(d.rng.integers(pads)), "fault": kind})
    if faults:
        out["faults"] = faults
    return out


def _config(d: _Draw, fam: Family) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for key, spec in fam.data.get("config", {}).items():
        section, _, name = key.partition(".")
        if not name:
            raise _fail(fam.source, f"config.{key}", "expected 'section.key'")
        v = d.value(spec, f"config.{key}")
        out.setdefault(section, {})[name] = round(v, 6) if isinstance(v, float) else v
    return out


def _draw(fam: Family, d: _Draw, cid: str, seed: int, index: int) -> dict[str, Any]:
    setups = fam.data["setups"]
    weights = np.array([float(s.get("weight", 1.0)) for s in setups])
    setup = setups[int(d.rng.choice(len(setups), p=weights / weights.sum()))]
    robot = _shipped_robot(setup["robot"])
    duration = round(d.value(fam.data.get("duration", 2.5), "duration"), 3)
    q = _start(d, setup, robot)
    hand = robot.fk(q)[:3, 3]
    target = _target(d, fam, setup, hand)
    case: dict[str, Any] = {
        "name": cid,
        "description": f"{fam.name} case {index} of the sweep with seed {seed}",
        "robot": setup["robot"],
        "duration": duration,
        "control_rate": float(fam.data.get("control_rate", 500.0)),
        "start": _r(q),
    }
    anchors = [robot.elbow(q), robot.wrist_centre(q), hand]
    if target is not None:
        case["target"] = target
        ttime = fam.data.get("target", {}).get("time", [0.2, 0.5])
        case["target_time"] = round(min(d.value(ttime, "target.time"), 0.5 * duration), 3)
        anchors.append(0.5 * (hand + np.asarray(target)))
    obstacles = _obstacles(d, fam, anchors)
    if obstacles:
        case["obstacles"] = obstacles
    human = _person(d, fam, setup, robot, q, duration)
    if human is not None:
        case["human"] = human
    case["skin"] = _skin(d, fam, robot, duration)
    config = _config(d, fam)
    if config:
        case["config"] = config
    checks = fam.data.get("checks", {})
    if checks:
        case["checks"] = dict(checks)
    return case


#: The person's hand at its start (a moving or pinching one): the fingertip sphere and
#: the forearm behind it, ``HAND_LENGTH`` m along −direction; it must clear the arm at
#: the start by ``HAND_CLEARANCE`` m (sim.world: fingertip radius 0.03 m).
HAND_LENGTH = 0.25
HAND_RADIUS = 0.03
HAND_CLEARANCE = {"moving": 0.02, "pinch": 0.005}


def _hand_probe(case: dict[str, Any]) -> dict[str, Any]:
    """``case`` with the person's hand as one more obstacle (and no person): the loader
    refuses it if the hand starts on the arm."""
    h = case["human"]
    tip = np.asarray(h["start"], float)
    back = tip - HAND_LENGTH * np.asarray(h["direction"], float) / np.linalg.norm(h["direction"])
    margin = HAND_CLEARANCE["moving" if h.get("moving") else "pinch"]
    hand: dict[str, Any] = {"name": "person_hand", "kind": "capsule", "a": _r(tip), "b": _r(back)}
    hand["radius"] = HAND_RADIUS + margin
    probe = {k: v for k, v in case.items() if k not in ("human", "target", "target_time")}
    probe["obstacles"] = [*case.get("obstacles", []), hand]
    probe["checks"] = {}
    return probe


def _reachable_with_trunk_held(case: dict[str, Any], robot: Robot) -> bool:
    """The target is in reach with the prefix joints (the trunk) at their start angles.

    The loader accepts a target the trunk must turn for (its reach check lets the trunk
    rule choose the prefix); the controller, with the trunk held, refuses it at
    ``set_target`` (``UnreachableTargetError``) — such a case would be an ``error`` row
    that says nothing about safety, so the sampler draws again.
    """
    from safetouch.errors import SafetouchError

    if "target" not in case or robot.n_prefix == 0:
        return True
    q = np.asarray(case["start"], float)
    T = robot.fk(q).copy()
    T[:3, 3] = case["target"]
    try:
        free = robot.feasible_arm_angles(T, prefix=q[: robot.n_prefix], wrist_rule=False)
    except SafetouchError:
        return False
    return bool(free.size)


def case_id(family: str, index: int) -> str:
    """The name of case ``index`` of a sweep of ``family`` (its file's stem)."""
    return f"{family}-{index:05d}"


def case_rng(family: str, seed: int, index: int) -> np.random.Generator:
    """The generator of case ``index``: from (the family's name, the sweep seed, index)."""
    return np.random.default_rng([zlib.crc32(family.encode()), seed, index])


def sample_case(family: Family, seed: int, index: int) -> dict[str, Any]:
    """Case ``index`` of a sweep of ``family`` with ``seed``: the tables of a scenario file
    that the loader accepts (deterministic for the three).

    Raises:
        SweepError: no draw in :data:`MAX_DRAWS` passed the loader (the last error named),
            or a malformed value in the family file.
    """
    from safetouch.sim.scenario import parse_scenario

    cid = case_id(family.name, index)
    d = _Draw(case_rng(family.name, seed, index), family.source)
    last = ""
    for _ in range(MAX_DRAWS):
        case = _draw(family, d, cid, seed, index)
        try:  # the case as its file will read
            case = tomllib.loads(dumps(case))
            robot = _shipped_robot(case["robot"])
            parse_scenario(case, f"{cid}.toml", robot)
            if "human" in case and not case["human"].get("cuff"):
                parse_scenario(_hand_probe(case), f"{cid}.toml (the person's hand)", robot)
            if not _reachable_with_trunk_held(case, robot):
                last = f"{cid}: target {case['target']} out of reach with the trunk held"
                continue
        except ScenarioError as e:
            last = str(e)
            continue
        return case
    raise SweepError(f"{family.source}: no valid case {cid} in {MAX_DRAWS} draws: {last}")
