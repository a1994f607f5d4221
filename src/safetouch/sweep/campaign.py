"""A validation campaign: sample a family's cases, run them, keep every row.

Layout of the output folder ``DIR``:

- ``sweep.json``: the family, seed and number of cases (a resumed sweep must match);
- ``cases/ID.toml``: every case, an ordinary scenario file (``safetouch run`` reruns it);
- ``results.jsonl``: one row per finished case, appended and flushed case by case;
- ``results.parquet``: the same rows as a table (pyarrow), rewritten as the sweep ends
  or is interrupted;
- ``summary.json``, ``report.md``, ``plots/``: see :mod:`safetouch.sweep.report`.

``resume`` continues a sweep in ``DIR``: the cases with a row are not run again.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from safetouch.errors import SweepError
from safetouch.sweep.backends import Row, batches, make_backend
from safetouch.sweep.family import case_id, load_family, sample_case
from safetouch.sweep.toml_out import dumps

#: Called after every finished case: (its row, cases done, cases in the sweep).
OnRow = Callable[[Row, int, int], None]


@dataclass(frozen=True)
class SweepOptions:
    """What ``safetouch sweep`` was asked (its options; units s)."""

    family: str
    n: int
    out: Path
    seed: int = 0
    workers: int = 1
    backend: str = "process"
    ray_address: str | None = None
    resume: bool = False
    timeout_s: float | None = 300.0
    batch_size: int | None = None


def _manifest(opts: SweepOptions, family_name: str) -> dict[str, Any]:
    return {"family": family_name, "family_source": opts.family, "seed": opts.seed, "n": opts.n}


def write_cases(opts: SweepOptions) -> list[Path]:
    """Sample the family's ``n`` cases into ``out/cases`` and write ``sweep.json``.

    Raises:
        SweepError: ``out`` holds results and ``resume`` is off, or holds another sweep
            (a different family or seed).
    """
    family = load_family(opts.family)
    out = Path(opts.out)
    if opts.n < 1:
        raise SweepError(f"--n {opts.n}: a sweep needs at least one case")
    manifest_path = out / "sweep.json"
    if (out / "results.jsonl").exists() and not opts.resume:
        raise SweepError(f"{out} holds a sweep already: --resume to continue it, or another --out")
    if opts.resume and manifest_path.exists():
        old = json.loads(manifest_path.read_text())
        for key in ("family", "seed"):
            if old.get(key) != _manifest(opts, family.name)[key]:
                raise SweepError(
                    f"{out}: --resume of a sweep with {key} {old.get(key)!r}, "
                    f"asked for {_manifest(opts, family.name)[key]!r}"
                )
    cases = out / "cases"
    cases.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(opts.n):
        path = cases / f"{case_id(family.name, i)}.toml"
        if not path.exists():  # a resumed sweep's cases are there (same family and seed)
            header = (
                f"Case {i} of the '{family.name}' sweep with seed {opts.seed}.\n"
                f"Rerun: safetouch run {path}"
            )
            path.write_text(dumps(sample_case(family, opts.seed, i), header), "utf-8")
        paths.append(path)
    manifest_path.write_text(json.dumps(_manifest(opts, family.name), indent=2) + "\n")
    return paths


def read_rows(out: Path) -> list[Row]:
    """The rows in ``out/results.jsonl`` (a torn last line of an interrupted write is
    skipped), the last one per case."""
    path = Path(out) / "results.jsonl"
    if not path.exists():
        return []
    rows: dict[str, Row] = {}
    for line in path.read_text("utf-8").splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        rows[row["case"]] = row
    return list(rows.values())


def write_parquet(rows: list[Row], path: Path) -> None:
    """``rows`` as a parquet table (columns: the union of the rows' keys, None where a
    row has none), sorted by case."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns: dict[str, None] = {}
    for r in rows:
        columns.update(dict.fromkeys(r))
    ordered = sorted(rows, key=lambda r: str(r["case"]))
    table = pa.Table.from_pydict({c: [r.get(c) for r in ordered] for c in columns})
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)


def run_sweep(opts: SweepOptions, on_row: OnRow | None = None) -> list[Row]:
    """Run the sweep ``opts`` (or what is left of it with ``resume``); returns every row
    of the sweep's cases, old and new, sorted by case, and writes the results.

    Raises:
        SweepError: as :func:`write_cases`, or a backend that cannot start.
    """
    out = Path(opts.out)
    paths = write_cases(opts)
    wanted = {p.stem for p in paths}
    done = {r["case"]: r for r in read_rows(out) if r["case"] in wanted}
    todo = [str(p) for p in paths if p.stem not in done]
    total = len(paths)
    if on_row is not None:
        for r in done.values():
            on_row(r, len(done), total)
    try:
        if todo:
            backend = make_backend(opts.backend, opts.workers, opts.ray_address)
            work = batches(todo, opts.workers, opts.batch_size)
            with (out / "results.jsonl").open("a", encoding="utf-8") as log:
                for rows in backend.run(work, opts.timeout_s):
                    for row in rows:
                        log.write(json.dumps(row) + "\n")
                        log.flush()
                        done[row["case"]] = row
                        if on_row is not None:
                            on_row(row, len(done), total)
    finally:
        rows = [done[p.stem] for p in paths if p.stem in done]
        if rows:
            write_parquet(rows, out / "results.parquet")
    return rows


def options_dict(opts: SweepOptions) -> dict[str, Any]:
    """``opts`` as JSON-ready values (for the summary)."""
    d = asdict(opts)
    d["out"] = str(opts.out)
    d["finished_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return d
