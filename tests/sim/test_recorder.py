"""The cycle recorder copies each cycle's sample into its row, compiled or not."""

from __future__ import annotations

import numpy as np
import pytest

from safetouch.sim import load_scenario
from safetouch.sim.cycle_record import CycleRecorder, CycleSample
from safetouch.sim.runner import Simulation

FIELDS = ("t", "q", "q_cmd", "hand", "arm_angle", "skin_force", "contact_force", "clearance")
FIELDS += ("human", "qpos", "mocap", "qd", "tau", "qd_cmd", "unplanned")


def _check_row(rec: CycleRecorder, k: int, s: CycleSample) -> None:
    for name in FIELDS:
        got, want = getattr(rec, name)[k], getattr(s, name)
        want = np.full(np.shape(got), np.nan) if want is None else np.asarray(want, float)
        np.testing.assert_array_equal(got, want, err_msg=name)
    np.testing.assert_array_equal(rec.body_force[k], s.body_force)
    np.testing.assert_array_equal(rec.residual[k], s.residual)
    assert rec.mode[k] == s.mode


def test_rows_are_the_samples_compiled_and_row_by_row() -> None:
    sim = Simulation(load_scenario("fig8"))
    rec = CycleRecorder.of(sim, 3)
    samples = [sim.cycle() for _ in range(3)]
    # the samples' arrays are MjData's own (the next cycle overwrites them): copies
    samples = [
        s._replace(qpos=s.qpos.copy(), mocap=s.mocap.copy(), hand=s.hand.copy()) for s in samples
    ]
    rec.add_cycle(samples[0], sim.cuff_index)
    assert rec._record_row is not None  # the compiled copy
    # a part numba is not compiled for (a list, as a hardware robot might give): the
    # recorder falls back to numpy's row assignments, for good
    odd = samples[1]._replace(q=samples[1].q.tolist(), tau=None)
    rec.add_cycle(odd, sim.cuff_index)
    assert rec._record_row is None
    rec.add_cycle(samples[2], sim.cuff_index)
    for k, s in enumerate((samples[0], odd, samples[2])):
        _check_row(rec, k, s)
    assert np.isnan(rec.tau[1]).all()  # no torque measured
    with pytest.raises(IndexError, match="full"):
        rec.add_cycle(samples[2], sim.cuff_index)


def test_a_part_of_the_wrong_length_is_refused() -> None:
    sim = Simulation(load_scenario("fig8"))
    rec = CycleRecorder.of(sim, 2)
    s = sim.cycle()
    with pytest.raises(ValueError):
        rec.add_cycle(s._replace(q=s.q[:-1]), sim.cuff_index)
