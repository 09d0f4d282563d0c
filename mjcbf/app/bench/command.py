"""``mjcbf bench``: where the time of a run goes, measured in one process.

For each scenario (default: the shipped case studies): the filter step broken into its pieces,
timed one by one on the states of a real rollout, and the whole ``SafetyFilter.filter`` call as
the rollout recorded it; the real-time factor of the simulation alone and of the whole
``run_scenario`` with video; a solver comparison on the QPs the default filter sent to its
solver, each answer compared with an exact reference. Then offscreen rendering and encoding.
Results go to stdout as Markdown, and to ``--json`` / ``--markdown`` files.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

from mjcbf.app.bench.report import evaluate_targets, to_markdown, write_markdown
from mjcbf.app.bench.runs import bench_render, bench_scenario
from mjcbf.app.bench.timing import machine_info
from mjcbf.app.presenters.base import presenter_for
from mjcbf.storage.io import check_target, write_json

#: shipped scenarios by name (mjcbf.scenario.shipped)
SHIPPED = ("two_link_singularity", "needle_suture")
#: Menagerie arms, benchmarked against mink where their model files are installed
MENAGERIE = ("ur5e_singularities", "panda_singularities")


def default_scenarios(log: TextIO = sys.stderr) -> list[Path]:
    """The shipped case studies and the Menagerie arms whose models are installed (the
    package's shipped scenarios, mjcbf.scenario.shipped)."""
    from mjcbf.exceptions import ScenarioError
    from mjcbf.scenario import load_scenario
    from mjcbf.scenario.shipped import shipped_scenario

    found = [shipped_scenario(n) for n in SHIPPED]
    for name in MENAGERIE:
        path = shipped_scenario(name)
        try:
            load_scenario(path)
        except ScenarioError as exc:
            print(f"[bench] skipping {path.name}: {exc}", file=log)
            continue
        found.append(path)
    return found


def benchmark(scenarios: list[Path], quick: bool = False, log: TextIO = sys.stderr) -> dict:
    """Run every measurement; returns the JSON-ready results."""
    from mjcbf.scenario import load_scenario
    from mjcbf.scenario.shipped import shipped_scenario

    t0 = time.perf_counter()
    sections: list[dict] = []
    results: dict[str, Any] = {
        "meta": machine_info(),
        "quick": quick,
        "scenarios": [],
        "sections": sections,
    }
    with tempfile.TemporaryDirectory(prefix="mjcbf-bench-") as tmp_s:
        tmp = Path(tmp_s)
        for path in scenarios:
            if getattr(load_scenario(path).system, "plant", None) == "torque":
                # the pieces and the solver replay are the velocity-level filter's
                print(
                    f"[bench] skipping {Path(path).name}: system.plant: torque is timed as the "
                    "Menagerie arms' torque-level peer (mjcbf_torque)",
                    file=log,
                )
                continue
            results["scenarios"].append(bench_scenario(Path(path), quick, tmp, log, sections))
        shown = next(
            (
                Path(p)
                for p in scenarios
                if presenter_for(load_scenario(p).case).bench.render_benchmark
            ),
            shipped_scenario(SHIPPED[0]),
        )
        results["render"] = bench_render(shown, 2 if quick else 60, tmp / "render", log, sections)
    results["meta"]["machine"]["load_average_end"] = list(os.getloadavg())
    results["wall_s"] = time.perf_counter() - t0
    results["targets"] = evaluate_targets(results)
    return results


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``bench`` subcommand to the CLI's subparsers."""
    b = subparsers.add_parser(
        "bench", help="time the filter pieces, QP solvers, rendering and whole runs"
    )
    b.add_argument("--json", type=Path, default=None, metavar="PATH", help="write results as JSON")
    b.add_argument(
        "--markdown", type=Path, default=None, metavar="PATH", help="write the Markdown tables"
    )
    b.add_argument(
        "--quick", action="store_true", help="smoke mode: shortened runs, few samples (~30 s)"
    )
    b.add_argument(
        "--scenarios",
        type=Path,
        nargs="+",
        default=None,
        metavar="YAML",
        help="scenario files (default: the shipped two_link_singularity and needle_suture, and "
        "the UR5e and Panda scenarios where their Menagerie models are installed)",
    )
    return b


def run_bench(args: argparse.Namespace) -> int:
    """``mjcbf bench``: measure, print the Markdown, write the files; returns the exit code."""
    for target in (args.json, args.markdown):  # before minutes of measuring, not after
        if target is not None:
            check_target(target)
    scenarios = args.scenarios or default_scenarios()
    results = benchmark(scenarios, quick=args.quick)
    cmd = "mjcbf bench" + (" --quick" if args.quick else "")
    if args.scenarios:
        cmd += " --scenarios " + " ".join(str(p) for p in args.scenarios)
    results["command"] = cmd
    body = to_markdown(results)
    print(body)
    if args.json:
        write_json(args.json, results)  # strict: a non-finite number is null
    if args.markdown:
        write_markdown(args.markdown, body)
    return 0
