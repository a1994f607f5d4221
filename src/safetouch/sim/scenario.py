"""Scenarios as data: a TOML file per experiment (``safetouch/sim/scenarios/*.toml``).

Documented in ``docs/scenarios.md``. Every field is validated on loading; an error names
the file and the field.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from safetouch.errors import SafetouchError


class ScenarioError(SafetouchError, ValueError):
    """A scenario file is malformed, or names an unknown scenario."""


@dataclass(frozen=True)
class ObstacleSpec:
    """An obstacle: a sphere (centre ``a``) or a capsule (axis ``a``–``b``), base frame (m)."""

    name: str
    kind: str
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float
    known: bool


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
        start: (3,) start of the hand for ``moving`` (m).
        speed: hand speed for ``moving`` (m/s).
    """

    cuff: str
    direction: tuple[float, float, float]
    along: float = 0.5
    force: float = 10.0
    approach: float = 0.3
    press_start: float = 0.5
    ramp: float = 0.2
    hold: float = 1.5
    follow: bool = True
    moving: bool = False
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    speed: float = 0.0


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

    def without_human(self) -> Scenario:
        """The same scenario with nobody touching the robot.

        Its check: the touch was needed — without it the arm collides or stops.
        """
        return _replace(
            self, human=None, name=f"{self.name}-no-human", checks={"collision_or_stop": True}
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
    from dataclasses import replace

    return replace(s, **kw)


def _vec(d: dict[str, Any], key: str, where: str, n: int = 3) -> tuple[float, ...]:
    v = d.get(key)
    if (
        not isinstance(v, list)
        or len(v) != n
        or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v
        )
    ):
        raise ScenarioError(f"{where}.{key}: expected {n} finite numbers, got {v!r}")
    return tuple(float(x) for x in v)


def _num(
    d: dict[str, Any],
    key: str,
    where: str,
    default: float | None = None,
    lo: float = -math.inf,
    hi: float = math.inf,
) -> float:
    if key not in d:
        if default is None:
            raise ScenarioError(f"{where}.{key}: missing")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ScenarioError(f"{where}.{key}: expected a number, got {v!r}")
    if not lo <= v <= hi:
        raise ScenarioError(f"{where}.{key}: {v} is outside [{lo:g}, {hi:g}]")
    return float(v)


def parse_scenario(data: dict[str, Any], source: str = "<memory>") -> Scenario:
    """Validate a parsed scenario TOML.

    Raises:
        ScenarioError: naming the file and the field.
    """
    w = source
    known = {
        "name",
        "description",
        "robot",
        "duration",
        "physics_dt",
        "control_rate",
        "table_height",
        "start",
        "target",
        "target_time",
        "obstacles",
        "human",
        "checks",
        "config",
    }
    for k in data:
        if k not in known:
            raise ScenarioError(f"{w}: {k}: unknown field (known: {sorted(known)})")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"{w}: name: expected a non-empty string")
    start = data.get("start")
    if not isinstance(start, list) or not start:
        raise ScenarioError(f"{w}: start: expected a list of joint angles (rad)")
    obstacles = []
    for i, o in enumerate(data.get("obstacles", [])):
        where = f"{w}: obstacles[{i}]"
        kind = o.get("kind", "sphere")
        if kind not in ("sphere", "capsule"):
            raise ScenarioError(f"{where}.kind: 'sphere' or 'capsule', got {kind!r}")
        a = _vec(o, "a", where)
        b = _vec(o, "b", where) if kind == "capsule" else a
        obstacles.append(
            ObstacleSpec(
                name=str(o.get("name", f"obstacle{i}")),
                kind=kind,
                a=a,  # type: ignore[arg-type]
                b=b,  # type: ignore[arg-type]
                radius=_num(o, "radius", where, lo=0.001, hi=1.0),
                known=bool(o.get("known", True)),
            )
        )
    human = None
    if "human" in data:
        h = data["human"]
        where = f"{w}: human"
        human = HumanSpec(
            cuff=str(h.get("cuff", "")),
            direction=_vec(h, "direction", where),  # type: ignore[arg-type]
            along=_num(h, "along", where, 0.5, 0.0, 1.0),
            force=_num(h, "force", where, 10.0, 0.0, 300.0),
            approach=_num(h, "approach", where, 0.3, 0.0, 10.0),
            press_start=_num(h, "press_start", where, 0.5, 0.0, 1e4),
            ramp=_num(h, "ramp", where, 0.2, 0.0, 10.0),
            hold=_num(h, "hold", where, 1.5, 0.0, 1e4),
            follow=bool(h.get("follow", True)),
            moving=bool(h.get("moving", False)),
            start=_vec(h, "start", where) if "start" in h else (0.0, 0.0, 0.0),  # type: ignore[arg-type]
            speed=_num(h, "speed", where, 0.0, 0.0, 5.0),
        )
    target = _vec(data, "target", w) if "target" in data else None
    return Scenario(
        name=name,
        description=str(data.get("description", "")),
        robot=str(data.get("robot", "cora")),
        duration=_num(data, "duration", w, lo=0.01, hi=600.0),
        physics_dt=_num(data, "physics_dt", w, 0.001, 1e-4, 0.001),
        control_rate=_num(data, "control_rate", w, 500.0, 10.0, 10000.0),
        table_height=_num(data, "table_height", w, 0.75, 0.1, 2.0),
        start=tuple(float(x) for x in start),
        target=target,  # type: ignore[arg-type]
        target_time=_num(data, "target_time", w, 0.0, 0.0, 1e4),
        obstacles=tuple(obstacles),
        human=human,
        checks=dict(data.get("checks", {})),
        config={k: dict(v) for k, v in data.get("config", {}).items()},
        source=source,
    )


def available_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    root = resources.files("safetouch") / "sim" / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name (``fig8``) or a TOML file by path.

    ``NAME-no-human`` gives the shipped scenario without its person.
    """
    key = str(name_or_path)
    if key.endswith("-no-human") and key[: -len("-no-human")] in available_scenarios():
        return load_scenario(key[: -len("-no-human")]).without_human()
    if key in available_scenarios():
        text = (resources.files("safetouch") / "sim" / "scenarios" / f"{key}.toml").read_text()
        source = f"{key}.toml"
    else:
        path = Path(key)
        if not path.is_file():
            raise ScenarioError(
                f"unknown scenario {key!r}: not one of {available_scenarios()} and no such file"
            )
        text, source = path.read_text(), path.name
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{source}: invalid TOML: {e}") from e
    return parse_scenario(data, source)
