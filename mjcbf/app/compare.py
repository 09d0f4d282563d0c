"""``mjcbf compare SCENARIO``: every baseline and the CBF filter on one arm scenario.

Each method (mjcbf.baselines) gets freshly built objects (mjcbf.build) and runs through the same
loop (mjcbf.simulate.simulate): baselines as the controller with no filter, the CBF as the
pseudo-inverse nominal with the scenario's safety filter. Writes ``DIR/<name>-compare/``:

- ``comparison.md``: the table (max |u| per joint, RMS and final task error, min sigma_min, time
  with sigma_min below the singular threshold sqrt(eps), controller + filter time per step);
- ``comparison.json``: the same numbers, every method's metrics (mjcbf.metrics keys) and the
  settings used;
- ``comparison.png``: sigma_min and task error over time per method, and max |u| per joint.

Exit codes: 0 when every run completed, 1 when one stopped early (the table says which), 2 for a
user error.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from mjcbf.app.arguments import add_set_argument
from mjcbf.scenario.model import Scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The stated acceptance bound: the CBF run's RMS task error is at most this factor times the
#: smallest RMS task error among the baselines (docs/comparison.md).
TASK_ERROR_BOUND = 1.5


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``compare`` on the CLI's subparsers."""
    c = subparsers.add_parser(
        "compare", help="run every baseline and the CBF on an arm scenario; write one table"
    )
    c.add_argument("scenario", type=Path, metavar="SCENARIO", help="arm scenario file (YAML)")
    c.add_argument(
        "--out",
        type=Path,
        default=Path("runs"),
        metavar="DIR",
        help="output root (default runs/): writes DIR/<scenario name>-compare/",
    )
    add_set_argument(c, "baselines.dls_damping=0.1")
    c.add_argument(
        "--methods",
        default=None,
        metavar="M1,M2,...",
        help="subset of pinv,dls,dls_adaptive,nullspace,scaling,cbf (default: all; with "
        "--targets: of mjcbf.app.targets.METHODS)",
    )
    from mjcbf.app.targets import add_arguments

    add_arguments(c)
    return c


def run_compare(args: argparse.Namespace) -> int:
    if getattr(args, "targets", None) is not None:  # many random targets, not the path
        from mjcbf.app.targets import run_command

        return run_command(args)
    from mjcbf.control.baselines import METHODS
    from mjcbf.exceptions import ScenarioError
    from mjcbf.scenario import load_scenario
    from mjcbf.storage.io import check_target

    scn = load_scenario(args.scenario, args.overrides)
    methods = list(METHODS)
    if getattr(args, "methods", None):
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        unknown = [m for m in methods if m not in METHODS]
        if unknown or not methods:
            raise ScenarioError(
                f"--methods: unknown method(s) {unknown}; choose from {list(METHODS)}"
            )
    out_dir = Path(args.out) / f"{scn.name}-compare"
    for name in ("comparison.md", "comparison.json", "comparison.png"):  # before simulating
        check_target(out_dir / name)
    result = compare_scenario(scn, methods, log=sys.stderr)
    write_comparison(result, out_dir)
    print(result["markdown"])
    print(f"wrote {out_dir}/ (comparison.md, comparison.json, comparison.png)")
    stopped = [m for m, r in result["methods"].items() if not r["metrics"]["complete"]]
    if stopped:
        for m in stopped:
            reason = result["methods"][m]["metrics"]["stop_reason"]
            print(f"mjcbf: {m} stopped early: {reason}", file=sys.stderr)
        return 1
    return 0


def compare_scenario(
    scn: Scenario, methods: list[str] | None = None, log: TextIO | None = None
) -> dict:
    """Run ``methods`` on the scenario; the results as plain data (plus the rollouts)."""
    from mjcbf.control.baselines import METHODS
    from mjcbf.exceptions import ScenarioError

    if scn.barrier.eps is None:
        raise ScenarioError(
            f"{scn.file}: barrier.type: 'mjcbf compare' needs an eigenvalue barrier "
            f"(lambda_i >= barrier.eps), got '{scn.barrier.type}' (system type "
            f"'{scn.system_type}')"
        )
    if getattr(scn.system, "plant", None) == "torque":
        raise ScenarioError(
            f"{scn.file}: system.plant: 'mjcbf compare' runs velocity-level baselines (their "
            "commands are joint velocities); a torque plant is not comparable with them. Use "
            "plant: kinematic or actuated, or `mjcbf run` for the torque-level filter"
        )
    eps = float(scn.barrier.eps)
    out: dict = {
        "scenario": scn.name,
        "scenario_file": str(scn.file),
        "eps": eps,
        "threshold_sigma": math.sqrt(eps),
        "duration": scn.duration,
        "control_dt": scn.control_dt,
        "methods": {},
    }
    bounds = input_bounds(scn)
    if bounds is not None:
        out["input_bounds"] = {"lower": bounds[0].tolist(), "upper": bounds[1].tolist()}
    rollouts = {}
    for method in methods or METHODS:
        entry, rollout, err = _run_method(scn, method, out, log)
        out["methods"][method] = entry
        rollouts[method] = (rollout, err)
    out["summary"] = summarize(out)
    out["markdown"] = markdown_table(out)
    out["_rollouts"] = rollouts
    return out


def input_bounds(scn: Scenario) -> tuple[np.ndarray, np.ndarray] | None:
    """The filter's input bounds (input_lower / upper and velocity_limit), or None."""
    f = scn.filter
    if f.input_lower is None and f.input_upper is None and f.velocity_limit is None:
        return None
    m = len(next(v for v in (f.input_lower, f.input_upper, f.velocity_limit) if v is not None))
    lower = np.full(m, -np.inf) if f.input_lower is None else f.input_lower.copy()
    upper = np.full(m, np.inf) if f.input_upper is None else f.input_upper.copy()
    if f.velocity_limit is not None:
        lower, upper = np.maximum(lower, -f.velocity_limit), np.minimum(upper, f.velocity_limit)
    return lower, upper


def _run_method(
    scn: Scenario, method: str, out: dict, log: TextIO | None, check: bool = True
) -> tuple[dict, Any, np.ndarray]:
    """One method on freshly built objects: its table entry, rollout and task errors (N, d).
    The first method resolves the baselines' settings into ``out``."""
    from mjcbf.control.baselines import (
        METHOD_LABELS,
        SaturatedController,
        TimedController,
        make_controller,
        resolve_settings,
    )
    from mjcbf.scenario.build import build
    from mjcbf.sim.faults import FaultInjector
    from mjcbf.sim.loop import simulate
    from mjcbf.sim.metrics import compute_metrics
    from mjcbf.systems.units import joined

    setup = build(scn, cbf=method == "cbf", check=check)
    system = setup.system
    if "settings" not in out:
        out["settings"] = resolve_settings(
            scn.baselines, out["eps"], system, scn.system.initial_state
        )
        out["components"] = list(scn.system.components)
        out["joints"] = list(system.state_names() or [])
        out["_units"] = system.units()  # for the figure (not in comparison.json)
        out["_task_split"] = system.task_split()
        units = system.units()
        out["task_unit"] = joined(units.task) if units is not None else None
    reference = scn.controller.reference.build()
    nominal: Any = make_controller(method, system, reference, scn.controller.kp, out["settings"])
    bounds = input_bounds(scn)
    if bounds is not None and method != "cbf":  # the CBF's QP has them as a box
        nominal = SaturatedController(nominal, *bounds)
    controller = TimedController(nominal)
    if log is not None:
        print(f"compare: {method} ({METHOD_LABELS[method]})", file=log)
    r = simulate(
        system,
        controller,
        scn.duration,
        scn.control_dt,
        safety_filter=setup.safety_filter,
        monitor_barriers=setup.barriers,
        faults=FaultInjector.of(scn.faults, system.n_input),  # every method, the same faults
        plant=setup.plant,
    )
    err = np.array([system.task_error(zr, z) for zr, z in zip(r.z_ref, r.z, strict=True)]).reshape(
        r.z.shape
    )
    metrics = compute_metrics(
        r, scn.name, method == "cbf", scn.controller.reference.segment_ends, task_error=err
    )
    step_us = np.array(controller.times[: r.steps]) * 1e6
    if method == "cbf":
        step_us = step_us + np.nan_to_num(r.filter_time_us[: len(step_us)])
    entry: dict[str, Any] = {
        "label": METHOD_LABELS[method],
        "max_abs_u": metrics["max_abs_u"],
        "rms_task_error": metrics["rms_task_error"],
        "final_task_error": metrics["final_task_error"],
        "min_sigma": metrics["min_sigma"],
        "time_below_threshold_s": float(np.sum(r.sigma_min < out["threshold_sigma"]) * r.dt),
        "step_time_us_median": float(np.median(step_us)) if step_us.size else None,
        "complete": bool(r.complete),
    }
    pos, rot = system.task_split()
    if pos and rot and r.steps:
        p_err = np.sqrt(np.sum(err[:, pos] ** 2, axis=1))  # [m]
        r_err = np.sqrt(np.sum(err[:, rot] ** 2, axis=1))  # [rad]
        entry["rms_position_error"] = float(np.sqrt(np.mean(p_err**2)))
        entry["rms_orientation_error"] = float(np.sqrt(np.mean(r_err**2)))
        entry["final_position_error"] = float(p_err[-1])
        entry["final_orientation_error"] = float(r_err[-1])
    entry["metrics"] = metrics
    return entry, r, err


def summarize(result: dict) -> dict[str, Any]:
    """The acceptance numbers: does the CBF stay above the threshold, and how far is its task
    error from the best baseline's."""
    methods = result["methods"]
    th = result["threshold_sigma"]
    s: dict[str, Any] = {"task_error_bound": TASK_ERROR_BOUND}
    if "pinv" in methods:
        s["pinv_min_sigma"] = methods["pinv"]["min_sigma"]
        s["pinv_goes_singular"] = bool(
            methods["pinv"]["min_sigma"] is not None and methods["pinv"]["min_sigma"] < th
        )
    if "cbf" in methods:
        cbf = methods["cbf"]
        s["cbf_min_sigma"] = cbf["min_sigma"]
        s["cbf_above_threshold"] = bool(
            cbf["complete"] and cbf["min_sigma"] is not None and cbf["min_sigma"] >= th
        )
        base = {
            m: e["rms_task_error"]
            for m, e in methods.items()
            if m != "cbf" and e["rms_task_error"] is not None
        }
        if base and cbf["rms_task_error"] is not None:
            best = min(base, key=lambda m: base[m])
            ratio = cbf["rms_task_error"] / base[best] if base[best] > 0 else math.inf
            s.update(
                best_baseline=best,
                best_baseline_rms_task_error=base[best],
                cbf_rms_task_error=cbf["rms_task_error"],
                cbf_to_best_ratio=ratio,
                within_bound=bool(ratio <= TASK_ERROR_BOUND),
            )
            safe = {
                m: v
                for m, v in base.items()
                if methods[m]["complete"]
                and methods[m]["min_sigma"] is not None
                and methods[m]["min_sigma"] >= th
            }
            if safe:
                best_safe = min(safe, key=lambda m: safe[m])
                s.update(
                    best_safe_baseline=best_safe,
                    best_safe_baseline_rms_task_error=safe[best_safe],
                    cbf_to_best_safe_ratio=cbf["rms_task_error"] / safe[best_safe]
                    if safe[best_safe] > 0
                    else math.inf,
                )
    return s


def _fmt(v: Any, spec: str = ".3g") -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return format(v, spec)


def markdown_table(result: dict) -> str:
    """The comparison table and what it says of the CBF (threshold, tracking against the
    baselines) as Markdown."""
    methods = result["methods"]
    th = result["threshold_sigma"]
    joints = result.get("joints") or []
    split = any("rms_position_error" in e for e in methods.values())
    unit = result.get("task_unit")
    head = ["method", "max \\|u\\| per joint" + (f" ({', '.join(joints)})" if joints else "")]
    if split:  # metres and radians apart: their sum would weigh 1 m like 1 rad
        head += [
            "RMS position error [m]",
            "RMS orientation error [rad]",
            "final position error [m]",
            "final orientation error [rad]",
        ]
    else:
        head += [f"RMS task error [{unit}]" if unit else "RMS task error"]
        head += [f"final task error [{unit}]" if unit else "final task error"]
    head += [
        "min sigma",
        f"time with sigma < {th:.3g} [s]",
        "time per step, median [us]",
    ]
    lines = [
        f"**{result['scenario']}**: {result['duration']:g} s at {result['control_dt']:g} s "
        f"steps; singular threshold sigma_s = sqrt(eps) = {th:.4g} (eps = {result['eps']:g}); "
        f"task components {', '.join(result.get('components', []))}.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "|".join(" --- " for _ in head) + "|",
    ]
    for e in methods.values():
        row = [
            e["label"] + ("" if e["complete"] else " (stopped early)"),
            ", ".join(_fmt(u) for u in e["max_abs_u"]),
        ]
        if split:
            row += [
                _fmt(e.get("rms_position_error"), ".4g"),
                _fmt(e.get("rms_orientation_error"), ".4g"),
                _fmt(e.get("final_position_error"), ".3g"),
                _fmt(e.get("final_orientation_error"), ".3g"),
            ]
        else:
            row += [_fmt(e["rms_task_error"], ".4g"), _fmt(e["final_task_error"], ".3g")]
        row += [
            _fmt(e["min_sigma"], ".4g"),
            _fmt(e["time_below_threshold_s"], ".2f"),
            _fmt(e["step_time_us_median"], ".0f"),
        ]
        lines.append("| " + " | ".join(row) + " |")
    if "input_bounds" in result:
        b = result["input_bounds"]
        lo, hi = (", ".join(_fmt(v) for v in b[k]) for k in ("lower", "upper"))
        lines += [
            "",
            f"Every method's input is held in the same bounds [{lo}] .. [{hi}] "
            "(filter.input_lower / input_upper / velocity_limit): the baselines' commands "
            "saturate at them, the CBF's QP has them as a box.",
        ]
    s = result["summary"]
    if "cbf_min_sigma" in s:
        lines += [
            "",
            f"CBF min sigma {_fmt(s['cbf_min_sigma'], '.4g')} "
            f"{'>=' if s['cbf_above_threshold'] else '<'} sigma_s {th:.4g}"
            + (
                f" (pseudo-inverse: {_fmt(s['pinv_min_sigma'], '.3g')})"
                if "pinv_min_sigma" in s
                else ""
            )
            + ".",
        ]
    lines += _error_lines(result, split, unit)
    return "\n".join(lines) + "\n"


def _error_lines(result: dict, split: bool, unit: str | None) -> list[str]:
    """The CBF's tracking against the baselines': RMS position and orientation error apart
    where the task has both, else the RMS task error; the best baseline overall and the best
    one that also stays above the threshold."""
    methods, th = result["methods"], result["threshold_sigma"]
    if "cbf" not in methods:
        return []
    keys = (
        [("rms_position_error", "position", "m"), ("rms_orientation_error", "orientation", "rad")]
        if split
        else [("rms_task_error", "task", unit)]
    )
    out = []
    for key, what, u in keys:
        cbf = methods["cbf"].get(key)
        base = {m: e[key] for m, e in methods.items() if m != "cbf" and e.get(key) is not None}
        if cbf is None or not base:
            continue
        best = min(base, key=lambda m: base[m])
        safe = {m: v for m, v in base.items() if _stays_above(methods[m], th)}
        text = (
            f"CBF RMS {what} error {_fmt(cbf, '.4g')}{f' {u}' if u else ''}: "
            f"{_ratio(cbf, base[best])} the best baseline's ({methods[best]['label']}, "
            f"{_fmt(base[best], '.4g')})"
        )
        if safe:
            b = min(safe, key=lambda m: safe[m])
            text += (
                f"; {_ratio(cbf, safe[b])} the best that also keeps sigma_min >= {th:.3g} "
                f"({methods[b]['label']}, {_fmt(safe[b], '.4g')})"
            )
        out.append(text + ".")
    return out


def _stays_above(entry: dict, threshold: float) -> bool:
    return bool(
        entry["complete"] and entry["min_sigma"] is not None and entry["min_sigma"] >= threshold
    )


def _ratio(a: float, b: float) -> str:
    return f"{_fmt(a / b, '.3g')} x" if b > 0 else "n/a x"


#: line style of each method, the same in every panel: pinv wide and pale, so that a method
#: whose curve is the same (nullspace, on a square phi) stays visible on top of it
METHOD_STYLES: dict[str, dict[str, Any]] = {
    "pinv": {"color": "tab:red", "ls": "-", "lw": 4.5, "alpha": 0.35},
    "dls": {"color": "tab:orange", "ls": "--", "lw": 1.4},
    "dls_adaptive": {"color": "tab:olive", "ls": "-.", "lw": 1.4},
    "nullspace": {"color": "tab:purple", "ls": (0, (1, 1.5)), "lw": 1.8},
    "scaling": {"color": "tab:green", "ls": (0, (5, 2, 1, 2)), "lw": 1.4},
    "cbf": {"color": "tab:blue", "ls": "-", "lw": 2.0},
}


def comparison_figure(result: dict) -> Figure:
    """sigma_min and the task error over time per method (position and orientation apart
    where the task has both), and max |u_j| per joint per method (bars); one legend, beside
    the panels. A method whose sigma_min curve equals an earlier one's says so in the legend."""
    from mjcbf.app.plots import axis_label, new_figure
    from mjcbf.systems.units import joined

    rollouts = result["_rollouts"]
    units = result.get("_units")
    pos, rot = result.get("_task_split") or ([], [])
    errors: list[tuple[str, list[int] | None, str | None]]
    if pos and rot:
        errors = [("position error", pos, "m"), ("orientation error", rot, "rad")]
    else:
        errors = [("task error", None, joined(units.task) if units else None)]
    fig, axes = new_figure(2 + len(errors), 1, figsize=(10, 3.2 * (2 + len(errors))))
    a1, bars = axes[0], axes[-1]
    seen: list[tuple[str, np.ndarray]] = []
    for method, (r, err) in rollouts.items():
        label = result["methods"][method]["label"]
        same = next((m for m, s in seen if s.shape == r.sigma_min.shape
                     and np.allclose(s, r.sigma_min, rtol=1e-9, atol=0.0)), None)  # fmt: skip
        seen.append((method, r.sigma_min))
        if same is not None:
            label += f" (= {same})"
        style = METHOD_STYLES.get(method, {"lw": 1.4})
        a1.semilogy(r.t, np.maximum(r.sigma_min, 1e-9), **style, label=label)
        for ax, (_, rows, _) in zip(axes[1:-1], errors, strict=True):
            e = err if rows is None else err[:, rows]
            norm = np.linalg.norm(e, axis=1) if r.steps else np.zeros(0)
            ax.semilogy(r.t, np.maximum(norm, 1e-9), **style)
    th = result["threshold_sigma"]
    a1.axhline(th, color="k", lw=0.9, ls=":", label=f"threshold sqrt(eps) = {th:.3g}")
    a1.set_ylabel(axis_label("sigma_min(phi)", units.phi if units else None))
    for ax, (name, _, unit) in zip(axes[1:-1], errors, strict=True):
        ax.set_ylabel(axis_label(f"{name} norm", unit))
    for ax in axes[:-1]:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    names = list(result["methods"])
    joints = result.get("joints") or []
    n_joints = len(next(iter(result["methods"].values()))["max_abs_u"]) if names else 0
    width = 0.8 / max(len(names), 1)
    xs = np.arange(n_joints)
    for k, method in enumerate(names):
        peak = np.maximum(np.array(result["methods"][method]["max_abs_u"], dtype=float), 1e-9)
        if peak.size == n_joints:
            colour = METHOD_STYLES.get(method, {}).get("color")
            bars.bar(xs + (k - (len(names) - 1) / 2) * width, peak, width, color=colour)
    bars.set_yscale("log")
    bars.set_xticks(xs)
    bars.set_xticklabels(joints if len(joints) == n_joints else [f"q{j + 1}" for j in xs])
    bars.set_ylabel(axis_label("max |u_j|", joined(units.input) if units else None))
    bars.set_title("peak joint velocity per method (colours as in the legend)", fontsize=10)
    bars.grid(alpha=0.3, axis="y")
    fig.legend(*a1.get_legend_handles_labels(), loc="outside right upper", fontsize=8)
    fig.suptitle(f"{result['scenario']}: baselines vs CBF")
    return fig


def plot_comparison(result: dict, path: Path) -> None:
    """Write :func:`comparison_figure` to ``path``."""
    from mjcbf.app.plots import save_figure

    save_figure(comparison_figure(result), path)


def write_comparison(result: dict, out_dir: Path) -> list[Path]:
    from mjcbf.storage.io import atomic_path, write_json

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md = out_dir / "comparison.md"
    with atomic_path(md) as tmp:
        tmp.write_text(result["markdown"])
    data = {k: v for k, v in result.items() if not k.startswith("_") and k != "markdown"}
    write_json(out_dir / "comparison.json", data)
    plot_comparison(result, out_dir / "comparison.png")
    return [md, out_dir / "comparison.json", out_dir / "comparison.png"]
