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


def test_pending_samples_give_the_bytes_of_one_frame_per_step() -> None:
    """The bridge computes its pending samples' frames in one call per control period
    (the runner's flush): the byte stream the host reads equals a twin's that computes
    each frame at its physics step (the path of one kernel call per sample), through a
    press and a fault injected mid-run."""
    import numpy as np

    from safetouch.sim.runner import Simulation
    from safetouch.skin.pad_model import PadFault

    sim = Simulation(load_scenario("fig8"), seed=3)
    bridge = sim.skin
    twin = SkinBridge(sim.robot, sim.world, seed=3, host=False)
    sense, take = bridge.sense, bridge.decoder.take
    got: list[bytes] = []

    def both(data: object) -> None:
        sense(data)  # type: ignore[arg-type]
        twin.sense(data)  # type: ignore[arg-type]
        twin.flush()

    bridge.sense = both  # type: ignore[method-assign]
    bridge.decoder.take = lambda data: (got.append(bytes(data)), take(data))[1]  # type: ignore[method-assign]
    want: list[bytes] = []
    touched = 0
    for k in range(450):  # 0.9 s: the press starts at 0.6 s
        if k == 400:
            for b in (bridge, twin):
                b.inject_fault(5, PadFault.parse("stuck:x"))
        sim.cycle()
        want.append(twin.take_bytes())
        touched += bool(sim.contacts)
    assert touched > 10
    assert b"".join(got[1:]) == b"".join(want[:-1])  # read() decodes the previous cycle's
    assert np.any(twin.skin._s.stuck_value[5] >= 0)


def test_the_record_after_the_next_command_is_the_record_of_each_cycle() -> None:
    """run_scenario records each cycle once the next cycle's command is sent (on a robot,
    out of the read → write span): its recording equals a twin's that records each cycle
    as it returns, through the press and its skin contacts."""
    import dataclasses

    import numpy as np

    from safetouch.sim.cycle_record import CycleRecorder
    from safetouch.sim.runner import Simulation, run_scenario

    scenario = dataclasses.replace(load_scenario("fig8"), duration=0.9)  # the press: 0.6 s on
    got = run_scenario(scenario, seed=2)
    twin = Simulation(scenario, seed=2)
    rec = CycleRecorder.of(twin, len(got.t))
    for _ in range(len(got.t)):
        rec.add_cycle(twin.cycle(), twin.cuff_index)
    want = rec.recording(twin, 0.0, dict(twin.wall))
    assert len(got.skin_contacts) > 10
    for name in ("t", "q", "q_cmd", "qd", "qd_cmd", "tau", "hand", "skin_force", "qpos"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    np.testing.assert_array_equal(got.skin_contacts, want.skin_contacts)
    np.testing.assert_array_equal(got.mocap, want.mocap)
    assert (got.residual is None) == (want.residual is None)
    if got.residual is not None:
        np.testing.assert_array_equal(got.residual, want.residual)
    assert list(got.mode) == list(want.mode) and got.events == want.events


def test_the_board_builds_its_compiled_calls_before_the_first_sample() -> None:
    """The bridge's first sense and read call what its constructor built (a compiled
    entry point built in the first cycle was a ~30 ms stall in a 1 kHz loop)."""
    scenario = load_scenario("fig6")
    robot = load_robot(scenario.robot)
    bridge = SkinBridge(robot, build_world(robot, scenario), seed=1)
    built = bridge.skin._frames, bridge.host._read
    assert built[0] is not None
    import mujoco

    data = mujoco.MjData(bridge.world.model)
    for _ in range(3):
        mujoco.mj_step(bridge.world.model, data)
        bridge.sense(data)
    bridge.read()
    assert (bridge.skin._frames, bridge.host._read) == built
