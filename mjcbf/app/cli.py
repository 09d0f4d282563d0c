"""The command line: ``mjcbf run``, ``inspect``, ``compare``, ``sweep``, ``bench`` and the cases'
own commands (``map``). Names and flags are a stable interface.

Exit codes: 0 success, 2 user error (bad scenario, flag or file), 1 internal error or a run
that stopped early, 130 interrupted.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from mjcbf.app.arguments import add_set_argument
from mjcbf.app.presenters.base import presenter_for
from mjcbf.exceptions import OutputError, ScenarioError, VideoUnavailable

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
ERROR_CHARS = 900  # of an error line: with 'mjcbf: error: ', within 1 kB whatever the input

Command = Callable[[argparse.Namespace], int]
SCENARIO_HELP = "scenario file (YAML), or a shipped scenario by name (e.g. two_link_singularity)"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse exits with 2 too; keep its style
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def make_parser() -> tuple[argparse.ArgumentParser, dict[str, Command]]:
    """The parser, and the handler of each subcommand."""
    from mjcbf.app.bench.command import add_parser as add_bench_parser
    from mjcbf.app.bench.command import run_bench
    from mjcbf.app.compare import add_parser as add_compare_parser
    from mjcbf.app.compare import run_compare
    from mjcbf.app.inspect import cmd_inspect
    from mjcbf.app.sweep.command import add_parser as add_sweep_parser
    from mjcbf.app.sweep.command import run_sweep
    from mjcbf.app.view import add_parser as add_view_parser
    from mjcbf.app.view import run_view
    from mjcbf.scenario import registry

    p = _Parser(prog="mjcbf", description="Singularity avoidance with control barrier functions")
    p.add_argument("--version", action=_Version, nargs=0, help="print the version and exit")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(
        dest="command",
        required=True,
        parser_class=_Parser,
        metavar="COMMAND",
        help="what to do (mjcbf COMMAND -h for its arguments)",
    )
    _add_run_parser(sub)
    commands: dict[str, Command] = {"run": cmd_run}
    for case in registry.cases():
        commands.update(presenter_for(case).add_commands(sub))
    _add_inspect_parser(sub)
    commands["inspect"] = cmd_inspect
    add_compare_parser(sub)
    commands["compare"] = run_compare
    add_sweep_parser(sub)
    commands["sweep"] = run_sweep
    add_bench_parser(sub)
    commands["bench"] = run_bench
    add_view_parser(sub)
    commands["view"] = run_view
    return p, commands


class _Version(argparse.Action):
    """``--version``: the version is looked up only when asked for (it costs ~40 ms)."""

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:
        print(version_text())
        parser.exit(EXIT_OK)


def version_text() -> str:
    """'mjcbf 0.1.0': the installed package's version, else the one of the imported source."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        number = version("mjcbf")
    except PackageNotFoundError:  # run from a source tree that was never installed
        from mjcbf import __version__ as number
    return f"mjcbf {number}"


def _add_run_parser(sub: Any) -> None:
    r = sub.add_parser("run", help="simulate a scenario; write rollout, metrics, plots and video")
    r.add_argument("scenario", type=Path, metavar="SCENARIO", help=SCENARIO_HELP)
    r.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="output root (default runs/): writes DIR/<scenario name>[-nocbf]/, and the MP4 "
        "as DIR/<scenario name>[-nocbf].mp4 unless --video is given",
    )
    r.add_argument(
        "--video",
        type=Path,
        default=None,
        metavar="PATH",
        help="MP4 path (default DIR/<scenario name>[-nocbf].mp4 with --out DIR, else "
        "videos/<scenario name>[-nocbf].mp4)",
    )
    r.add_argument("--no-video", action="store_true", help="skip rendering")
    r.add_argument(
        "--video-layout",
        choices=("side_by_side", "single"),
        default=None,
        help="side_by_side: the nominal and the filtered run in one MP4 (the default, as "
        "video.layout); single: the run alone",
    )
    r.add_argument("--no-cbf", action="store_true", help="run the nominal controller only")
    add_set_argument(r)


def _add_inspect_parser(sub: Any) -> None:
    i = sub.add_parser("inspect", help="phi, singular values, eigenvalues and barriers at a state")
    i.add_argument("scenario", type=Path, metavar="SCENARIO", help=SCENARIO_HELP)
    i.add_argument(
        "--state",
        type=float,
        nargs="+",
        required=True,
        metavar="V",
        help="the state x, one value per component (e.g. the joint angles [rad])",
    )
    i.add_argument("--json", action="store_true", help="machine-readable output (strict JSON)")
    add_set_argument(i)


def cmd_run(args: argparse.Namespace) -> int:
    from mjcbf.app.runner import run_name, run_scenario
    from mjcbf.scenario import load_scenario

    overrides = list(args.overrides)
    if args.video_layout is not None:  # the flag's value wins over the file's and --set's
        overrides.append(f"video.layout={args.video_layout}")
    scn = load_scenario(args.scenario, overrides)
    video = args.video
    if video is None and args.out is not None:  # --out holds everything the run writes
        video = args.out / f"{run_name(scn, not args.no_cbf)}.mp4"
    try:
        out = run_scenario(
            scn,
            args.out or Path("runs"),
            video,
            make_video=not args.no_video,
            cbf=not args.no_cbf,
        )
    except VideoUnavailable as exc:
        print(f"mjcbf: error: {exc}", file=sys.stderr)
        print(
            "mjcbf: the rollout, metrics.json and plots were written; rerun with --no-video "
            "to skip video",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    m = out.metrics
    if m.get("interrupted"):
        return _report_interrupt(m, out.out_dir)
    print(f"wrote {out.out_dir}/ (rollout.npz, metrics.json, plots)")
    if out.video:
        print(f"wrote {out.video}")
    _print_summary(m, presenter_for(scn.case).summary_keys)
    if not m["complete"]:
        print(f"mjcbf: run stopped early: {m['stop_reason']}", file=sys.stderr)
        return EXIT_INTERNAL
    return EXIT_OK


def _report_interrupt(m: dict, out_dir: Path) -> int:
    if not m["complete"]:  # stop_reason: "interrupted at t = ... s"
        what = f"{m['stop_reason'].removeprefix('interrupted ')}; the steps so far are saved"
        what += f" in {out_dir}/"
        flags = "complete false, interrupted true"
    else:  # the filtered run finished; the nominal run, plots or video did not
        during = m.get("interrupted_during", "running the nominal comparison")
        what = f"while {during}; the filtered run is saved in {out_dir}/"
        flags = "interrupted true"
    print(f"mjcbf: interrupted {what} (metrics.json: {flags})", file=sys.stderr)
    return EXIT_INTERRUPTED


def _print_summary(m: dict, case_keys: tuple[tuple[str, str], ...]) -> None:
    def num(v: Any, fmt: str = ".4g") -> str:
        return "n/a" if v is None else format(v, fmt)

    print(
        f"  steps {m['steps']}, max |u| {_rounded(m['max_abs_u'], 4)}, "
        f"min sigma {num(m['min_sigma'])}, min barrier {num(m['min_barrier'])}, "
        f"final task error {num(m['final_task_error'], '.3g')}"
    )
    for key, label in case_keys:
        if key in m:
            print(f"  {label} {num(m[key])}")
    if "comparison" in m:
        for line in effect_lines(m):
            print(f"  {line}")

    _print_deadlock(m)


def _print_deadlock(m: dict) -> None:
    """Safe but stuck: say so, where, and which rows held the arm (mjcbf.sim.deadlock)."""
    reached = m.get("waypoints_reached")
    if reached and not all(reached):
        missed = [k for k, ok in enumerate(reached) if not ok]
        print(f"  waypoints not reached: {missed} (of {len(reached)})")
    if m.get("stuck_time_s"):
        since = m.get("stuck_since_s")
        end = f", and still at the end (since t = {since:.2f} s)" if since is not None else ""
        rows = ", ".join(m.get("stuck_rows") or []) or "none"
        print(
            f"  stuck {m['stuck_time_s']:.2f} s short of a target{end}; rows holding it: {rows} "
            "(expected where the target is singular, beyond reach or past a range; else see "
            "docs/not-stuck.md)"
        )
    for e in m.get("escapes") or []:
        print(f"  escape at t = {e['t']:.2f} s: waypoint {e['waypoint']} along a joint path")
    for d in m.get("detours") or []:
        found = f"{d['via_points']} via-points" if d["found"] else "none found"
        print(
            f"  detour planned at t = {d['t']:.2f} s to waypoint {d['waypoint']}: {found} "
            f"({1e3 * d['planning_time_s']:.0f} ms)"
        )


#: a spike ratio below this is no spike: the nominal run's peak input was not far above the
#: filtered run's
SPIKE_RATIO_SHOWN = 2.0


def effect_lines(m: dict) -> list[str]:
    """What the filter changed, without CBF -> with CBF, from a filtered run's metrics.json:
    the spike ratio where the nominal run spiked, steps below the singular threshold,
    steps outside a joint (state) range and the largest excursion, the peak input against
    its limit."""
    c = m["comparison"]
    lines = ["without CBF -> with CBF:"]
    ratios = np.asarray(c.get("spike_ratio") or [], dtype=float)
    finite = ratios[np.isfinite(ratios)]
    if finite.size and finite.max() >= SPIKE_RATIO_SHOWN:
        j = int(np.nanargmax(np.where(np.isfinite(ratios), ratios, -np.inf)))
        peak_n, peak_f = c["nominal_max_abs_u"][j], m["max_abs_u"][j]
        lines.append(
            f"  peak |u_{j + 1}| {peak_n:.3g} -> {peak_f:.3g}: the nominal spiked "
            f"{finite.max():.3g}x (spike ratio per input {_rounded(ratios.tolist(), 1)})"
        )
    elif finite.size:
        lines.append(
            f"  no input spike without CBF (peak |u| at most {finite.max():.2g}x the filtered "
            "run's)"
        )
    if "steps_below_threshold" in m and "nominal_steps_below_threshold" in c:
        lines.append(
            f"  steps with sigma_min < {m['singular_threshold']:.3g} (singular threshold): "
            f"{c['nominal_steps_below_threshold']} -> {m['steps_below_threshold']} "
            f"of {m['steps']}"
        )
    if "state_limit_violation_steps" in m and "nominal_state_limit_violation_steps" in c:
        lines.append(
            f"  steps outside a joint range: {c['nominal_state_limit_violation_steps']} -> "
            f"{m['state_limit_violation_steps']} (largest excursion "
            f"{c['nominal_max_state_limit_violation']:.3g} -> "
            f"{m['max_state_limit_violation']:.3g})"
        )
    if "peak_input_over_limit" in m and "nominal_peak_input_over_limit" in c:
        lines.append(
            f"  peak input / its limit: {c['nominal_peak_input_over_limit']:.3g} -> "
            f"{m['peak_input_over_limit']:.3g} (1 = at the limit)"
        )
    return lines


def _rounded(values: list[float], decimals: int) -> list[float]:
    """np.round(values, decimals), except that a value too large to round (|v| near the float
    limit, where np.round's scaling overflows to inf) is shown as it is."""
    a = np.asarray(values, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        r = np.round(a, decimals)
    return np.where(np.isfinite(r) | ~np.isfinite(a), r, a).tolist()


def main(argv: list[str] | None = None) -> int:
    parser, commands = make_parser()
    args = parser.parse_args(argv)
    from mjcbf.storage.io import interrupt, interrupt_handled, interrupts_held

    previous = {}
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C and a kill (SIGTERM) save what exists: both raise KeyboardInterrupt, and one
        # lost in a finalizer is raised again at the next checkpoint (mjcbf.storage.io), not
        # printed.
        previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    previous_hook = sys.unraisablehook

    def unraisable(info: Any) -> None:
        if not isinstance(info.exc_value, KeyboardInterrupt):
            previous_hook(info)

    sys.unraisablehook = unraisable
    try:
        from mjcbf.app.gl import import_mujoco

        # Here, so a broken GL backend is handled below; signals are held meanwhile (a
        # KeyboardInterrupt inside a C extension's initialization becomes an ImportError or
        # aborts the interpreter).
        with interrupts_held() as held:
            import_mujoco()
            if args.command == "run":  # the heavy imports too (matplotlib, imageio, scipy)
                import scipy.optimize  # noqa: F401 - the filter's fallback imports it lazily

                import mjcbf.app.runner  # noqa: F401
        if held:
            raise KeyboardInterrupt
        with warnings.catch_warnings():
            if not args.debug and not sys.warnoptions:
                quiet_library_warnings()
            return commands[args.command](args)
    except (ScenarioError, OutputError) as exc:
        if args.debug:
            raise
        print(f"mjcbf: error: {_bounded(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        interrupt_handled()
        print("mjcbf: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if args.debug:
            raise
        print(
            f"mjcbf: internal error: {type(exc).__name__}: {_bounded(exc)} (rerun with --debug "
            "for the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        sys.unraisablehook = previous_hook


#: what dependencies warn about (matplotlib's layout notes, deprecations inside libraries) is
#: not the user's to act on: off stderr unless --debug or a -W option. RuntimeWarning stays:
#: mjcbf handles numpy's floating-point cases itself, and a test turns any left into errors.
QUIET_CATEGORIES = (UserWarning, DeprecationWarning, PendingDeprecationWarning, FutureWarning)


def quiet_library_warnings() -> None:
    """Ignore :data:`QUIET_CATEGORIES` (inside a ``warnings.catch_warnings()`` block)."""
    for category in QUIET_CATEGORIES:
        warnings.filterwarnings("ignore", category=category)


def _bounded(exc: BaseException) -> str:
    """An error's message on one line of at most ERROR_CHARS characters. Messages quote values
    short already (mjcbf.scenario.schema.short_repr); this bounds the rest, e.g. the list of a
    model's 100,000 joint names, or an exception from a dependency."""
    from mjcbf.scenario.schema import short_text

    return short_text(" ".join(str(exc).splitlines()), ERROR_CHARS)


if __name__ == "__main__":
    sys.exit(main())
