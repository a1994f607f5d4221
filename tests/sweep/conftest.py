"""A tiny sweep family for the tests: cheap cases."""

from __future__ import annotations

from pathlib import Path

import pytest

#: A family of short presses on cora, no target (no reference run): cheap cases.
TINY = """
name = "tiny"
kind = "press"
duration = [0.3, 0.35]
[[setups]]
robot = "cora"
start = [0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0]
start_spread = 0.05
[target]
share = 0.0
[obstacles]
count = [0, 1]
[person]
approach = [0.05, 0.08]
delay = [0.0, 0.02]
ramp = [0.03, 0.05]
hold = [0.05, 0.1]
[skin]
fault_share = 0.5
fault_time = [0.0, 0.1]
[checks]
peak_contact_force_human_n = { max = 280.0 }
"""


@pytest.fixture
def tiny_family(tmp_path: Path) -> Path:
    """A family file of short presses on cora (no target: no reference run)."""
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path
