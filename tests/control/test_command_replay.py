"""The control cycle's speed-ups leave its commands as they were (issues 11, 14, 15).

The commands of fig6, fig8 (CORA, closed form) and panda-elbow (null space) were
recorded with the controller before the cycle was compiled
(``tests/control/command_replay.py``); today's controller, fed the same inputs open
loop, must give them again: bit-identical, or within 1e-12 rad and rad/s.
"""

from __future__ import annotations

import numpy as np
import pytest
from tests.control.command_replay import path, replay


@pytest.mark.parametrize("name", ["fig6", "fig8", "panda-elbow", "bench"])
def test_recorded_commands_are_reproduced(name: str) -> None:
    rec = np.load(path(name))
    q, qd = replay(name, rec)
    assert len(rec["contacts"]) > 100  # the recording holds the press, not only the reach
    np.testing.assert_allclose(q, rec["cmd_q"], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(qd, rec["cmd_qd"], rtol=0.0, atol=1e-12)
    assert np.abs(rec["cmd_qd"]).max() > 0.05  # the arm moved
