"""A sweep's statement: ``summary.json``, ``report.md`` with plots, the terminal table.

For each safety property (:data:`~safetouch.sweep.case.PROPERTIES`) the summary gives
the cases it applied to, the violations, the observed rate and its one-sided 95 %
Clopper–Pearson upper bound. A case that ended in an error, a timeout or a crash is
counted as a violation of every property (what it would have shown is unknown).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from safetouch.sweep.backends import Row
from safetouch.sweep.case import PROPERTIES
from safetouch.sweep.stats import clopper_pearson_upper

CONFIDENCE = 0.95
#: The summary's key of the upper bound.
UPPER = f"upper_{round(CONFIDENCE * 100)}"
STATUSES = ("passed", "failed", "error", "timeout", "crash")
#: (metric, the worst end: "max" or "min", plot title, unit) of the report's plots.
PLOTS = (
    ("peak_contact_force_human_n", "max", "peak contact force from the person", "N"),
    ("min_obstacle_clearance_m", "min", "smallest clearance to an obstacle", "m"),
    ("detection_delay_s", "max", "detection delay (first unplanned contact → detection)", "s"),
)
_DESCRIPTIONS = {
    "prop_force_within_limit": "contact force within its body-region limit",
    "prop_no_limit_violated": "no joint limit violated",
    "prop_stop_when_required": "a stop where one is required",
}


def _number(v: Any) -> float | None:
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    return float(v) if ok else None


def rerun_command(out: Path, case: str) -> str:
    """The command that reruns ``case`` of the sweep in ``out`` alone."""
    return f"safetouch run {Path(out) / 'cases' / (case + '.toml')}"


def summarize(rows: list[Row], out: Path, meta: dict[str, Any], worst: int = 5) -> dict[str, Any]:
    """The summary of a sweep's rows (what ``summary.json`` holds)."""
    broken = [r for r in rows if r["status"] in ("error", "timeout", "crash")]
    props = {}
    for p in PROPERTIES:
        applied = [r for r in rows if r.get(p) is not None] + broken
        k = sum(1 for r in applied if r.get(p) is not True)
        n = len(applied)
        props[p] = {
            "property": _DESCRIPTIONS[p],
            "cases": n,
            "violations": k,
            "rate": k / n if n else None,
            UPPER: clopper_pearson_upper(k, n, CONFIDENCE) if n else None,
        }
    checks: dict[str, dict[str, int]] = {}
    for r in rows:
        for key, v in r.items():
            if key.startswith("check_") and v is not None:
                c = checks.setdefault(key[len("check_") :], {"passed": 0, "cases": 0})
                c["cases"] += 1
                c["passed"] += bool(v)
    worst_cases = {}
    for metric, end, _, _ in PLOTS:
        vals = [(v, r["case"]) for r in rows if (v := _number(r.get(metric))) is not None]
        vals.sort(reverse=end == "max")
        worst_cases[metric] = [{"case": c, "value": v} for v, c in vals[:worst]]
    failing = [
        {
            "case": r["case"],
            "status": r["status"],
            "error": r.get("error"),
            "violated": [p for p in PROPERTIES if r.get(p) is False],
            "failed_checks": [k[6:] for k, v in r.items() if k.startswith("check_") and v is False],
            "rerun": rerun_command(out, r["case"]),
        }
        for r in sorted(rows, key=lambda r: str(r["case"]))
        if not r.get("passed")
    ]
    walls = [w for r in rows if (w := _number(r.get("wall_s"))) is not None]
    return {
        **meta,
        "cases": len(rows),
        "status": {s: sum(1 for r in rows if r["status"] == s) for s in STATUSES},
        "case_wall_s": {"total": sum(walls), "mean": sum(walls) / len(walls) if walls else None},
        "properties": props,
        "checks": checks,
        "worst": worst_cases,
        "failing": failing,
    }


def plot(rows: list[Row], folder: Path) -> list[Path]:
    """Histograms of :data:`PLOTS` over the cases that have them, into ``folder``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for metric, _, title, unit in PLOTS:
        vals = [v for r in rows if (v := _number(r.get(metric))) is not None]
        fig, ax = plt.subplots(figsize=(6, 3.2), layout="constrained")
        if vals:
            ax.hist(vals, bins=min(40, max(5, len(vals) // 5)), color="#4477aa")
        ax.set_xlabel(f"{metric} ({unit})")
        ax.set_ylabel("cases")
        ax.set_title(f"{title}: {len(vals)} of {len(rows)} cases", fontsize=10)
        path = folder / f"{metric}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def _fmt(v: float | None, digits: int = 4) -> str:
    return "—" if v is None else f"{v:.{digits}g}"


def write_report(rows: list[Row], out: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """Write ``summary.json``, ``plots/*.png`` and ``report.md`` into ``out``; returns
    the summary."""
    out = Path(out)
    summary = summarize(rows, out, meta)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", "utf-8")
    plots = plot(rows, out / "plots")
    upper = UPPER
    lines = [
        f"# Sweep `{meta.get('family', '?')}`: {summary['cases']} cases (seed {meta.get('seed')})",
        "",
        "| status | " + " | ".join(STATUSES) + " |",
        "|---|" + "---|" * len(STATUSES),
        "| cases | " + " | ".join(str(summary["status"][s]) for s in STATUSES) + " |",
        "",
        f"| safety property | cases | violations | rate | {CONFIDENCE:.0%} upper bound |",
        "|---|---|---|---|---|",
    ]
    for p in summary["properties"].values():
        lines.append(
            f"| {p['property']} | {p['cases']} | {p['violations']} | {_fmt(p['rate'])} "
            f"| {_fmt(p[upper])} |"
        )
    lines += ["", *(f"![{p.stem}](plots/{p.name})" for p in plots), "", "## Failing cases", ""]
    for f in summary["failing"]:
        why = ", ".join(f["violated"] + f["failed_checks"]) or f["error"] or f["status"]
        lines.append(f"- `{f['case']}` ({f['status']}: {why}): `{f['rerun']}`")
    if not summary["failing"]:
        lines.append("none")
    (out / "report.md").write_text("\n".join(lines) + "\n", "utf-8")
    return summary


def summary_table(summary: dict[str, Any]) -> Any:
    """The summary as a :class:`rich.table.Table` for the terminal."""
    from rich.table import Table

    upper = UPPER
    st = summary["status"]
    title = f"{summary.get('family', '')}: {summary['cases']} cases — " + ", ".join(
        f"{k} {v}" for k, v in st.items() if v
    )
    table = Table(title=title)
    for col in ("safety property", "cases", "violations", "rate", "95 % upper bound"):
        table.add_column(col, justify="left" if col == "safety property" else "right")
    for p in summary["properties"].values():
        table.add_row(
            p["property"], str(p["cases"]), str(p["violations"]), _fmt(p["rate"]), _fmt(p[upper])
        )
    return table
