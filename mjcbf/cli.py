"""Command line: ``mjcbf run`` and ``mjcbf inspect`` (names and flags are a stable interface).

Exit codes: 0 success, 2 user error (bad scenario, flag or file), 1 internal error.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from pathlib import Path

import numpy as np

from mjcbf.schema import ScenarioError

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse exits with 2 too; keep its one-line style
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def make_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="mjcbf", description="Singularity avoidance with control barrier functions")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("run", help="simulate a scenario; write rollout, metrics, plots and video")
    r.add_argument("scenario", type=Path)
    r.add_argument("--out", type=Path, default=Path("runs"), help="output root (default runs/)")
    r.add_argument(
        "--video",
        type=Path,
        default=None,
        help="MP4 path (default videos/<scenario name>[-nocbf].mp4)",
    )
    r.add_argument("--no-video", action="store_true", help="skip rendering")
    r.add_argument("--no-cbf", action="store_true", help="run the nominal controller only")
    r.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key, e.g. --set barrier.eps=0.02 (repeatable)",
    )

    mp = sub.add_parser("map", help="singular map of a magnetic-needle scenario (cached)")
    mp.add_argument("scenario", type=Path)
    mp.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (default runs/<scenario name>-map/)",
    )
    mp.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")

    i = sub.add_parser("inspect", help="phi, singular values, eigenvalues and barriers at a state")
    i.add_argument("scenario", type=Path)
    i.add_argument("--state", type=float, nargs="+", required=True, metavar="V")
    i.add_argument("--json", action="store_true", help="machine-readable output")
    i.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")

    from mjcbf.compare import add_parser as add_compare_parser  # light: heavy imports run later

    add_compare_parser(sub)

    from mjcbf.sweep import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    from mjcbf.bench import add_parser as add_bench_parser

    add_bench_parser(sub)
    return p


def cmd_run(args) -> int:
    from mjcbf.render import VideoUnavailable
    from mjcbf.runner import run_scenario
    from mjcbf.scenario import load_scenario

    scn = load_scenario(args.scenario, args.overrides)
    try:
        out = run_scenario(
            scn, args.out, args.video, make_video=not args.no_video, cbf=not args.no_cbf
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
        if not m["complete"]:  # stop_reason: "interrupted at t = ... s"
            what = f"{m['stop_reason'].removeprefix('interrupted ')}; the steps so far are saved"
            what += f" in {out.out_dir}/"
            flags = "complete false, interrupted true"
        else:  # the filtered run finished; the nominal run, plots or video did not
            during = m.get("interrupted_during", "running the nominal comparison")
            what = f"while {during}; the filtered run is saved in {out.out_dir}/"
            flags = "interrupted true"
        print(f"mjcbf: interrupted {what} (metrics.json: {flags})", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"wrote {out.out_dir}/ (rollout.npz, metrics.json, plots)")
    if out.video:
        print(f"wrote {out.video}")

    def num(v, fmt=".4g"):
        return "n/a" if v is None else format(v, fmt)

    print(
        f"  steps {m['steps']}, max |u| {np.round(m['max_abs_u'], 4).tolist()}, "
        f"min sigma {num(m['min_sigma'])}, min barrier {num(m['min_barrier'])}, "
        f"final task error {num(m['final_task_error'], '.3g')}"
    )
    for key, label in (
        ("rms_position_error_mm", "RMS position error [mm]"),
        ("rms_orientation_error_rad", "RMS orientation error [rad]"),
        ("max_current_A", "max current [A]"),
    ):
        if key in m:
            print(f"  {label} {num(m[key])}")
    if "comparison" in m:
        print(
            "  spike ratio (without / with CBF) "
            f"{np.round(m['comparison']['spike_ratio'], 1).tolist()}"
        )
    if not m["complete"]:
        print(f"mjcbf: run stopped early: {m['stop_reason']}", file=sys.stderr)
        return EXIT_INTERNAL
    return EXIT_OK


def cmd_map(args) -> int:
    from mjcbf.build import build_singular_map, build_singular_obstacles
    from mjcbf.render import text_progress
    from mjcbf.scenario import load_scenario
    from mjcbf.singular_map import plot_singular_map

    scn = load_scenario(args.scenario, args.overrides)
    if scn.system_type != "magnetic_needle":
        raise ScenarioError(
            f"{scn.file}: system.type: 'mjcbf map' needs a magnetic_needle scenario, "
            f"got '{scn.system_type}'"
        )
    out = args.out or Path("runs") / f"{scn.name}-map"
    smap = build_singular_map(scn, progress=text_progress("singular map"))
    smap.save(out / "singular_points.npz")
    plot_singular_map(smap, out / "singular_points.png")
    _, geometry = build_singular_obstacles(scn, log=sys.stderr)
    kinds = [o.kind for o in geometry.obstacles.obstacles]
    print(
        f"wrote {out}/singular_points.npz ({len(smap.points)} of {smap.grid_size} grid poses "
        f"with sigma_min < {smap.threshold:g}) and singular_points.png"
    )
    print(
        f"  obstacles: {kinds.count('mesh')} meshes "
        f"({geometry.obstacles.n_triangles} triangles), {kinds.count('point')} points"
    )
    return EXIT_OK


def needle_details(system, state: np.ndarray) -> dict:
    """The rig's parameters and maps at a state (public keys of 'inspect --json')."""
    coils = system.coils
    return {
        "coils": [
            {
                "position": coils.positions[c].tolist(),
                "moment_per_amp": coils.moments_per_amp[c].tolist(),
            }
            for c in range(coils.count)
        ],
        "needle_moment": system.needle_moment,
        "drag": {"translational": system.c_t, "rotational": system.c_r},
        "actuation_matrix": system.actuation_matrix(state).tolist(),
        "velocity_map": system.input_matrix(state).tolist(),
    }


def inspect_state(scn, state: np.ndarray) -> dict:
    from mjcbf.build import build_barriers, build_system
    from mjcbf.singularity import analyze, gram_side

    system = build_system(scn)
    if len(state) != system.n_state:
        raise ScenarioError(
            f"{scn.file}: --state: expected {system.n_state} values (the state x), got {len(state)}"
        )
    barriers = build_barriers(scn, system)
    rep = analyze(system.compute_phi(state))
    values = {}
    for b in barriers:
        bv = b.evaluate(system, state)
        values.update({label: float(h) for label, h in zip(b.labels, bv.h, strict=True)})
    side = gram_side(system.n_task, system.n_input)
    info = {
        "scenario": scn.name,
        "state": state.tolist(),
        "task": system.task(state).tolist(),
        "phi": rep.phi.tolist(),
        "singular_values": rep.singular_values.tolist(),
        "M": "phi phi^T" if side == "left" else "phi^T phi",
        "eigenvalues": rep.eigenvalues.tolist(),
        "rank": rep.rank,
        "full_rank": rep.full_rank,
        "barriers": values,
        "eps": scn.barrier.eps,
    }
    if scn.system_type == "magnetic_needle":
        info.update(needle_details(system, state))
    return info


def cmd_inspect(args) -> int:
    from mjcbf.scenario import load_scenario

    scn = load_scenario(args.scenario, args.overrides)
    info = inspect_state(scn, np.array(args.state, dtype=float))
    if args.json:
        print(json.dumps(info, indent=2))
        return EXIT_OK
    np.set_printoptions(precision=6, suppress=False)
    print(f"scenario {info['scenario']}, state x = {info['state']}")
    print(f"task z = {np.array(info['task'])}")
    print(f"phi =\n{np.array(info['phi'])}")
    print(f"singular values of phi: {np.array(info['singular_values'])}")
    print(f"eigenvalues of M = {info['M']}: {np.array(info['eigenvalues'])}")
    print(f"rank {info['rank']} ({'full' if info['full_rank'] else 'DEFICIENT'})")
    for label, h in info["barriers"].items():
        print(f"barrier {label}: h = {h:.6g}{'  (outside the safe set)' if h < 0 else ''}")
    return EXIT_OK


def cmd_compare(args) -> int:
    from mjcbf.compare import run_compare

    return run_compare(args)


def main(argv: list[str] | None = None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    from mjcbf.io import interrupt, interrupt_handled

    previous = {}
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C and a kill (SIGTERM) save what exists: both raise KeyboardInterrupt, and one
        # lost in a finalizer is raised again at the next checkpoint (mjcbf.io), not printed.
        previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    previous_hook = sys.unraisablehook

    def unraisable(info):
        if not isinstance(info.exc_value, KeyboardInterrupt):
            previous_hook(info)

    sys.unraisablehook = unraisable
    try:
        from mjcbf import import_mujoco
        from mjcbf.io import interrupts_held

        # Here, so a broken GL backend is handled below; signals are held meanwhile (a
        # KeyboardInterrupt inside a C extension's initialization becomes an ImportError or
        # aborts the interpreter).
        with interrupts_held() as held:
            import_mujoco()
            if args.command == "run":  # the heavy imports too (matplotlib, imageio, scipy)
                import scipy.optimize  # noqa: F401 - the filter's fallback imports it lazily

                import mjcbf.runner  # noqa: F401
        if held:
            raise KeyboardInterrupt
        commands = {"run": cmd_run, "map": cmd_map, "inspect": cmd_inspect, "compare": cmd_compare}
        from mjcbf.sweep import run_sweep

        commands["sweep"] = run_sweep
        from mjcbf.bench import run_bench

        commands["bench"] = run_bench
        return commands[args.command](args)
    except ScenarioError as exc:
        if args.debug:
            raise
        print(f"mjcbf: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        interrupt_handled()
        print("mjcbf: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if args.debug:
            raise
        print(
            f"mjcbf: internal error: {type(exc).__name__}: {exc} (rerun with --debug for the "
            "traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        sys.unraisablehook = previous_hook


if __name__ == "__main__":
    sys.exit(main())
