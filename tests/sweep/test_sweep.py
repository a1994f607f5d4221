"""A sweep end to end on a tiny family: files, rows, resume, rerun alone, crash, timeout."""

from __future__ import annotations

import concurrent.futures as cf
import json
import tomllib
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest
from crashing_batch import crashing_batch

from safetouch.cli import main
from safetouch.errors import SweepError
from safetouch.sweep.backends import ProcessBackend, run_batch
from safetouch.sweep.campaign import SweepOptions, run_sweep
from safetouch.sweep.case import PROPERTIES, run_case
from safetouch.sweep.report import write_report


def _comparable(row: dict[str, Any]) -> dict[str, Any]:
    """A row without its wall time; a metric the case did not have (None, as the parquet
    table fills it in for a column other rows have) counts as absent."""
    return {k: v for k, v in row.items() if k != "wall_s" and v is not None}


def test_sweep_end_to_end(
    tmp_path: Path,
    tiny_family: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    out = tmp_path / "sweep"
    family = tiny_family
    args = ["sweep", str(family), "--n", "3", "--seed", "5", "--out", str(out), "--timeout", "120"]
    assert main(args) == 0
    assert "a stop where one is required" in capsys.readouterr().out
    cases = sorted((out / "cases").glob("*.toml"))
    assert [c.stem for c in cases] == ["tiny-00000", "tiny-00001", "tiny-00002"]
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["case"] for r in table] == [c.stem for c in cases]
    assert all(r["status"] in ("passed", "failed") for r in table), table
    for r in table:
        assert set(PROPERTIES) <= set(r) and "peak_contact_force_human_n" in r
        assert r["check_peak_contact_force_human_n"] is not None
    for r, path in zip(table, cases, strict=True):  # an injected pad fault stops the arm
        faults = tomllib.loads(path.read_text())["skin"].get("faults", [])
        if faults:
            assert r["stop_reason"].startswith("skin fault"), r["stop_reason"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cases"] == 3 and summary["family"] == "tiny"
    force = summary["properties"]["prop_force_within_limit"]
    assert force["cases"] == 3 and force["upper_95"] >= 1 - 0.05 ** (1 / 3) - 1e-9
    assert (out / "plots" / "peak_contact_force_human_n.png").stat().st_size > 0
    assert "## Failing cases" in (out / "report.md").read_text()

    # a case reruns alone with `safetouch run` and gives the metrics of its row (its
    # metrics.json is what is compared; the run report's plots, seconds of matplotlib,
    # have their own tests in tests/report)
    monkeypatch.setattr("safetouch.report.files.write_plots", lambda *a, **kw: [])
    assert main(["run", str(cases[1]), "--no-render", "--no-bag", "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "tiny-00001" / "metrics.json").read_text())
    for key in ("peak_contact_force_n", "peak_skin_force_n", "first_unplanned_contact_s"):
        assert metrics[key] == table[1][key]

    # without --resume the folder is refused; --resume runs only what is missing
    with pytest.raises(SweepError, match="--resume"):
        run_sweep(SweepOptions(str(family), 3, out, seed=5))
    log = out / "results.jsonl"
    lines = log.read_text().splitlines()
    log.write_text("\n".join(lines[:2]) + "\n" + lines[2][:20])  # a torn last write
    # The resume is the campaign's bookkeeping, not the pool's (the first sweep ran its
    # cases in a spawned process): its cases run in this process's threads, which spares
    # a second interpreter's start-up and imports, and the rerun case's row must still
    # equal the one the spawned process wrote.
    monkeypatch.setattr(ProcessBackend, "_pool", lambda self, n: cf.ThreadPoolExecutor(n))
    seen: list[str] = []
    rows = run_sweep(
        SweepOptions(str(family), 4, out, seed=5, resume=True),
        lambda row, done, total: seen.append(row["case"]),
    )
    assert [r["case"] for r in rows] == [f"tiny-0000{i}" for i in range(4)]
    assert sorted(seen[2:]) == ["tiny-00002", "tiny-00003"]  # two rows were kept
    assert _comparable(rows[2]) == _comparable(table[2])  # the same seed, the same row
    with pytest.raises(SweepError, match="seed 5, asked for 6"):
        run_sweep(SweepOptions(str(family), 4, out, seed=6, resume=True))


def test_a_crashing_case_is_a_row(tmp_path: Path) -> None:
    paths = [str(tmp_path / f"{name}.toml") for name in ("a", "b", "boom", "c", "d")]
    backend = ProcessBackend(2, crashing_batch)
    rows = [r for batch in backend.run([paths[:2], paths[2:4], paths[4:]], None) for r in batch]
    by_case = {r["case"]: r for r in rows}
    assert sorted(by_case) == ["a", "b", "boom", "c", "d"]
    assert by_case["boom"]["status"] == "crash" and "died" in by_case["boom"]["error"]
    assert all(by_case[c]["passed"] for c in "abcd")


def test_errors_and_timeouts_are_rows(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\nduration = -1\nstart = [0.0]\n')
    (row,) = run_batch([str(bad)], None)
    assert row["status"] == "error" and "duration" in row["error"]
    case = tmp_path / "slow.toml"
    case.write_text(
        'name = "slow"\nduration = 50.0\nstart = [0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0]\n'
    )
    row = run_case(case, timeout_s=0.5)
    assert row["status"] == "timeout" and row["passed"] is False
    summary = write_report([row], tmp_path, {"family": "x"})
    assert summary["properties"]["prop_no_limit_violated"]["violations"] == 1
    assert summary["failing"][0]["rerun"].endswith("slow.toml")


_TIMEOUTS_EVERYWHERE = """
import json, sys
from pathlib import Path
from safetouch.sweep.case import run_case
slow, short = sys.argv[1], sys.argv[2]
# the first alarm would land in the imports, the next ones all over a case's first second
rows = [run_case(slow, timeout_s=t) for t in (1e-4, 0.05, 0.15, 0.3, 0.45, 0.6, 0.75, 0.9)]
rows.append(run_case(short, timeout_s=120.0))
print(json.dumps([(r["status"], r["error"]) for r in rows]))
"""


def test_a_timeout_anywhere_is_a_timeout_and_the_process_runs_on(tmp_path: Path) -> None:
    """A fresh process (as a sweep's worker): alarms that fall in its first imports, in
    the controller's reset, inside compiled kernels... each is that case's ``timeout``
    row; none is swallowed, none leaves a half-imported module behind (every later case of
    the process failed on a half-initialised numba once), and a case after them runs."""
    import subprocess
    import sys

    start = "start = [0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0]\n"
    slow, short = tmp_path / "slow.toml", tmp_path / "short.toml"
    slow.write_text('name = "slow"\nduration = 50.0\n' + start)
    short.write_text('name = "short"\nduration = 0.05\n' + start)
    proc = subprocess.run(
        [sys.executable, "-c", _TIMEOUTS_EVERYWHERE, str(slow), str(short)],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout.splitlines()[-1])
    assert [status for status, _ in rows[:-1]] == ["timeout"] * 8, rows
    assert rows[-1][0] in ("passed", "failed"), rows[-1]
