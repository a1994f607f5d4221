"""Scenarios as data: a TOML file per experiment (``safetouch/sim/scenarios/*.toml``).

Documented in ``docs/scenarios.md``. Everything is checked on loading, before anything is
simulated: the file (UTF-8 TOML), every field's type, length and range, unknown fields and
sections (with the allowed ones and a close match), the controller overrides, and against
the robot — the start's length and joint limits, the cuff, the push direction, obstacles
overlapping the arm at the start, and a target out of reach. Every problem is one
:class:`~safetouch.errors.ScenarioError` naming the file, the field and what is wrong.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from safetouch.errors import ScenarioError
from safetouch.fields import FieldReader, did_you_mean, kind_of

if TYPE_CHECKING:
    from safetouch.model.robot import Robot

__all__ = [
    "HumanSpec",
    "ObstacleSpec",
    "Scenario",
    "ScenarioError",
    "SkinSpec",
    "available_scenarios",
    "load_scenario",
    "parse_scenario",
]


@dataclass(frozen=True)
class ObstacleSpec:
    """An obstacle: a sphere (centre ``a``) or a capsule (axis ``a``–``b``), base frame (m)."""

    name: str
    kind: str
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float
    known: bool


def _bounded(default: float | None, lo: float, hi: float, unit: str = "") -> Any:
    """A number of a scenario file's table: its default (None: none) and the range
    [lo, hi] a file's value must lie in (``unit`` for the messages)."""
    return field(default=default, metadata={"lo": lo, "hi": hi, "unit": unit})


@dataclass(frozen=True)
class HumanSpec:
    """A person pressing one cuff.

    Attributes:
        cuff: the cuff pressed.
        direction: (3,) the direction the person pushes, base frame; the spot on the cuff
            is where the inward normal points closest to it.
        along: where along the cuff (0 = its start, 1 = its end).
        force: press force (N); unused by a ``moving`` hand (it hangs on springs).
        approach: time the hand takes to reach its spot (s).
        press_start: when pressing starts (s).
        ramp: rise and fall time of the force (s).
        hold: how long the force is held (s).
        follow: the person keeps their hand on the spot while the arm moves.
        moving: the hand moves into the robot's path instead (an impact): from
            ``press_start`` on, its wrist travels from ``start`` at ``speed`` along
            ``direction`` for ``hold`` seconds.
        start: (3,) start of the hand for ``moving``, where a ``pinch`` finger rests (m).
        speed: hand speed for ``moving`` (m/s).
        pinch: the hand holds still with its fingertip at ``start`` (pointing along
            ``direction``) from the beginning of the run, in a gap the arm will close.
        stiffness: the person's arm as a spring, per axis of the hand (N/m): the hand
            gives way to the robot with it (a pressing hand only when pushed back).
        damping: the arm's damping per axis (N·s/m); None: 30 for a pressing hand, 20
            for a moving or pinching one.
        mass: mass of the hand on its springs (kg).
        press_speed: the speed at which a pressing fingertip arrives on the cuff (m/s):
            a deliberate press reaches in fast and slows down to this before it touches
            (ISO/TS 15066's quasi-static contact, ≤ 0.25 m/s), then builds up its force.
    """

    cuff: str
    direction: tuple[float, float, float]
    along: float = _bounded(0.5, 0.0, 1.0)
    force: float = _bounded(10.0, 0.0, 300.0, "N")
    approach: float = _bounded(0.3, 0.0, 10.0, "s")
    press_start: float = _bounded(0.5, 0.0, 1e4, "s")
    ramp: float = _bounded(0.2, 0.0, 10.0, "s")
    hold: float = _bounded(1.5, 0.0, 1e4, "s")
    follow: bool = True
    moving: bool = False
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    speed: float = _bounded(0.0, 0.0, 5.0, "m/s")
    pinch: bool = False
    stiffness: float = _bounded(2500.0, 0.0, 1e7, "N/m")
    damping: float | None = _bounded(None, 0.0, 1e5, "N·s/m")
    mass: float = _bounded(0.5, 0.0, 20.0, "kg")
    press_speed: float = _bounded(0.2, 0.0, 1.0, "m/s")

    @property
    def scripted_press(self) -> bool:
        """The person presses a cuff on purpose (neither moving nor pinching)."""
        return not (self.moving or self.pinch)

    @property
    def arm_damping(self) -> float:
        """The damping in effect (N·s/m): ``damping`` or the kind's default."""
        if self.damping is not None:
            return self.damping
        return 30.0 if self.scripted_press else 20.0

    def press_window(self) -> tuple[float, float]:
        """(start, end) of the scripted press (s)."""
        return self.press_start, self.press_start + 2 * self.ramp + self.hold


@dataclass(frozen=True)
class SkinSpec:
    """``[skin]``: the board's ``seed`` (None: the run's ``--seed``) and its ``faults``
    ``(t s, pad, "kind:target")``, e.g. ``(0.0, 3, "open:x")`` (pads of all cuffs in order)."""

    seed: int | None = None
    faults: tuple[tuple[float, int, str], ...] = ()


@dataclass(frozen=True)
class Scenario:
    """One experiment.

    Attributes:
        name, description: identification.
        robot: robot name or file.
        duration: simulated time (s).
        physics_dt: physics step (s), ≤ 1 ms.
        control_rate: controller rate (Hz).
        table_height: height of the table top under the robot base (m).
        start: joint angles at the start (rad).
        target: the object to reach (m), or None (the hand holds).
        target_time: when the goal is given (s).
        obstacles: obstacles (known to the controller or not).
        human: the person, or None.
        checks: thresholds the run must meet, by metric name.
        config: overrides of the controller configuration, by section.
        pending: names of ``checks`` that wait for the whole-arm collision monitor
            (issue 11): evaluated and reported like the others, but not yet expected
            to pass.
        skin: the skin board's seed and injected pad faults.
    """

    name: str
    description: str
    robot: str
    duration: float
    physics_dt: float
    control_rate: float
    table_height: float
    start: tuple[float, ...]
    target: tuple[float, float, float] | None
    target_time: float
    obstacles: tuple[ObstacleSpec, ...]
    human: HumanSpec | None
    checks: dict[str, Any] = field(default_factory=dict)
    config: dict[str, dict[str, Any]] = field(default_factory=dict)
    source: str = "<memory>"
    pending: tuple[str, ...] = ()
    skin: SkinSpec = field(default_factory=SkinSpec)

    def without_human(self) -> Scenario:
        """The same scenario with nobody touching the robot.

        Its check: the touch was needed — without it the arm collides or stops.
        """
        return _replace(
            self,
            human=None,
            name=f"{self.name}-no-human",
            checks={"collision_or_stop": True},
            pending=(),
        )

    def reference(self) -> Scenario:
        """No human and no unknown obstacle: the path the task takes undisturbed."""
        return _replace(
            self,
            human=None,
            obstacles=tuple(o for o in self.obstacles if o.known),
            name=f"{self.name}-reference",
        )


def _replace(s: Scenario, **kw: Any) -> Scenario:
    return replace(s, **kw)


_FIELDS = tuple(
    "name description robot duration physics_dt control_rate table_height start"
    " target target_time obstacles human checks config pending skin".split()
)
_OBSTACLE_FIELDS = ("name", "kind", "a", "b", "radius", "known")
_HUMAN_FIELDS = tuple(f.name for f in fields(HumanSpec))
_HUMAN_NUMBERS = {f.name: f for f in fields(HumanSpec) if "lo" in f.metadata}
#: ``[human]``'s switches and their defaults, HumanSpec's own.
_HUMAN_SWITCHES = {f.name: cast(bool, f.default) for f in fields(HumanSpec) if f.type == "bool"}
_MOVING_ONLY = ("start", "speed")
#: The prefix and suffix of a per-body peak contact force metric
#: (``peak_contact_force_<body>_n``).
BODY_PEAK = ("peak_contact_force_", "_n")


def __getattr__(name: str) -> frozenset[str]:
    """``CHECK_METRICS``, kept here for old imports: it is derived from
    :class:`~safetouch.sim.metrics.RunMetrics` (whose module imports this one)."""
    if name == "CHECK_METRICS":
        from safetouch.sim.metrics import CHECK_METRICS

        return CHECK_METRICS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _obstacles(r: FieldReader, data: dict[str, Any]) -> tuple[ObstacleSpec, ...]:
    raw = data.get("obstacles", [])
    if not isinstance(raw, list) or not all(isinstance(o, dict) for o in raw):
        raise r.fail("obstacles", f"expected an array of tables [[obstacles]], got {raw!r}")
    out: list[ObstacleSpec] = []
    for i, o in enumerate(raw):
        w = f"obstacles[{i}]"
        r.keys(o, _OBSTACLE_FIELDS, w)
        kind = r.string(o, "kind", w, "sphere")
        if kind not in ("sphere", "capsule"):
            raise r.fail(f"{w}.kind", f"'sphere' or 'capsule', got {kind!r}")
        a = r.point(o, "a", w, what="centre x, y, z in m" if kind == "sphere" else "x, y, z in m")
        if kind == "capsule":
            b = r.point(o, "b", w)
        elif "b" in o:
            raise r.fail(f"{w}.b", "only a capsule (kind = 'capsule') has a second end b")
        else:
            b = a
        name = r.string(o, "name", w, f"obstacle{i}") or f"obstacle{i}"
        if any(ob.name == name for ob in out):
            raise r.fail(f"{w}.name", f"{name!r} names another obstacle too: names must be unique")
        out.append(
            ObstacleSpec(
                name=name,
                kind=kind,
                a=a,
                b=b,
                radius=r.number(o, "radius", w, None, 0.001, 1.0, "m"),
                known=r.boolean(o, "known", w, True),
            )
        )
    return tuple(out)


def _human(r: FieldReader, data: dict[str, Any]) -> HumanSpec | None:
    if "human" not in data:
        return None
    w = "human"
    h = r.table(data, "human", "", "[human]")
    r.keys(h, _HUMAN_FIELDS, w)
    moving, pinch, follow = (
        r.boolean(h, k, w, _HUMAN_SWITCHES[k]) for k in ("moving", "pinch", "follow")
    )
    if moving and pinch:
        raise r.fail(f"{w}.pinch", "a hand either moves into the arm or pinches, not both")
    if not moving:
        for key in _MOVING_ONLY:
            if key in h and not (pinch and key == "start"):
                raise r.fail(
                    f"{w}.{key}",
                    "only for a hand moving into the arm (moving = true) or, for start, "
                    "a pinching hand (pinch = true)",
                )
    direction = r.point(h, "direction", w, what="push direction x, y, z, base frame")
    if math.hypot(*direction) < 1e-9:
        raise r.fail(
            f"{w}.direction", f"{list(direction)} is a zero vector: a push needs a direction"
        )
    still = moving or pinch

    def number(key: str, positive: bool = False, required: bool = False) -> float:
        """The number ``key`` of ``[human]``, its default and range HumanSpec's field's."""
        f = _HUMAN_NUMBERS[key]
        default = None if required else cast(float | None, f.default)
        lo, hi, unit = f.metadata["lo"], f.metadata["hi"], f.metadata["unit"]
        return r.number(h, key, w, default, lo, hi, unit, positive=positive)

    damping = number("damping") if "damping" in h else None
    return HumanSpec(
        cuff=r.string(h, "cuff", w, "" if still else None),
        direction=direction,
        along=number("along"),
        force=number("force", positive=not still),
        approach=number("approach"),
        press_start=number("press_start"),
        ramp=number("ramp"),
        hold=number("hold", positive=moving),
        follow=follow,
        moving=moving,
        start=r.point(h, "start", w) if still else (0.0, 0.0, 0.0),
        speed=number("speed", positive=moving, required=moving),
        pinch=pinch,
        stiffness=number("stiffness", positive=True),
        damping=damping,
        mass=number("mass", positive=True),
        press_speed=number("press_speed", positive=True),
    )


def _checks(
    r: FieldReader, data: dict[str, Any], obstacles: tuple[ObstacleSpec, ...]
) -> dict[str, Any]:
    from safetouch.sim.metrics import CHECK_METRICS

    raw = r.table(data, "checks", "", "[checks]")
    allowed = sorted(CHECK_METRICS | {f"clearance_{o.name}_m" for o in obstacles})
    for name, rule in raw.items():
        w = f"checks.{name}"
        per_body = name.startswith(BODY_PEAK[0]) and name.endswith(BODY_PEAK[1])
        if name not in allowed and not per_body:
            raise r.fail(
                w, f"unknown metric{did_you_mean(name, allowed)} (checkable: {', '.join(allowed)})"
            )
        if isinstance(rule, bool):
            continue
        if not isinstance(rule, dict) or not rule:
            raise r.fail(w, f"expected true, false or {{ min = …, max = … }}, got {rule!r}")
        r.keys(rule, ("min", "max"), w, "bound")
        lo, hi = r.number(rule, "min", w, -math.inf), r.number(rule, "max", w, math.inf)
        if lo > hi:
            raise r.fail(w, f"min {lo:g} is above max {hi:g}: the check can never pass")
    return dict(raw)


def _pending(r: FieldReader, data: dict[str, Any], checks: dict[str, Any]) -> tuple[str, ...]:
    raw = data.get("pending", [])
    if not isinstance(raw, list) or not all(isinstance(x, str) for x in raw):
        raise r.fail("pending", f"expected a list of check names, got {raw!r} ({kind_of(raw)})")
    for i, name in enumerate(raw):
        if name not in checks:
            raise r.fail(
                f"pending[{i}]",
                f"{name!r} is not one of the [checks]{did_you_mean(name, checks)} "
                f"(checks: {', '.join(checks) or 'none'})",
            )
    return tuple(raw)


def _config(r: FieldReader, data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    from safetouch.control.config import ControllerConfig

    raw = r.table(data, "config", "", "of [config.SECTION] tables")
    defaults = ControllerConfig()
    sections = [f.name for f in fields(defaults)]
    out: dict[str, dict[str, Any]] = {}
    for sec, values in raw.items():
        w = f"config.{sec}"
        if sec not in sections:
            raise r.fail(
                w, f"unknown section{did_you_mean(sec, sections)} (allowed: {', '.join(sections)})"
            )
        table = r.table(raw, sec, "config", f"[config.{sec}]")
        if sec != "regions":  # the regions' keys are cuff names, checked against the robot
            r.keys(table, [f.name for f in fields(getattr(defaults, sec))], w)
        out[sec] = dict(values)
    if "rate_hz" in out.get("cycle", {}):
        raise r.fail(
            "config.cycle.rate_hz", "the scenario's control_rate sets it: give that instead"
        )
    return out


def parse_scenario(
    data: dict[str, Any], source: str = "<memory>", robot: Robot | None = None
) -> Scenario:
    """Validate a parsed scenario TOML, then check it against its robot.

    Args:
        data: the parsed TOML tables.
        source: the file name, for messages.
        robot: the robot to check against; None loads ``data["robot"]``.

    Raises:
        ScenarioError: naming the file, the field and the problem (see
            :func:`safetouch.sim.scenario_checks.check_scenario` for the checks against
            the robot).
    """
    from safetouch.sim.scenario_checks import check_scenario, check_timing, parse_skin

    r = FieldReader(source, ScenarioError)
    if not isinstance(data, dict):
        raise r.fail("", f"expected a table of fields, got {kind_of(data)}")
    r.keys(data, _FIELDS, "")
    name = r.string(data, "name", "")
    if "/" in name or "\\" in name or name.startswith("."):
        raise r.fail("name", f"{name!r}: a plain name (it names the report's folder), no path")
    obstacles = _obstacles(r, data)
    human = _human(r, data)
    target = r.point(data, "target", "") if "target" in data else None
    sc = Scenario(
        name=name,
        description=r.string(data, "description", "", ""),
        robot=r.string(data, "robot", "", "cora"),
        duration=r.number(data, "duration", "", None, 0.01, 600.0, "s"),
        physics_dt=r.number(data, "physics_dt", "", 0.001, 1e-4, 0.001, "s"),
        control_rate=r.number(data, "control_rate", "", 500.0, 10.0, 10000.0, "Hz"),
        table_height=r.number(data, "table_height", "", 0.75, 0.1, 2.0, "m"),
        start=r.numbers(data, "start", "", None, "joint angles in rad"),
        target=target,
        target_time=r.number(data, "target_time", "", 0.0, 0.0, 1e4, "s"),
        obstacles=obstacles,
        human=human,
        checks=_checks(r, data, obstacles),
        config=_config(r, data),
        source=source,
        skin=parse_skin(r, data),
    )
    sc = _replace(sc, pending=_pending(r, data, sc.checks))
    if target is None and "target_time" in data:
        raise r.fail("target_time", "given, but there is no target")
    check_timing(r, sc)
    check_scenario(sc, robot)
    return sc


def available_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    root = resources.files("safetouch") / "sim" / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def _read(key: str) -> tuple[bytes, str]:
    """The bytes of a shipped scenario or a file, and the source name for messages."""
    if key in available_scenarios():
        return (
            resources.files("safetouch") / "sim" / "scenarios" / f"{key}.toml"
        ).read_bytes(), f"{key}.toml"
    path = Path(key)
    if path.is_dir():
        raise ScenarioError(key, "", "is a folder, not a scenario file")
    if not path.is_file():
        shipped = ", ".join(available_scenarios())
        raise ScenarioError(
            key,
            "",
            f"unknown scenario {key!r}: not one of {shipped} (or NAME-no-human) and no such file",
        )
    try:
        return path.read_bytes(), key
    except OSError as e:
        raise ScenarioError(key, "", f"cannot read ({e.strerror})") from e


def load_scenario(name_or_path: str | Path, robot: Robot | None = None) -> Scenario:
    """A shipped scenario by name (``fig8``) or a TOML file by path, checked.

    ``NAME-no-human`` gives the shipped scenario without its person.

    Args:
        name_or_path: a shipped name or a path.
        robot: the robot to check against; None loads the scenario's ``robot``.

    Raises:
        ScenarioError: an unknown name, a missing or unreadable file, a file that is not
            UTF-8 TOML (the line), or any problem :func:`parse_scenario` finds.
    """
    key = str(name_or_path)
    if key.endswith("-no-human") and key[: -len("-no-human")] in available_scenarios():
        return load_scenario(key[: -len("-no-human")], robot).without_human()
    raw, source = _read(key)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise ScenarioError(
            source,
            "",
            f"not UTF-8 text (byte 0x{raw[e.start]:02x} on line {line}): not a scenario TOML",
        ) from e
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(source, "", f"invalid TOML: {e}") from e
    return parse_scenario(data, source, robot)
