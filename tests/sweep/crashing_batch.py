"""A batch function whose worker process dies on a case named like 'boom' (for
test_sweep): a module of its own, so that the pool's spawned processes import only this,
not the test module's imports (the CLI, pyarrow, the report), to unpickle it."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def crashing_batch(paths: Sequence[str], timeout_s: float | None) -> list[dict[str, Any]]:
    """run_batch, but the worker process dies on a case named like 'boom'."""
    if any("boom" in p for p in paths):
        os._exit(3)
    return [{"case": Path(p).stem, "status": "passed", "passed": True} for p in paths]
