"""The command line as a new user meets it (issue 14): --version, help for every argument,
did-you-mean for required keys, MuJoCo's line and element, the file kind, --out holding the
video, sweep base paths, --limit, strict JSON everywhere and one file mode for every output."""

from __future__ import annotations

import argparse
import contextlib
import csv
import importlib.metadata
import io
import json
import os
import stat
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from scenario_files import edited_arm_scenario

import mjcbf
from mjcbf.app.cli import EXIT_OK, EXIT_USAGE, main, make_parser, version_text
from mjcbf.scenario.models import mujoco_error_text
from mjcbf.storage.io import atomic_path, output_mode, write_json

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "scenarios" / "two_link_singularity.yaml"
NEEDLE = ROOT / "scenarios" / "needle_suture.yaml"
SWEEP = ROOT / "sweeps" / "two_link_random.yaml"
MODEL = ROOT / "assets" / "two_link.xml"
NAME = "two_link_singularity"
SMALL_VIDEO = ["--set", "video.width=64", "--set", "video.height=48", "--set", "video.fps=4"]
TINY = {
    "name": "tiny",
    "base": str(ARM),
    "set": {"simulation.duration": 0.5},
    "grid": {"barrier.eps": [0.03, 0.05]},
    "random": {
        "samples": 3,
        "seed": 5,
        "system.initial_state": {"uniform": [[-1.0, 1.0], [0.8, 2.0]], "round": 6},
    },
}


def _call(argv: list) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def _error(argv: list) -> str:
    """The one stderr line of a user error (exit 2, nothing on stdout)."""
    rc, stdout, stderr = _call(argv)
    assert rc == EXIT_USAGE, (rc, stderr)
    assert stdout == "" and stderr.count("\n") == 1, stderr
    assert "Traceback" not in stderr
    return stderr.removeprefix("mjcbf: error: ").removesuffix("\n")


def _scenario(tmp_path: Path, edit, name: str = "s.yaml") -> Path:
    return edited_arm_scenario(tmp_path, edit, name)


def _strict_load(path: Path) -> object:
    def refuse(token: str) -> None:
        raise ValueError(f"{path}: non-strict JSON token {token}")

    return json.loads(path.read_text(), parse_constant=refuse)


@contextlib.contextmanager
def _umask(mask: int) -> Iterator[None]:
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


# --- 1. --version ----------------------------------------------------------------------------
def test_version_prints_the_package_version(capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out == f"mjcbf {importlib.metadata.version('mjcbf')}\n"


def test_version_falls_back_to_the_source_version(monkeypatch) -> None:
    def not_installed(name: str) -> str:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", not_installed)
    assert version_text() == f"mjcbf {mjcbf.__version__}"


# --- 2. help for every argument --------------------------------------------------------------
def _parsers(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _parsers(sub)


def test_every_argument_has_help() -> None:
    parser, commands = make_parser()
    missing, seen = [], set()
    for p in _parsers(parser):
        seen.add(p.prog)
        for action in p._actions:
            if not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"{p.prog}: {action.dest}")
            if isinstance(action, argparse._SubParsersAction):
                missing += [f"{p.prog} {c.dest}" for c in action._choices_actions if not c.help]
    assert missing == []
    assert {f"mjcbf {c}" for c in commands} <= seen  # every subcommand was walked
    assert {"mjcbf run", "mjcbf inspect", "mjcbf sweep", "mjcbf map"} <= seen


# --- 3. did you mean, for required keys ------------------------------------------------------
def _rename(section: str, old: str, new: str):
    def edit(data: dict) -> None:
        node = data[section] if section else data
        node[new] = node.pop(old)

    return edit


@pytest.mark.parametrize(
    ("section", "key", "typo", "expected"),
    [
        (
            "simulation",
            "duration",
            "duraton",
            "simulation.duraton: unknown key (did you mean 'duration'?); "
            "simulation.duration is required",
        ),
        (
            "",
            "simulation",
            "simulaton",
            "simulaton: unknown key (did you mean 'simulation'?); simulation is required",
        ),
        (
            "barrier",
            "eps",
            "epss",
            "barrier.epss: unknown key (did you mean 'eps'?); barrier.eps is required",
        ),
    ],
    ids=["duration", "simulation", "eps"],
)
def test_required_key_misspelt(tmp_path: Path, section, key, typo, expected) -> None:
    path = _scenario(tmp_path, _rename(section, key, typo))
    assert _error(["run", path, "--no-video", "--out", tmp_path / "o"]) == f"{path}: {expected}"


def test_required_key_missing_without_a_look_alike(tmp_path: Path) -> None:
    path = _scenario(tmp_path, _rename("simulation", "duration", "length"))
    # 'length' is nothing like 'duration': no guess, and the unknown key is still named later
    assert (
        _error(["inspect", path, "--state", "0", "1"])
        == f"{path}: simulation.duration: is required"
    )


# --- 4. MuJoCo's line and element ------------------------------------------------------------
BROKEN_MJCF = """<mujoco>
  <worldbody>
    <body name="b">
      <joint name="j" type="hinge"/>
      <geom type="sphere" size="0.1" bogus="1"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_broken_mjcf_keeps_the_line_and_element(tmp_path: Path) -> None:
    xml = tmp_path / "broken.xml"
    xml.write_text(BROKEN_MJCF)
    path = _scenario(tmp_path, lambda d: d["system"].update(model=str(xml)))
    assert _error(["inspect", path, "--state", "0", "1"]) == (
        f"{path}: system.model: {xml}: XML Error: Schema violation: unrecognized attribute: "
        "'bogus' (Element 'geom', line 5)"
    )


@pytest.mark.parametrize(
    ("message", "expected"),
    [
        (
            "XML Error: attribute 'range' does not have enough data\nElement 'joint', line 4\n",
            "XML Error: attribute 'range' does not have enough data (Element 'joint', line 4)",
        ),
        (
            "XML parse error 14:\nError=XML_ERROR_MISMATCHED_ELEMENT ErrorID=14 (0xe) "
            "Line number=4: XMLElement name=geom\n",
            "XML parse error: XML_ERROR_MISMATCHED_ELEMENT (Element 'geom', line 4)",
        ),
        (
            "Error: unknown transmission target 'nope' for actuator id = 0\n"
            "Element name '', id 0, line 8",
            "Error: unknown transmission target 'nope' for actuator id = 0 "
            "(Element name '', id 0, line 8)",
        ),
        ("ParseXML: empty file 'h.xml'", "ParseXML: empty file 'h.xml'"),
        ("", "cannot load"),
    ],
)
def test_mujoco_error_text(message: str, expected: str) -> None:
    assert mujoco_error_text(message) == expected


# --- 5. the file kind ------------------------------------------------------------------------
def test_sweep_file_given_to_run_and_inspect() -> None:
    expected = (
        f"{SWEEP}: this is a sweep file (it has 'base:', no 'system:'), not a scenario: run it "
        "with 'mjcbf sweep'"
    )
    assert _error(["run", SWEEP, "--no-video"]) == expected
    assert _error(["inspect", SWEEP, "--state", "0", "1"]) == expected


def test_scenario_file_given_to_sweep() -> None:
    assert _error(["sweep", ARM, "--dry-run"]) == (
        f"{ARM}: this is a scenario file (it has 'system:', no 'base:'), not a sweep: run it "
        "with 'mjcbf run'; a sweep file names its scenario with 'base:'"
    )


# --- 6. --out holds the video ----------------------------------------------------------------
@pytest.mark.slow
def test_out_holds_the_video_unless_video_is_given(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    short = [ARM, "--set", "simulation.duration=0.5", *SMALL_VIDEO]
    rc, stdout, stderr = _call(["run", *short, "--out", "out", "--no-cbf"])
    assert rc == EXIT_OK, stderr
    assert f"wrote {Path('out') / f'{NAME}-nocbf.mp4'}\n" in stdout
    assert (tmp_path / "out" / f"{NAME}-nocbf.mp4").stat().st_size > 0
    assert not (tmp_path / "videos").exists()
    m = json.loads((tmp_path / "out" / f"{NAME}-nocbf" / "metrics.json").read_text())
    assert m["video"]["path"] == str(Path("out") / f"{NAME}-nocbf.mp4")
    # --video wins over --out; without --out the default stays videos/<name>.mp4
    rc, stdout, stderr = _call(["run", *short, "--out", "out2", "--no-cbf", "--video", "v.mp4"])
    assert rc == EXIT_OK, stderr
    assert "wrote v.mp4\n" in stdout and (tmp_path / "v.mp4").is_file()
    assert not (tmp_path / "out2" / f"{NAME}-nocbf.mp4").exists()
    rc, stdout, stderr = _call(["run", *short, "--no-cbf"])
    assert rc == EXIT_OK, stderr
    assert (tmp_path / "videos" / f"{NAME}-nocbf.mp4").is_file()
    assert (tmp_path / "runs" / f"{NAME}-nocbf" / "metrics.json").is_file()


# --- 7. sweep base paths ---------------------------------------------------------------------
def test_copied_sweep_file_says_where_base_was_looked_for(tmp_path: Path) -> None:
    copy = tmp_path / "copied.yaml"
    copy.write_text(SWEEP.read_text())  # base: ../scenarios/two_link_singularity.yaml
    looked = tmp_path.parent / "scenarios" / "two_link_singularity.yaml"
    assert _error(["sweep", copy, "--dry-run"]) == (
        f"{copy}: base: file not found: {looked} (base is resolved relative to the sweep "
        f"file's folder {tmp_path}; give an absolute path, or copy the base scenario too)"
    )


# --- 8. --limit ------------------------------------------------------------------------------
def _csv_rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def outputs(tmp_path_factory) -> dict[str, Path]:
    """One run (video in --out) and a sweep with --limit 2, all written under umask 027."""
    root = tmp_path_factory.mktemp("polish")
    sweep_file = root / "tiny.yaml"
    sweep_file.write_text(yaml.safe_dump(TINY, sort_keys=False))
    with _umask(0o027):
        run = _call(
            ["run", ARM, "--out", root / "run", "--set", "simulation.duration=0.5", *SMALL_VIDEO]
        )
        sweep = _call(["sweep", sweep_file, "--out", root / "sweeps", "--limit", "2"])
    return {
        "run": (*run, root / "run"),
        "sweep": (*sweep, root / "sweeps" / "tiny"),
        "sweep_file": sweep_file,
    }


@pytest.mark.slow
def test_limit_runs_the_first_n(outputs) -> None:
    rc, stdout, stderr, out = outputs["sweep"]
    assert rc == EXIT_OK, stderr
    assert "sweep tiny: 2 of 6 runs (--limit), 0 already done, 2 to run on process" in stderr
    assert f"wrote {out}/results.csv (2 of 6 runs (--limit)), summary.json" in stdout
    rows = _csv_rows(out / "results.csv")
    assert [r["index"] for r in rows] == ["0", "1"] and {r["status"] for r in rows} == {"ok"}
    assert len(list((out / "runs").glob("*.json"))) == 2
    summary = _strict_load(out / "summary.json")
    assert summary["runs"]["total"] == 2  # type: ignore[index]
    assert summary["runs"]["planned"] == 6 and summary["runs"]["limit"] == 2  # type: ignore[index]
    plan = _strict_load(out / "sweep.json")
    assert plan["planned_runs"] == 6 and len(plan["runs"]) == 2  # type: ignore[index]


@pytest.mark.slow
def test_limit_resumes_and_a_full_sweep_keeps_the_first_runs(outputs, tmp_path: Path) -> None:
    rc, _, _, out = outputs["sweep"]
    assert rc == EXIT_OK
    work = tmp_path / "tiny"
    work.mkdir()
    for f in (out / "runs").glob("*.json"):  # a copy: the module's outputs stay as they are
        (work / "runs").mkdir(exist_ok=True)
        (work / "runs" / f.name).write_bytes(f.read_bytes())
    sweep_file = outputs["sweep_file"]
    rc, stdout, stderr = _call(["sweep", sweep_file, "--out", tmp_path, "--limit", "3"])
    assert rc == EXIT_OK, stderr
    assert "sweep tiny: 3 of 6 runs (--limit), 2 already done, 1 to run" in stderr
    assert "other plans" not in stderr
    assert len(_csv_rows(work / "results.csv")) == 3
    # a smaller limit keeps the stored runs beyond it: they belong to the plan
    rc, stdout, stderr = _call(["sweep", sweep_file, "--out", tmp_path, "--limit", "1"])
    assert rc == EXIT_OK, stderr
    assert "sweep tiny: 1 of 6 runs (--limit), 1 already done, nothing to run\n" in stderr
    assert len(_csv_rows(work / "results.csv")) == 1
    assert len(list((work / "runs").glob("*.json"))) == 3
    rc, stdout, stderr = _call(
        ["sweep", sweep_file, "--out", tmp_path, "--dry-run", "--limit", "4"]
    )
    assert rc == EXIT_OK, stderr
    assert stdout.splitlines()[-1] == f"4 of 6 runs (--limit) of {ARM} (cbf true)"
    assert len(stdout.splitlines()) == 5


@pytest.mark.slow
def test_limit_must_be_positive(outputs) -> None:
    assert (
        _error(["sweep", outputs["sweep_file"], "--limit", "0"]) == "--limit: must be >= 1, got 0"
    )


# --- 9. strict JSON everywhere ---------------------------------------------------------------
@pytest.mark.slow
def test_every_json_output_is_strict(outputs) -> None:
    files = [p for key in ("run", "sweep") for p in outputs[key][3].rglob("*.json")]
    assert len(files) >= 2 + 2 + 2  # metrics.json x2, sweep.json, summary.json, 2 records
    for path in files:
        _strict_load(path)


def test_inspect_json_is_strict_where_a_barrier_is_infinite() -> None:
    rc, stdout, stderr = _call(
        ["inspect", NEEDLE, "--state", "0.0", "0.0", "1.5707963267948966", "--json"]
    )
    assert rc == EXIT_OK, stderr
    assert "Infinity" not in stdout and "NaN" not in stdout
    info = json.loads(stdout, parse_constant=lambda token: pytest.fail(token))
    assert None in info["barriers"].values()  # +inf (no obstacle in reach) is null


def test_bench_json_is_strict(tmp_path: Path, monkeypatch) -> None:
    import mjcbf.app.bench.command as bench

    results = {"x": float("inf"), "y": np.float32("nan"), "z": np.array([1.0, -np.inf]), "n": 3}
    monkeypatch.setattr(bench, "benchmark", lambda scenarios, quick=False: dict(results))
    monkeypatch.setattr(bench, "to_markdown", lambda r: "table")
    rc, stdout, _ = _call(["bench", "--json", tmp_path / "b.json", "--scenarios", ARM])
    assert rc == EXIT_OK and stdout == "table\n"
    data = _strict_load(tmp_path / "b.json")
    assert isinstance(data, dict) and data.pop("command").startswith("mjcbf bench")
    assert data == {"x": None, "y": None, "z": [1.0, None], "n": 3}


# --- 10. inspect's rank from the singular threshold ------------------------------------------
def test_needle_rank_counts_singular_values_above_the_map_threshold() -> None:
    state = ["1e-07", "0.0", "1.5707963267948966"]  # sigma_min 5.6e-8, threshold 1e-3
    rc, stdout, stderr = _call(["inspect", NEEDLE, "--state", *state])
    assert rc == EXIT_OK, stderr
    assert "rank 2 of 3 (DEFICIENT: sigma_min 5.6e-08 <= 0.001 = barrier.map.threshold)\n" in stdout
    assert "rank 3" not in stdout
    rc, stdout, _ = _call(["inspect", NEEDLE, "--state", *state, "--json"])
    info = json.loads(stdout)
    assert info["rank"] == 2 and info["full_rank"] is False and info["numerical_rank"] == 3
    assert info["singular_threshold"] == 1e-3
    assert info["singular_threshold_from"] == "barrier.map.threshold"


def test_arm_rank_counts_singular_values_above_sqrt_eps() -> None:
    rc, stdout, _ = _call(["inspect", ARM, "--state", "0.3", "0.01"])  # sigma_min 0.0045
    assert rc == EXIT_OK
    assert "rank 1 of 2 (DEFICIENT: sigma_min 0.00447 <= 0.224 = sqrt(barrier.eps))\n" in stdout
    rc, stdout, _ = _call(["inspect", ARM, "--state", "0.3", "1.0"])
    assert "rank 2 of 2 (full: sigma_min 0.426 > 0.224 = sqrt(barrier.eps))\n" in stdout


# --- 11. one file mode for every output ------------------------------------------------------
def _modes(root: Path) -> dict[str, int]:
    return {
        str(p.relative_to(root)): stat.S_IMODE(p.stat().st_mode)
        for p in root.rglob("*")
        if p.is_file()
    }


@pytest.mark.slow
def test_every_output_has_the_umask_mode(outputs) -> None:
    rc, stdout, stderr, run_dir = outputs["run"]
    assert rc == EXIT_OK, stderr
    modes = _modes(run_dir)
    assert f"{NAME}.mp4" in modes and f"{NAME}/rollout.npz" in modes
    assert f"{NAME}/joints.png" in modes and f"{NAME}-nocbf/metrics.json" in modes
    sweep_modes = _modes(outputs["sweep"][3])
    assert "results.csv" in sweep_modes and "sweep.log" in sweep_modes
    assert {**modes, **sweep_modes} == dict.fromkeys({**modes, **sweep_modes}, 0o640)


def test_singular_map_file_and_cache_have_the_umask_mode(tmp_path: Path) -> None:
    from mjcbf.cases.needle.magnetics import CoilArray
    from mjcbf.cases.needle.singular_map import MapGrid, build_singular_map

    grid = MapGrid(workspace_radius=0.0175, nx=5, ny=5, ntheta=4)
    with _umask(0o027):
        smap = build_singular_map(
            CoilArray.planar_ring(), 0.0383, 0.151, 7e-7, grid, 1e-3, cache_dir=tmp_path / "cache"
        )
        smap.save(tmp_path / "out" / "singular_points.npz")
    modes = _modes(tmp_path)
    assert len(modes) == 2 and set(modes.values()) == {0o640}, modes  # mkstemp's would be 0600


def test_atomic_path_gives_the_umask_mode_whoever_made_the_file(tmp_path: Path) -> None:
    for mask, mode in ((0o022, 0o644), (0o077, 0o600), (0o002, 0o664)):
        with _umask(mask):
            assert output_mode() == mode
            with atomic_path(tmp_path / "a.bin") as tmp:
                tmp.write_bytes(b"x")
                os.chmod(tmp, 0o600)  # as tempfile.mkstemp makes it
            write_json(tmp_path / "b.json", {"v": float("nan")})
        assert stat.S_IMODE((tmp_path / "a.bin").stat().st_mode) == mode
        assert stat.S_IMODE((tmp_path / "b.json").stat().st_mode) == mode
        assert _strict_load(tmp_path / "b.json") == {"v": None}
