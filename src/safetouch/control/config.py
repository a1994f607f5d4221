"""Controller configuration: documented defaults, TOML loading, validated ranges.

Every field has a unit and an allowed range (``_f(default, lo, hi, unit, doc)``); a
TOML file may set any subset, and anything unknown or out of range is an error naming
the field: ``control.toml: elbow.deadband: 80.0 N is outside [0, 20] N``. The shipped
``safetouch/control/default.toml`` lists every field with its meaning (and a test keeps
it equal to these defaults). See ``docs/control.md`` for the time-scale conditions the
loader also checks.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from safetouch.control.power_force_limit import BODY_REGIONS
from safetouch.errors import ConfigError

#: ISO/TS 15066 table A.2, maximum permissible quasi-static contact force by body region
#: (N) — *widely cited, verify against the standard*; transient contact ≈ 2×. The F_qs
#: column of :data:`~safetouch.control.power_force_limit.BODY_REGIONS` (Annex A).
ISO_TS_15066_QUASI_STATIC_N: dict[str, float] = {
    name: region.force_quasi_static_n for name, region in BODY_REGIONS.items()
}

#: A stop threshold must stay at or below this share of the region's ISO limit.
ISO_SHARE_MAX = 0.5


def _f(default: float, lo: float, hi: float, unit: str, doc: str) -> Any:
    return field(default=default, metadata={"lo": lo, "hi": hi, "unit": unit, "doc": doc})


def _setting(default: bool | str, doc: str) -> Any:
    """A setting without a range (a switch or a name): its default and its meaning."""
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class CycleConfig:
    """Fixed-rate cycle."""

    rate_hz: float = _f(1000.0, 10.0, 10000.0, "Hz", "control rate")
    joint_speed_share: float = _f(
        0.3, 0.05, 1.0, "1", "task motion is slowed to keep joints below this share of v_max"
    )

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class AttractorConfig:
    """Goal motion of the hand: heading and speed dynamics (Iossifidis & Schöner)."""

    lambda_target: float = _f(15.0, 0.1, 500.0, "1/s", "heading relaxation to the target")
    beta1: float = _f(60.0, 0.0, 5000.0, "1/s", "obstacle repulsion strength at contact")
    beta2: float = _f(0.05, 1e-3, 2.0, "m", "decay distance of the repulsion strength")
    delta_theta: float = _f(
        0.3, 0.0, 1.5, "rad", "angular width Δθ of the obstacle sensor in the range σ"
    )
    hand_radius: float = _f(0.05, 1e-3, 0.5, "m", "the robot's size R in the range σ: the hand")
    speed_max: float = _f(0.25, 0.01, 2.0, "m/s", "hand speed limit")
    speed_gain: float = _f(3.0, 0.1, 100.0, "1/s", "desired speed per metre to the target")
    lambda_speed: float = _f(40.0, 0.1, 1000.0, "1/s", "speed relaxation")
    accel_max: float = _f(1.0, 0.01, 20.0, "m/s²", "limit on the speed's rate of change")
    obstacle_margin: float = _f(0.03, 0.0, 0.5, "m", "the hand never enters radius + this")
    barrier_gain: float = _f(0.5, 0.01, 1.0, "1", "share of the gap that one step may close")
    tracking_allowance: float = _f(
        0.005, 0.0, 0.1, "m", "extra margin for the joints lagging the hand's intent"
    )
    rotation_gain: float = _f(3.0, 0.1, 100.0, "1/s", "hand orientation relaxation")
    rotation_speed_max: float = _f(1.0, 0.01, 10.0, "rad/s", "hand angular speed limit")
    arrive_tolerance: float = _f(2e-4, 1e-6, 0.05, "m", "target reached below this distance")


@dataclass(frozen=True)
class ElbowConfig:
    """Elbow self-motion: the arm angle α as a behavioural variable."""

    lambda_preferred: float = _f(2.0, 0.0, 100.0, "1/s", "attraction of α to the preferred α")
    admittance: float = _f(0.03, 0.0, 1.0, "m/(N·s)", "elbow speed per newton of tangential force")
    deadband: float = _f(1.0, 0.0, 20.0, "N", "tangential forces below this are ignored")
    rate_max: float = _f(1.5, 0.01, 10.0, "rad/s", "|α̇| limit")
    accel_max: float = _f(4.0, 0.01, 100.0, "rad/s²", "|α̈| limit (joints must follow)")
    repel_strength: float = _f(3.0, 0.0, 100.0, "rad/s", "repulsion from a forbidden sector's edge")
    repel_range: float = _f(0.15, 1e-3, 1.0, "rad", "range of that repulsion")
    boundary_margin: float = _f(0.03, 0.0, 0.5, "rad", "α stays this far inside its interval")
    interval_period: float = _f(0.02, 0.0, 1.0, "s", "period of recomputing feasible α")
    obstacle_margin: float = _f(0.05, 0.0, 0.5, "m", "arm clearance from known obstacles")
    preferred_shift: float = _f(
        0.0, -math.pi, math.pi, "rad", "preferred α at start: the start's α plus this"
    )


TRUNK_IN_REACH = ("orthogonal", "toward", "hold")
"""What the trunk does for a target the arm reaches from the current trunk angle
(paper §2.3.3): turn the shoulder orthogonal to the target direction (the grasping
posture), toward it (as for a target beyond reach), or hold."""


@dataclass(frozen=True)
class TrunkConfig:
    """The trunk rule of the paper's §2.3.3: the first prefix joint aims the shoulder."""

    enabled: bool = _setting(False, "turn the trunk by the rule (false: hold the trunk)")
    in_reach: str = _setting(
        "orthogonal", "target within reach: orthogonal, toward or hold (beyond: toward)"
    )
    gain: float = _f(1.0, 0.1, 50.0, "1/s", "trunk rate per radian of error")
    rate_max: float = _f(0.4, 0.01, 5.0, "rad/s", "|trunk rate| limit")
    accel_max: float = _f(0.5, 0.01, 50.0, "rad/s²", "|trunk acceleration| limit")
    limit_margin: float = _f(0.05, 0.0, 0.5, "rad", "the aim stays this far inside the limits")


@dataclass(frozen=True)
class ShoulderConfig:
    """The shoulder elevation γ (second prefix joint, ``cora9``; paper §2.3.3: "utilized
    to satisfy additional constraints, like the avoidance of undesired configurations")."""

    enabled: bool = _setting(False, "move the shoulder elevation by the rule (false: hold)")
    high_share: float = _f(
        0.6, 0.0, 1.0, "1", "a target above the shoulder lifts it by this share of its elevation"
    )
    elbow_min_z: float = _f(
        0.25, -5.0, 5.0, "m", "the shoulder lifts the elbow point above this height (base z)"
    )
    gain: float = _f(2.0, 0.1, 50.0, "1/s", "elevation rate per radian of error")
    rate_max: float = _f(0.15, 0.01, 5.0, "rad/s", "|elevation rate| limit")
    accel_max: float = _f(0.3, 0.01, 50.0, "rad/s²", "|elevation acceleration| limit")
    limit_margin: float = _f(0.02, 0.0, 0.5, "rad", "the aim stays this far inside the limits")


@dataclass(frozen=True)
class GuidingConfig:
    """Hand guiding by admittance from forearm contacts."""

    mass: float = _f(2.0, 0.05, 100.0, "kg", "virtual mass")
    damping: float = _f(40.0, 0.1, 5000.0, "N·s/m", "virtual damping")
    deadband: float = _f(2.0, 0.0, 20.0, "N", "forces below this are ignored")
    force_max: float = _f(40.0, 1.0, 200.0, "N", "force saturation")
    speed_max: float = _f(0.25, 0.01, 2.0, "m/s", "hand speed limit while guiding")
    release_time: float = _f(0.2, 0.0, 5.0, "s", "time without force that ends guiding")
    resume_task: bool = _setting(
        False, "after release: false = hold the new pose, true = resume the task"
    )


@dataclass(frozen=True)
class SafetyConfig:
    """Protective stop (IEC 60204-1 category 2: controlled stop, standstill held)."""

    stop_force: float = _f(50.0, 1.0, 200.0, "N", "a contact above this stops the arm")
    body_region: str = _setting(
        "hand", "ISO/TS 15066 region stop_force protects (people touch with the hand)"
    )
    rise_rate_stop: float = _f(1500.0, 10.0, 1e6, "N/s", "a force rising faster is a collision")
    rise_force_min: float = _f(8.0, 0.0, 200.0, "N", "rises below this force are ignored")
    rise_window: float = _f(0.02, 0.001, 0.5, "s", "window over which the rise rate is measured")
    moving_link_speed: float = _f(0.35, 0.01, 5.0, "m/s", "touch on a link faster than this")
    moving_touch_force: float = _f(8.0, 0.0, 200.0, "N", "…with at least this force stops")
    skin_period: float = _f(0.001, 1e-5, 1.0, "s", "nominal skin frame period")
    watchdog_periods: float = _f(3.0, 1.0, 100.0, "1", "stop when frames are this many late")
    stop_time: float = _f(0.5, 0.01, 10.0, "s", "bound on the time to standstill")
    tracking_error_max: float = _f(0.2, 1e-3, 10.0, "rad", "measured vs commanded joint error")
    resume_hold_time: float = _f(0.0, 0.0, 60.0, "s", "0: explicit resume only; else auto")
    release_force: float = _f(1.0, 0.0, 50.0, "N", "contacts below this count as released")


#: Shipped whole-arm collision thresholds (N·m per joint), calibrated in simulation by
#: ``safetouch.control.collision.calibrate_from_runs`` (docs/safety.md): fig6/fig7/fig8-
#: like free motions and randomized free reaches with a ±10 % model error.
DEFAULT_COLLISION_THRESHOLDS: dict[str, tuple[float, ...]] = {
    "cora": (1.36, 3.41, 2.78, 3.59, 3.39, 4.03, 2.65, 3.14),
    "iiwa14": (2.59, 3.58, 3.75, 2.78, 3.63, 2.5, 2.81),
}

REACTIONS = ("stop", "retreat")
"""Reactions to a whole-arm collision: a category-1 stop, or that stop and a retreat."""


@dataclass(frozen=True)
class CollisionConfig:
    """Whole-arm collisions from the joint torques (momentum observer, issue 11)."""

    enabled: bool = _setting(True, "watch the joint torques (needs JointState.tau)")
    observer_gain: float = _f(50.0, 1.0, 1000.0, "1/s", "K_O: bandwidth of the residual")
    model_error: float = _f(
        0.1, 0.0, 0.45, "1", "the controller's model: masses and COMs off by up to this share"
    )
    model_seed: float = _f(0.0, 0.0, 1e9, "1", "seed of that model error (an integer)")
    skin_compensation: bool = _setting(
        True, "subtract the skin's measured contacts (J_cᵀ F) from the residual"
    )
    skin_uncertainty: float = _f(
        0.5, 0.0, 5.0, "1", "the thresholds widen by this share of the skin-explained torque"
    )
    skin_friction: float = _f(
        0.5, 0.0, 2.0, "1", "tangential force the skin cannot read, as a share of the normal"
    )
    skin_latency: float = _f(
        0.004, 0.0, 0.05, "s", "the skin's contacts arrive this late: the residual waits for them"
    )
    reaction: str = _setting(
        "retreat", "stop = category-1 stop; retreat = that stop, then back off"
    )
    retreat_distance: float = _f(0.03, 0.0, 0.2, "m", "reflex retreat along the contact force")
    retreat_time: float = _f(0.2, 0.02, 2.0, "s", "duration of that retreat")
    clamp_release: bool = _setting(True, "yield to a contact that persists after the stop")
    clamp_wait: float = _f(
        0.05, 0.0, 2.0, "s", "standstill time before a persisting contact yields"
    )
    admittance_gain: float = _f(
        0.05, 0.0, 10.0, "rad/(N·m·s)", "clamp release: joint speed per N·m of residual"
    )
    admittance_speed_max: float = _f(0.3, 0.01, 5.0, "rad/s", "clamp release joint speed cap")
    release_fraction: float = _f(
        0.5, 0.05, 1.0, "1", "the clamp is released once every |r| < this × threshold"
    )
    thresholds: dict[str, tuple[float, ...]] = field(
        default_factory=lambda: dict(DEFAULT_COLLISION_THRESHOLDS),
        metadata={"doc": "per robot name, per joint threshold (N·m)", "table": True},
    )

    def thresholds_for(self, robot: str) -> tuple[float, ...] | None:
        """The thresholds of robot ``robot`` (N·m per joint), or None (not calibrated)."""
        return self.thresholds.get(robot)


@dataclass(frozen=True)
class PflConfig:
    """Power and force limiting (ISO/TS 15066 Annex A): link speed caps."""

    enabled: bool = _setting(True, "cap each link point's speed")
    body_region: str = _setting("hand", "ISO/TS 15066 region a link may meet, by default")
    update_period: float = _f(0.01, 0.0, 1.0, "s", "period of recomputing the caps")
    links: dict[str, str] = field(
        default_factory=dict,
        metadata={"doc": "per link name, the body region it may meet", "table": True},
    )


@dataclass(frozen=True)
class ControllerConfig:
    """All controller settings (SI units, radians)."""

    cycle: CycleConfig = field(default_factory=CycleConfig)
    attractor: AttractorConfig = field(default_factory=AttractorConfig)
    elbow: ElbowConfig = field(default_factory=ElbowConfig)
    guiding: GuidingConfig = field(default_factory=GuidingConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    pfl: PflConfig = field(default_factory=PflConfig)
    trunk: TrunkConfig = field(default_factory=TrunkConfig)
    shoulder: ShoulderConfig = field(default_factory=ShoulderConfig)
    #: per-cuff overrides of safety.stop_force / safety.body_region
    regions: dict[str, dict[str, Any]] = field(default_factory=dict)

    def stop_force_for(self, cuff: str) -> float:
        """Stop threshold (N) of a cuff."""
        return float(self.regions.get(cuff, {}).get("stop_force", self.safety.stop_force))

    def with_changes(self, **sections: dict[str, Any]) -> ControllerConfig:
        """A copy with some fields of some sections replaced, validated."""
        data = to_dict(self)
        for name, changes in sections.items():
            data.setdefault(name, {}).update(changes)
        return parse_config(data, "<with_changes>")


_SECTIONS: dict[str, type] = {
    "cycle": CycleConfig,
    "attractor": AttractorConfig,
    "elbow": ElbowConfig,
    "guiding": GuidingConfig,
    "safety": SafetyConfig,
    "collision": CollisionConfig,
    "pfl": PflConfig,
    "trunk": TrunkConfig,
    "shoulder": ShoulderConfig,
}


def _section(cls: type, raw: Any, path: str, source: str) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: {path}: expected a table")
    known = {f.name: f for f in dataclasses.fields(cls)}
    for key in raw:
        if key not in known:
            raise ConfigError(f"{source}: {path}.{key}: unknown field (known: {sorted(known)})")
    values: dict[str, Any] = {}
    for name, f in known.items():
        if name not in raw:
            continue
        v = raw[name]
        where = f"{source}: {path}.{name}"
        if f.metadata.get("table"):
            if not isinstance(v, dict):
                raise ConfigError(f"{where}: expected a table")
            values[name] = dict(v)  # checked by the section's own rules
            continue
        if isinstance(f.default, bool):
            if not isinstance(v, bool):
                raise ConfigError(f"{where}: expected true or false, got {v!r}")
        elif isinstance(f.default, str):
            if not isinstance(v, str):
                raise ConfigError(f"{where}: expected a string, got {v!r}")
        else:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"{where}: expected a finite number, got {v!r}")
            lo, hi, unit = f.metadata["lo"], f.metadata["hi"], f.metadata["unit"]
            if not lo <= v <= hi:
                raise ConfigError(f"{where}: {v} {unit} is outside [{lo}, {hi}] {unit}")
            v = float(v)
        values[name] = v
    return cls(**values)


def _check_region(source: str, path: str, force: float, region: str) -> None:
    if region not in ISO_TS_15066_QUASI_STATIC_N:
        raise ConfigError(
            f"{source}: {path}.body_region: unknown region {region!r} "
            f"(one of {sorted(ISO_TS_15066_QUASI_STATIC_N)})"
        )
    iso = ISO_TS_15066_QUASI_STATIC_N[region]
    if force > ISO_SHARE_MAX * iso:
        raise ConfigError(
            f"{source}: {path}.stop_force: {force} N is not well below the ISO/TS 15066 "
            f"limit for {region} ({iso} N); at most {ISO_SHARE_MAX * iso:g} N"
        )


def _check_collision(c: CollisionConfig, source: str) -> CollisionConfig:
    """The collision section's own rules; the thresholds as tuples of floats."""
    if c.reaction not in REACTIONS:
        raise ConfigError(
            f"{source}: collision.reaction: {c.reaction!r} is not one of {list(REACTIONS)}"
        )
    if c.model_seed != int(c.model_seed):
        raise ConfigError(f"{source}: collision.model_seed: {c.model_seed} is not an integer")
    table: dict[str, tuple[float, ...]] = {}
    for robot, values in c.thresholds.items():
        where = f"{source}: collision.thresholds.{robot}"
        if not isinstance(values, list | tuple) or not values:
            raise ConfigError(f"{where}: expected a list of per-joint thresholds (N·m)")
        for i, v in enumerate(values):
            ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            if not ok or not 0.0 < v <= 1000.0:
                raise ConfigError(f"{where}[{i}]: {v!r} N·m must be a number in (0, 1000]")
        table[robot] = tuple(float(v) for v in values)
    return dataclasses.replace(c, thresholds=table)


def _check_pfl(p: PflConfig, source: str) -> None:
    """Every body region of the PFL section is one of ISO/TS 15066's."""
    for where, region in [("pfl.body_region", p.body_region)] + [
        (f"pfl.links.{k}", v) for k, v in p.links.items()
    ]:
        if region not in ISO_TS_15066_QUASI_STATIC_N:
            raise ConfigError(
                f"{source}: {where}: unknown region {region!r} "
                f"(one of {sorted(ISO_TS_15066_QUASI_STATIC_N)})"
            )


def parse_config(data: dict[str, Any], source: str = "<memory>") -> ControllerConfig:
    """Validate a parsed TOML table into a :class:`ControllerConfig`.

    Raises:
        ConfigError: an unknown section or field, a wrong type, a value out of range, a
            stop threshold not well below ISO/TS 15066, or a violated time-scale condition.
    """
    known = {*_SECTIONS, "regions"}
    for key in data:
        if key not in known:
            raise ConfigError(f"{source}: {key}: unknown section (known: {sorted(known)})")
    parts = {
        name: _section(cls, data.get(name, {}), name, source) for name, cls in _SECTIONS.items()
    }
    regions_raw = data.get("regions", {})
    if not isinstance(regions_raw, dict):
        raise ConfigError(f"{source}: regions: expected a table of cuff tables")
    regions: dict[str, dict[str, Any]] = {}
    for cuff, entry in regions_raw.items():
        p = f"regions.{cuff}"
        if not isinstance(entry, dict) or set(entry) - {"stop_force", "body_region"}:
            raise ConfigError(f"{source}: {p}: expected {{stop_force, body_region}}")
        force = entry.get("stop_force", parts["safety"].stop_force)
        if isinstance(force, bool) or not isinstance(force, int | float) or not 1 <= force <= 200:
            raise ConfigError(f"{source}: {p}.stop_force: expected a number in [1, 200] N")
        region = entry.get("body_region", parts["safety"].body_region)
        _check_region(source, p, float(force), str(region))
        regions[cuff] = {"stop_force": float(force), "body_region": str(region)}
    s = parts["safety"]
    _check_region(source, "safety", s.stop_force, s.body_region)
    parts["collision"] = _check_collision(parts["collision"], source)
    _check_pfl(parts["pfl"], source)
    if parts["trunk"].in_reach not in TRUNK_IN_REACH:
        raise ConfigError(
            f"{source}: trunk.in_reach: {parts['trunk'].in_reach!r} is not one of "
            f"{list(TRUNK_IN_REACH)}"
        )
    cfg = ControllerConfig(regions=regions, **parts)
    check_time_scales(cfg, source)
    return cfg


def check_time_scales(cfg: ControllerConfig, source: str = "<memory>") -> None:
    """The time-scale conditions of the attractor dynamics (see ``docs/control.md``).

    1. Every relaxation is resolved by the cycle: λ·dt ≤ 0.2 for the heading, speed,
       orientation, elbow and admittance (D/M) rates (forward Euler stays monotone).
    2. Obstacles act faster than the target: β₁ ≥ 2 λ_target, so a repellor wins over
       the attractor near an obstacle.
    3. The heading relaxes faster than the scene changes: the hand travels at most
       ``speed_max / λ_target`` while the heading relaxes, which must not exceed the
       obstacle decay distance β₂ (λ_target ≥ speed_max / β₂).
    4. The heading tracks the target direction while the hand closes in: near the
       target the direction to it turns at up to ``speed_gain`` rad/s, so
       λ_target ≥ 2·speed_gain (otherwise the hand can orbit the target).
    """
    dt = cfg.cycle.dt
    a, e, g = cfg.attractor, cfg.elbow, cfg.guiding
    rates = {
        "attractor.lambda_target": a.lambda_target,
        "attractor.lambda_speed": a.lambda_speed,
        "attractor.rotation_gain": a.rotation_gain,
        "elbow.lambda_preferred": e.lambda_preferred,
        "guiding.damping/guiding.mass": g.damping / g.mass,
    }
    for name, lam in rates.items():
        if lam * dt > 0.2:
            raise ConfigError(
                f"{source}: {name}: {lam:g} 1/s is too fast for the {cfg.cycle.rate_hz:g} Hz "
                f"cycle (λ·dt = {lam * dt:.3g} > 0.2)"
            )
    if a.beta1 > 0 and a.beta1 < 2 * a.lambda_target:
        raise ConfigError(
            f"{source}: attractor.beta1: obstacles must act faster than the target "
            f"(β₁ = {a.beta1:g} < 2·λ_target = {2 * a.lambda_target:g} 1/s)"
        )
    if a.lambda_target < a.speed_max / a.beta2:
        raise ConfigError(
            f"{source}: attractor.lambda_target: the heading must relax faster than the "
            f"scene changes (λ_target = {a.lambda_target:g} < speed_max/β₂ = "
            f"{a.speed_max / a.beta2:g} 1/s)"
        )

    if a.lambda_target < 2 * a.speed_gain:
        raise ConfigError(
            f"{source}: attractor.lambda_target: the heading must track the target "
            f"(λ_target = {a.lambda_target:g} < 2·speed_gain = {2 * a.speed_gain:g} 1/s)"
        )


def load_config(path: str | Path | None = None) -> ControllerConfig:
    """Load a controller TOML file; ``None`` gives the defaults.

    Raises:
        ConfigError: unreadable file, invalid TOML or an invalid value (names the field).
    """
    if path is None:
        return ControllerConfig()
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise ConfigError(f"{path}: cannot read ({e.strerror})") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path.name}: invalid TOML: {e}") from e
    return parse_config(data, path.name)


def to_dict(cfg: ControllerConfig) -> dict[str, Any]:
    """The configuration as plain TOML-able tables."""
    out: dict[str, Any] = {name: dataclasses.asdict(getattr(cfg, name)) for name in _SECTIONS}
    out["collision"]["thresholds"] = {k: list(v) for k, v in cfg.collision.thresholds.items()}
    out["regions"] = {k: dict(v) for k, v in cfg.regions.items()}
    return out
