"""The Ray backend on a local Ray of 2 CPUs gives the rows the process pool gives."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from safetouch.sweep.campaign import SweepOptions, run_sweep


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    """One Ray session for the module (its start-up is slow). Ray is imported here, not at
    collection: its import costs ~1.5 s of CPU in every test worker otherwise."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_rows_equal_process_rows(local_ray: None, tmp_path: Path, tiny_family: Path) -> None:
    family = str(tiny_family)
    rows = {}
    for backend in ("ray", "process"):
        out = tmp_path / backend
        workers = 2 if backend == "ray" else 1  # one spawned process is enough to compare
        opts = SweepOptions(family, 2, out, seed=11, workers=workers, backend=backend, batch_size=1)
        rows[backend] = [{k: v for k, v in r.items() if k != "wall_s"} for r in run_sweep(opts)]
    assert all(r["status"] in ("passed", "failed") for r in rows["ray"]), rows["ray"]
    assert rows["ray"] == rows["process"]
