"""Compiled (numba) copy of one control cycle into the run's recording
(:class:`~safetouch.sim.cycle_record.CycleRecorder`): row k of each recorded array at once.

``rows[i][k, :] = parts[i]`` for every recorded vector and ``columns[j][k] = x_j`` for
the three recorded numbers — what a row assignment per array did, in one call instead of
one numpy call each. A part whose length is not its row's is refused (ValueError), as
numpy's assignment refuses it.
"""

from __future__ import annotations

import numpy as np

from safetouch.jit import kernel, warm_up_hook


@kernel
def record_row(
    k: int,
    rows: tuple[np.ndarray, ...],
    parts: tuple[np.ndarray, ...],
    columns: tuple[np.ndarray, ...],
    a: float,
    b: float,
    c: float,
) -> None:
    """Row ``k`` of each array of ``rows`` (R arrays (C, w_i)) := ``parts`` (R vectors
    (w_i,)); element ``k`` of the three ``columns`` ((C,) each) := ``a``, ``b``, ``c``.
    ``k`` must be a row of every array (the caller checks it)."""
    for i in range(len(rows)):
        row, part = rows[i], parts[i]
        if part.shape[0] != row.shape[1]:
            raise ValueError("a recorded vector's length is not its row's")
        for j in range(part.shape[0]):
            row[k, j] = part[j]
    columns[0][k] = a
    columns[1][k] = b
    columns[2][k] = c


ROWS = 13
"""How many vectors a cycle records (q, q_cmd, hand, skin_force, clearance, human, qpos,
mocap, body_force, residual, qd, tau, qd_cmd)."""


@warm_up_hook
def _warm_up() -> None:
    """Compile (or load from the cache) for the argument types the recorder passes."""
    row, part, column = np.zeros((1, 1)), np.zeros(1), np.zeros(1)
    record_row(0, (row,) * ROWS, (part,) * ROWS, (column,) * 3, 0.0, 0.0, 0.0)
