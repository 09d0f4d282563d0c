"""The robustness tables of docs/robustness.md, regenerated from the shipped fault sweeps.

    python -m mjcbf.app.robustness [--out DIR] [--doc PATH] [--workers N]

runs the shipped sweeps ``robustness_two_link`` and ``robustness_needle`` (``sweeps/`` of the
repository, ``mjcbf/data/sweeps/`` of the package) through ``mjcbf sweep`` (runs already stored
under ``--out`` are kept, so a rerun only fills gaps) and rewrites each table of the page
(default ``docs/robustness.md`` of the current folder) in place, between its
``<!-- robustness:NAME -->`` and ``<!-- /robustness:NAME -->`` markers; the prose around them is
left as it is.
"""

from __future__ import annotations

import argparse
import csv
import math
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

#: [ms] control_dt of both swept scenarios (a delay of k steps is k times this)
CONTROL_DT_MS = 10


@dataclass(frozen=True)
class Table:
    """One sweep's table: its file, the eigenvalue threshold and how each fault's size reads."""

    name: str
    #: the shipped sweep's name (mjcbf.scenario.shipped.shipped_sweeps)
    sweep: str
    sigma_threshold: float
    #: eps of an eigenvalue barrier (then sigma_min^2 - eps is the plant's true least h)
    eps: float | None
    magnitude: Callable[[dict[str, str]], str]
    #: whose sigma_min the rollout records: the plant's, or the filter's model's at the true
    #: state (the needle's plant is the same object, its coil model apart)
    sigma_of: str


def _delay(row: dict[str, str]) -> str:
    k = int(float(row["faults.control_delay"]))
    return f"{k} step{'s' if k > 1 else ''} ({CONTROL_DT_MS * k} ms)"


def _two_link_magnitude(row: dict[str, str]) -> str:
    fault = row["fault"]
    if fault == "measurement_noise":
        return f"{float(row['faults.measurement_noise']):g} rad"
    if fault == "control_delay":
        return _delay(row)
    if fault == "actuator_limit":
        return f"{float(row['faults.actuator_limit']):g} rad/s"
    if fault == "link_scale":
        return f"links x {float(row['faults.model_mismatch.link_scale']):g}"
    return "-"


def _needle_magnitude(row: dict[str, str]) -> str:
    fault = row["fault"]
    if fault == "measurement_noise":
        v = _vector(row, "faults.measurement_noise")
        return f"{v[0] * 1e3:g} mm, {v[2]:g} rad"
    if fault == "control_delay":
        return _delay(row)
    if fault == "actuator_limit":
        return f"{float(row['faults.actuator_limit']):g} A"
    if fault == "coil_moment":
        if row.get("system.coil_model") == "solenoid":
            return "solenoid plant, dipole filter"
        return f"moment x {float(row['faults.model_mismatch.coil_moment_scale']):g}"
    if fault == "drag_scale":
        return f"drag x {float(row['faults.model_mismatch.drag_scale']):g}"
    return "-"


def _vector(row: dict[str, str], key: str) -> list[float]:
    """A vector column: a scalar (every entry the same) or its ``key[i]`` columns."""
    if key in row and row[key] != "":
        return [float(row[key])] * 3
    return [float(row[f"{key}[{i}]"]) for i in range(3)]


TABLES = (
    Table(
        "two_link",
        "robustness_two_link",
        math.sqrt(0.05),
        0.05,
        _two_link_magnitude,
        "plant",
    ),
    Table(
        "needle",
        "robustness_needle",
        1e-3,
        None,
        _needle_magnitude,
        "filter's model, true state",
    ),
)


def _num(value: str) -> float:
    return float(value) if value not in ("", "null") else math.nan


def _short(v: float) -> str:
    if math.isnan(v):
        return "-"
    return f"{v:.3g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"


def table_markdown(table: Table, rows: list[dict[str, str]]) -> str:
    """The markdown table of one sweep's results.csv rows (the 'none' runs shown once)."""
    head = [
        "fault",
        "size",
        "min h (filter's barrier, true state)",
        f"min sigma_min ({table.sigma_of}; threshold {table.sigma_threshold:.3g})",
    ]
    if table.eps is not None:
        head.append("min h on the plant (sigma_min^2 - eps)")
    head += [
        "rms task error",
        "final task error",
        "relaxed steps",
        "max abs u",
        "nominal: min sigma_min",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    seen_none = False
    for row in rows:
        if row["fault"] == "none":
            if seen_none:
                continue
            seen_none = True
        if row["status"] != "ok":
            lines.append(f"| {row['fault']} | {table.magnitude(row)} | {row['status']} |")
            continue
        sigma = _num(row["min_sigma"])
        cells = [
            row["fault"],
            table.magnitude(row),
            _short(_num(row["min_barrier"])),
            _short(sigma),
        ]
        if table.eps is not None:
            cells.append(_short(sigma * sigma - table.eps))
        cells += [
            _short(_num(row["rms_task_error"])),
            _short(_num(row["final_task_error"])),
            row["qp_relaxed"],
            _short(_num(row["max_abs_u"])),
            _short(_num(row["nominal_min_sigma"])),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def replace_between_markers(page: str, name: str, body: str) -> str:
    """``page`` with the text between the table's markers replaced by ``body``."""
    start, end = f"<!-- robustness:{name} -->", f"<!-- /robustness:{name} -->"
    pattern = re.compile(re.escape(start) + r".*?" + re.escape(end), re.S)
    if not pattern.search(page):
        raise SystemExit(f"robustness: the page has no '{start}' ... '{end}' markers")
    return pattern.sub(lambda _: f"{start}\n{body}\n{end}", page)


def main(argv: list[str] | None = None) -> int:
    from mjcbf.app.cli import main as mjcbf_main
    from mjcbf.scenario.shipped import shipped_sweeps

    ap = argparse.ArgumentParser(prog="python -m mjcbf.app.robustness", description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("runs/sweeps"), help="sweep output root")
    ap.add_argument(
        "--doc",
        type=Path,
        default=Path("docs") / "robustness.md",
        help="the page (default: docs/robustness.md, from the repository's folder)",
    )
    ap.add_argument("--workers", type=int, default=None, help="parallel runs (default: cores)")
    ap.add_argument(
        "--only",
        choices=[t.name for t in TABLES],
        action="append",
        default=None,
        help="regenerate only this table (repeatable; default: all)",
    )
    args = ap.parse_args(argv)
    page = args.doc.read_text()
    for table in TABLES:
        if args.only and table.name not in args.only:
            continue
        argv_sweep = ["sweep", str(shipped_sweeps()[table.sweep]), "--out", str(args.out)]
        if args.workers:
            argv_sweep += ["--workers", str(args.workers)]
        rc = mjcbf_main(argv_sweep)
        if rc != 0:
            print(f"robustness: {table.sweep} exited {rc}", file=sys.stderr)
            return rc
        results = args.out / table.sweep / "results.csv"
        with open(results, newline="") as fh:
            rows = list(csv.DictReader(fh))
        page = replace_between_markers(page, table.name, table_markdown(table, rows))
    args.doc.write_text(page)
    print(f"robustness: wrote {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
