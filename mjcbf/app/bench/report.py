"""The report of ``mjcbf bench``: each acceptance target measured and met or not, and the
results as Markdown tables."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from mjcbf.app.bench.pieces import piece_labels
from mjcbf.app.bench.qp_replay import EXACT_TOL
from mjcbf.app.presenters.base import presenter_for
from mjcbf.scenario.registry import get_case
from mjcbf.storage.io import atomic_path, check_target

BEGIN, END = "<!-- BEGIN mjcbf bench -->", "<!-- END mjcbf bench -->"
#: targets that are not a case's: the default solver path against the fastest exact solver,
#: and offscreen rendering
DEFAULT_VS_FASTEST_EXACT = 2.0
RENDER_FPS_640X480_FAST = 100.0


def _target(what: str, limit: float, measured: Any, met: bool, note: str = "") -> dict:
    return {"target": what, "limit": limit, "measured": measured, "met": met, "note": note}


def evaluate_targets(results: dict) -> list[dict]:
    """Each acceptance target of the benchmarks: measured, and met or not."""
    out = []
    for s in results["scenarios"]:
        bench = presenter_for(get_case(s["system_type"])).bench
        target = lambda key, s=s, bench=bench: bench.target(s["name"], key)  # noqa: E731
        if target("filter_us") is not None:
            out.append(_filter_target(s, target("filter_us")))
        if target("loop_over_filter") is not None:
            out.append(_loop_target(s, target("loop_over_filter")))
        if target("real_time_factor") is not None:
            out.append(_real_time_target(s, target("real_time_factor")))
        peers = s.get("peers") or {}
        if "mink" in peers:
            out.append(_peer_target(s))
        if "mjcbf_torque" in peers:
            out.append(_torque_target(s))
        default_path = _default_path_target(s)
        if default_path is not None:
            out.append(default_path)
        out.append(_exactness_target(s))
        if target("run_with_video_s") is not None:
            out.append(_run_with_video_target(s, target("run_with_video_s"), results["quick"]))
    if results.get("render"):
        out.append(_render_target(results))
    return out


def _filter_target(s: dict, limit: float) -> dict:
    fr = s["filter_in_rollout"]
    med = fr["all"]["median_us"]
    return _target(
        f"{s['name']}: filter step median [us]",
        limit,
        med,
        med is not None and med <= limit,
        f"in the rollout (SafetyFilter.filter as recorded); solving steps "
        f"{_fmt(fr['solving']['median_us'])} us, inactive "
        f"{_fmt(fr['inactive']['median_us'])} us",
    )


def _loop_target(s: dict, limit: float) -> dict:
    sim, fr = s["simulation"], s["filter_in_rollout"]
    loop, flt = sim["mean_loop_step_us"], fr.get("mean_us")
    ratio = loop / flt if loop and flt else None
    return _target(
        f"{s['name']}: whole loop step / filter step (means)",
        limit,
        ratio,
        ratio is not None and ratio <= limit,
        f"loop {_fmt(loop)} us (simulate: nominal, filter, logging, physics), filter "
        f"{_fmt(flt)} us; the rest of the loop = {_fmt(ratio - 1 if ratio else None)} x the filter",
    )


def _real_time_target(s: dict, limit: float) -> dict:
    sim = s["simulation"]
    rtf = sim["real_time_factor"]
    return _target(
        f"{s['name']}: simulation real-time factor (at least)",
        limit,
        rtf,
        rtf >= limit,
        f"simulate_scenario with the filter, {_fmt(sim['mean_loop_step_us'])} us per "
        f"{s.get('control_dt_ms', 'n/a')} ms step",
    )


def _peer_target(s: dict) -> dict:
    step, mink = s["control_step"], s["peers"]["mink"]
    ratio = step["median_us"] / mink["median_us"]
    with_limit = s["peers"].get("mink_singularity_limit") or {}
    return _target(
        f"{s['name']}: mjcbf step median / mink step median (at most)",
        1.0,
        ratio,
        ratio <= 1.0,
        f"mjcbf {_fmt(step['median_us'])} us (min sigma kept by the filter), mink "
        f"{' + '.join(mink['limits'])} {_fmt(mink['median_us'])} us (min sigma "
        f"{_fmt(mink['min_sigma'])}); mink + SingularityLimit {_fmt(with_limit.get('median_us'))}"
        f" us (min sigma {_fmt(with_limit.get('min_sigma'))})",
    )


#: the torque-level filter call of a 7-joint arm, at most [us] (1 kHz)
TORQUE_FILTER_US = 1000.0


def _torque_target(s: dict) -> dict:
    torque = s["peers"]["mjcbf_torque"]
    med = torque.get("filter_median_us")
    return _target(
        f"{s['name']}: torque-level filter call median [us]",
        TORQUE_FILTER_US,
        med,
        med is not None and med <= TORQUE_FILTER_US,
        f"ArmDynamics.update + TorqueSafetyFilter.filter, p90 "
        f"{_fmt(torque.get('filter_p90_us'))} us; whole torque step "
        f"{_fmt(torque['median_us'])} us against the velocity-level step "
        f"{_fmt(s['control_step']['median_us'])} us and mink's "
        f"{_fmt((s['peers'].get('mink') or {}).get('median_us'))} us in lockstep; least "
        f"sigma_min {_fmt(torque['min_sigma'])}, {torque['relaxed_steps']} relaxed steps",
    )


def _default_path_target(s: dict) -> dict | None:
    """The default solver path against the fastest exact solver on the recorded QPs."""
    rows = [r for r in s["solvers"]["solvers"] if r.get("median_us") is not None]
    default = next((r for r in rows if r["key"] == "mjcbf_default"), None)
    alone = next((r for r in rows if r["key"] == "proxsuite"), None)
    exact = [r for r in rows if r["within_tol"] and r["key"] != "mjcbf_default"]
    if not (default and exact):
        return None
    best = min(exact, key=lambda r: r["median_us"])
    ratio = default["median_us"] / best["median_us"]
    note = (
        f"default path {_fmt(default['median_us'])} us, "
        f"{'exact' if default['within_tol'] else 'NOT within tolerance'}; fastest "
        f"exact: {best['label']} ({_fmt(best['median_us'])} us)"
    )
    general = [r for r in exact if not r["key"].startswith("closed_form")]
    if general:
        gbest = min(general, key=lambda r: r["median_us"])
        if gbest is not best:
            note += f"; fastest general QP solver: {gbest['label']} ({_fmt(gbest['median_us'])} us)"
    if alone:
        note += (
            f"; ProxSuite alone {_fmt(alone['median_us'])} us = "
            f"{alone['median_us'] / best['median_us']:.1f}x the fastest"
        )
    return _target(
        f"{s['name']}: default solver path median / fastest exact solver",
        DEFAULT_VS_FASTEST_EXACT,
        ratio,
        bool(default["within_tol"]) and ratio <= DEFAULT_VS_FASTEST_EXACT,
        note,
    )


def _exactness_target(s: dict) -> dict:
    solvers = s["solvers"]["solvers"]
    failing = [r["label"] for r in solvers if r.get("within_tol") is False]
    computed = all(
        r["max_abs_error"] is not None or r.get("failures") or not r["applicable"]
        for r in solvers
        if r["available"] and r["applicable"]
    )
    return _target(
        f"{s['name']}: every answer within {EXACT_TOL:g} of exact, or marked failing",
        EXACT_TOL,
        len(failing),
        computed,
        ("failing: " + "; ".join(failing)) if failing else "all within tolerance",
    )


def _run_with_video_target(s: dict, limit: float, quick: bool) -> dict:
    rv = s["run_with_video"]
    cli = s.get("cli_run")
    measured = cli["wall_s"] if cli else rv["wall_s"]
    return _target(
        f"{s['name']}: whole run with video [s]"
        + (" (quick: shortened, not the target run)" if quick else ""),
        limit,
        measured,
        (not quick) and measured <= limit,
        f"new process (mjcbf run) {_fmt(cli['wall_s'] if cli else None)} s{_video_share(cli)}"
        "; in-process "
        f"run_scenario {_fmt(rv['wall_s'])} s, of which video {_fmt(rv['video_s'])} s "
        f"({rv['video_frames']} frames), plots {_fmt(rv['plots_s'])} s, simulations "
        f"{_fmt(rv['simulate_both_runs_s'])} s",
    )


def _render_target(results: dict) -> dict:
    rend = results["render"]
    short = next(
        r
        for r in rend["results"]
        if r["quality"] == "fast" and (r["width"], r["height"]) == (640, 480)
    )
    shown = next((s for s in results["scenarios"] if s["name"] == rend["scenario"]), None)
    whole = shown["run_with_video"] if shown else None
    if whole and whole["video_config"] == "640x480 fast" and whole["video_render_fps"]:
        measured, where = whole["video_render_fps"], f"the whole video of {rend['scenario']}"
    else:
        measured, where = short["video_render_fps"], "a short video"
    return _target(
        f"offscreen render fps, 640x480, 'fast' ({rend['scenario']} video, as mjcbf renders it)",
        RENDER_FPS_640X480_FAST,
        measured,
        measured >= RENDER_FPS_640X480_FAST,
        f"Renderer.render in {where}; short video ({short['frames']} frames) "
        f"{_fmt(short['video_render_fps'])} fps; the model alone "
        f"{_fmt(short['render_fps'])} fps",
    )


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if not math.isfinite(x):
        return str(x)
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
        return f"{x:.2e}"
    return f"{x:.{digits}g}" if abs(x) < 10**digits else f"{x:.0f}"


def to_markdown(results: dict) -> str:
    """The results as Markdown tables."""
    L = _header(results)
    L += _filter_tables(results)
    L += _run_table(results)
    L += _step_table(results)
    L += _solver_tables(results)
    L += _render_table(results)
    return "\n".join(L) + "\n"


def _header(results: dict) -> list[str]:
    """Command, machine, versions, targets and contention."""
    L: list[str] = []
    meta, mach, v = results["meta"], results["meta"]["machine"], results["meta"]["versions"]
    env = mach["openblas_coretype_env"]
    coretype = f"= {env}" if mach["openblas_coretype_set"] else "not set"
    gl = (results.get("render") or {}).get("gl_renderer") or "n/a"
    quick = " (QUICK smoke mode: shortened runs, not the reference numbers)"
    L.append(
        f"Generated by `{results['command']}` on {meta['date']}"
        + (quick if results["quick"] else "")
        + f", {results['wall_s']:.0f} s."
    )
    L.append("")
    L.append(
        f"Machine: {mach['cpu']}, {mach['logical_cores']} logical cores "
        f"({mach['usable_cores']} usable), {mach['memory_gib']} GiB, {mach['platform']}; "
        f"OPENBLAS_CORETYPE {coretype} (OpenBLAS detected {mach['openblas_core_detected']}); "
        f"MUJOCO_GL={mach['mujoco_gl']}; GL renderer {gl}. "
        f"Load average (1 min) at start {mach['load_average_start'][0]:.2f}, at end "
        f"{mach['load_average_end'][0]:.2f}."
    )
    L.append("")
    L.append("Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ".")
    L.append("")
    L.append("### Targets")
    L.append("")
    L.append("| target | limit | measured | met | detail |")
    L.append("| --- | --- | --- | --- | --- |")
    for t in results["targets"]:
        L.append(
            f"| {t['target']} | {_fmt(t['limit'])} | {_fmt(t['measured'])} | "
            f"{'**yes**' if t['met'] else '**no**'} | {t['note']} |"
        )
    L.append("")
    L.append(
        "Contention: CPU used by other processes while each section ran, in cores (of "
        f"{mach['logical_cores']}), from /proc/stat minus this process and its children; "
        "above ~0.1 the section's timings are inflated by sharing the cores. Speed probe: "
        "median of one 2x2 numpy matmul (the unit of the filter's cost), "
        f"{_fmt(mach['speed_probe_us_start'])} us at the start."
    )
    L.append("")
    L.append(
        "| section | wall [s] | own CPU [s] | other processes [cores] | steal [cores] | "
        "speed probe at end [us] |"
    )
    L.append("| --- | --- | --- | --- | --- | --- |")
    for sec in results.get("sections", []):
        L.append(
            f"| {sec['section']} | {_fmt(sec['wall_s'])} | {_fmt(sec['cpu_s'])} | "
            f"{sec['other_processes_cores']:.2f} | {sec['steal_cores']:.2f} | "
            f"{_fmt(sec['speed_probe_us_end'])} |"
        )
    L.append("")
    return L


def _filter_tables(results: dict) -> list[str]:
    """One table per scenario: the filter step's pieces."""
    L: list[str] = []
    labels = piece_labels()
    for s in results["scenarios"]:
        fr, bd = s["filter_in_rollout"], s["filter_breakdown"]
        L.append(f"### Filter step: {s['name']}")
        L.append("")
        per = ", ".join(_fmt(m) for m in fr.get("per_rollout_median_us", []))
        L.append(
            f"{fr['steps']} control steps, {fr['solver_calls']} of them call the solver; the "
            f"rollout rows pool {fr.get('rollouts', 1)} rollouts (medians {per} us). Pieces "
            f"timed one by one on {bd['states']} rollout states x {bd['passes']} passes "
            f"(perf_counter_ns)."
        )
        L.append("")
        L.append("| piece | median [us] | p99 [us] | samples |")
        L.append("| --- | --- | --- | --- |")
        for key, label in labels.items():
            st = bd["pieces"].get(key)
            if st is None:
                L.append(f"| {label} | n/a | n/a | 0 |")
                continue
            if key == "filter_call_replay":
                qs = fr["qp_solve"]
                L.append(
                    f"| QP solve (default path, in the rollout) | {_fmt(qs['median_us'])} | "
                    f"{_fmt(qs['p99_us'])} | {qs['n']} |"
                )
            L.append(f"| {label} | {_fmt(st['median_us'])} | {_fmt(st['p99_us'])} | {st['n']} |")
        for key, label in (
            ("all", "**whole filter call, in the rollout (target)**"),
            ("solving", "  steps that call the solver"),
            ("inactive", "  steps where v is already safe"),
        ):
            st = fr[key]
            L.append(f"| {label} | {_fmt(st['median_us'])} | {_fmt(st['p99_us'])} | {st['n']} |")
        L.append("")
    return L


def _run_table(results: dict) -> list[str]:
    """Whole runs: real-time factors, with and without video."""
    L: list[str] = []
    L.append("### Whole runs")
    L.append("")
    L.append(
        "RTF = simulated time / wall time. Without video: `simulate_scenario` (the filtered run "
        "alone). With video: `run_scenario` in this process (filtered and nominal runs, files, "
        "plots, MP4), split into its phases; `mjcbf run` of the scenarios with a whole-run "
        "target is also timed in a new process (imports included)."
    )
    L.append("")
    L.append(
        "| scenario | simulated [s] | RTF without video | mean loop step [us] | with video: "
        "wall [s] | RTF | both simulations [s] | plots [s] | video [s] | frames (config) | "
        "render fps in the video | `mjcbf run`, new process [s] |"
    )
    L.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for s in results["scenarios"]:
        sim, rv = s["simulation"], s["run_with_video"]
        cli = s.get("cli_run")
        L.append(
            f"| {s['name']} | {_fmt(sim['simulated_s'])} | {_fmt(sim['real_time_factor'])} | "
            f"{_fmt(sim['mean_loop_step_us'])} | {_fmt(rv['wall_s'])} | "
            f"{_fmt(rv['real_time_factor'])} | {_fmt(rv['simulate_both_runs_s'])} | "
            f"{_fmt(rv['plots_s'])} | {_fmt(rv['video_s'])} | {rv['video_frames']} "
            f"({rv['video_config']}) | {_fmt(rv['video_render_fps'])} | "
            f"{_fmt(cli['wall_s']) if cli else 'n/a'}{_video_share(cli)} |"
        )
    L.append("")
    return L


def _video_share(cli: dict | None) -> str:
    """' (video 4.2 s, 61 %)' of a timed ``mjcbf run``, where its metrics.json said."""
    if not cli or cli.get("video_share") is None:
        return ""
    return f" (video {_fmt(cli['video_s'])} s, {100 * cli['video_share']:.0f} %)"


def _step_table(results: dict) -> list[str]:
    """The control step, mjcbf's and the peer tools' on the same path."""
    rows = [s for s in results["scenarios"] if s.get("control_step")]
    if not rows:
        return []
    L = ["### Control step, and peer tools on the same path", ""]
    L.append(
        f"mjcbf: {rows[0]['control_step']['definition']}. mink: `set_target` at a new "
        "waypoint, `solve_ik` (FrameTask toward the waypoint's pose, gain kp dt; DAQP) and "
        "`integrate_inplace`, with its ConfigurationLimit and VelocityLimit (the scenario's "
        "velocity box), then also with `mjcbf.integrations.mink.SingularityLimit`. mjcbf torque "
        "level: the arm torque controlled (servos made motors), `dynamics.update`, an "
        "operational-space PD, `TorqueSafetyFilter.filter` and the physics steps of a period "
        "(its update and filter call alone in the targets). Medians over every step of every run; "
        "sigma_min is the least over the path."
    )
    L.append("")
    L.append(
        "| scenario | step | median [us] | p90 [us] | runs (their medians [us]) | min sigma | "
        "ratio to mjcbf |"
    )
    L.append("| --- | --- | --- | --- | --- | --- | --- |")
    for s in rows:
        st = s["control_step"]
        items = [("mjcbf (nominal + filter + integrate)", st, None)]
        peers = s.get("peers") or {}
        if "skipped" in peers:
            L.append(f"| {s['name']} | peers skipped: {peers['skipped']} | | | | | |")
        for key, label in (
            ("mink", "mink, joint + velocity limits"),
            ("mink_singularity_limit", "mink + SingularityLimit"),
            ("mjcbf_torque", "mjcbf torque level (OSC + TorqueSafetyFilter + physics)"),
        ):
            if key in peers:
                items.append((label, peers[key], peers[key].get("min_sigma")))
        for label, d, sigma in items:
            per = ", ".join(_fmt(v) for v in d["per_run_median_us"])
            L.append(
                f"| {s['name']} | {label} | {_fmt(d['median_us'])} | {_fmt(d['p90_us'])} | "
                f"{d['runs']} ({per}) | {_fmt(sigma) if sigma is not None else 'see filter'} | "
                f"{_fmt(d['median_us'] / st['median_us'])} |"
            )
    L.append("")
    return L


def _solver_tables(results: dict) -> list[str]:
    """One table per scenario: every solver on the recorded QPs."""
    L: list[str] = []
    for s in results["scenarios"]:
        sv = s["solvers"]
        ref = sv["reference"]
        L.append(f"### Solvers: {s['name']}")
        L.append("")
        if not sv["problems"]:
            L.append("No QP reached the solver in this rollout.")
            L.append("")
            continue
        L.append(
            f"{sv['problems']} QPs recorded from the rollout ({sv['n_variables']} variables, "
            f"{sv['n_rows']} rows{', box bounds' if sv['box'] else ''}), replayed in order. "
            f"Exact reference: {ref['method']}; largest KKT residual "
            f"{_fmt(ref['max_kkt_residual'])}, "
            f"largest difference from DAQP {_fmt(ref['max_abs_diff_daqp'])}. Error = max over "
            f"QPs of max_i |x_i - x_exact_i|; tolerance {sv['tolerance']:g}."
        )
        L.append("")
        L.append(
            "| solver | settings | median [us] | p99 [us] | max abs error | ratio to default "
            "| within 1e-6 |"
        )
        L.append("| --- | --- | --- | --- | --- | --- | --- |")
        for r in sv["solvers"]:
            if r.get("median_us") is None:
                L.append(f"| {r['label']} | {r['settings']} | {r['note']} | | | | |")
                continue
            ok = "yes" if r["within_tol"] else "**no**"
            if r.get("failures"):
                ok += f" ({r['failures']} of {r['problems']} failed)"
            L.append(
                f"| {r['label']} | {r['settings']} | {_fmt(r['median_us'])} | "
                f"{_fmt(r['p99_us'])} | {_fmt(r['max_abs_error'])} | "
                f"{_fmt(r['ratio_to_default'])} | {ok} |"
            )
        L.append("")
    return L


def _render_table(results: dict) -> list[str]:
    """Offscreen rendering and encoding."""
    L: list[str] = []
    rend = results.get("render")
    if rend:
        L.append(f"### Rendering ({rend['scenario']}, offscreen)")
        L.append("")
        L.append(
            "render = the offscreen renderer alone (mjr_render + readPixels); plain = the model "
            "only; video scene = inside `render_video` with the case's video decorations; "
            "encode = libx264 through imageio as `render_video` does (wall, and ffmpeg CPU); "
            "video = the whole `render_video` call (render + scene + encode)."
        )
        L.append("")
        L.append(
            "| preset | resolution | render fps, plain | render fps, video scene | scene update "
            "[ms] | x264 preset | encode fps | encode CPU [ms/frame] | video fps (all) |"
        )
        L.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for r in rend["results"]:
            L.append(
                f"| {r['quality']} | {r['width']}x{r['height']} | {_fmt(r['render_fps'])} | "
                f"{_fmt(r['video_render_fps'])} | {_fmt(r['scene_update_ms_per_frame'])} | "
                f"{r['x264_preset']} | {_fmt(r['encode_fps'])} | "
                f"{_fmt(r['encode_cpu_ms_per_frame'])} | {_fmt(r['video_wall_fps'])} |"
            )
        L.append("")
    return L


def write_markdown(path: Path, body: str) -> None:
    """Write the generated block; text of an existing file outside its markers is kept."""
    block = f"{BEGIN}\n{body}{END}\n"
    text = block
    check_target(path)
    if path.is_file():
        old = path.read_text()
        if BEGIN in old and END in old:
            head, rest = old.split(BEGIN, 1)
            tail = rest.split(END, 1)[1].lstrip("\n")
            text = head + block + ("\n" + tail if tail else "")
        else:
            text = "# Benchmarks\n\n" + block
    else:
        text = "# Benchmarks\n\n" + block
    with atomic_path(path) as tmp:  # never through a link, never half-written
        tmp.write_text(text)
