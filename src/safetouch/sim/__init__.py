"""Closed-loop MuJoCo simulation of the robot, its skin and a scripted person (paper §3)."""

from safetouch.sim.metrics import compute_metrics, evaluate_checks
from safetouch.sim.recording import ObstacleInfo, Recording
from safetouch.sim.runner import SimulationWarning, run_scenario
from safetouch.sim.scenario import (
    HumanSpec,
    ObstacleSpec,
    Scenario,
    ScenarioError,
    available_scenarios,
    load_scenario,
    parse_scenario,
)

__all__ = [
    "HumanSpec",
    "ObstacleInfo",
    "ObstacleSpec",
    "Recording",
    "Scenario",
    "ScenarioError",
    "SimulationWarning",
    "available_scenarios",
    "compute_metrics",
    "evaluate_checks",
    "load_scenario",
    "parse_scenario",
    "run_scenario",
]
