"""The simulated board's bridge builds its host side only where bytes are decoded."""

from __future__ import annotations

from safetouch.model.robot import load_robot
from safetouch.sim import skin_bridge
from safetouch.sim.scenario import load_scenario
from safetouch.sim.skin_bridge import SkinBridge, board_calibration
from safetouch.sim.world import build_world


def test_a_board_decoded_elsewhere_fits_no_calibration() -> None:
    scenario = load_scenario("fig6")
    robot = load_robot(scenario.robot)
    world = build_world(robot, scenario)
    seed = 987_654  # a seed no other test calibrates, so the per-process cache is cold
    remote = SkinBridge(robot, world, seed=seed, host=False)
    assert "touch" not in vars(remote) and "decoder" not in vars(remote)
    assert (remote.pad_count, seed) not in skin_bridge._CAL_CACHE
    local = SkinBridge(robot, world, seed=seed)
    assert "touch" in vars(local) and "decoder" in vars(local)
    assert local.touch.calibration is board_calibration(local.pad_count, seed)
