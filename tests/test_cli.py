"""The command line, called in-process: outputs of ``run``, ``inspect``, and user errors."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
from scenario_files import edited_arm_scenario

from mjcbf.app.cli import EXIT_INTERNAL, EXIT_OK, EXIT_USAGE, main

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "scenarios" / "two_link_singularity.yaml"
MODEL = ROOT / "assets" / "two_link.xml"
NAME = "two_link_singularity"
PLOTS = ("joints.png", "barriers.png", "task_path.png")


def _call(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli_run")
    rc, stdout, stderr = _call(["run", ARM, "--out", out, "--no-video"])
    return rc, stdout, stderr, out


def _metrics(path: Path) -> dict:
    return json.loads(path.read_text())


# --- run -------------------------------------------------------------------------------------
@pytest.mark.slow
def test_run_writes_documented_files(base_run) -> None:
    rc, stdout, stderr, out = base_run
    assert rc == EXIT_OK, stderr
    run_dir = out / NAME
    for name in ("rollout.npz", "metrics.json", *PLOTS):
        assert (run_dir / name).is_file(), name
        assert (run_dir / name).stat().st_size > 0
    nominal = out / f"{NAME}-nocbf"
    assert (nominal / "rollout.npz").is_file() and (nominal / "metrics.json").is_file()
    assert not list(out.rglob(".*partial*"))  # no temporary files left
    assert f"wrote {run_dir}/" in stdout
    assert "spike ratio" in stdout


@pytest.mark.slow
def test_run_rollout_npz_shapes(base_run) -> None:
    out = base_run[3]
    with np.load(out / NAME / "rollout.npz", allow_pickle=False) as data:
        N, n, m, d, k = 1000, 2, 2, 2, 1
        shapes = {
            "t": (N,),
            "x": (N, n),
            "u": (N, m),
            "u_ref": (N, m),
            "z": (N, d),
            "z_ref": (N, d),
            "h": (N, k),
            "sigma_min": (N,),
        }
        for key, shape in shapes.items():
            assert key in data.files, key
            assert data[key].shape == shape, key
            assert np.all(np.isfinite(data[key])), key
        for key in ("filter_status", "filter_time_us", "active", "slack", "max_violation"):
            assert data[key].shape[0] == N, key
        assert data["qpos"].shape == (N, 2)
        np.testing.assert_allclose(data["t"], np.arange(N) * 0.01)
        assert data["h"].min() >= -1e-6


@pytest.mark.slow
def test_run_metrics_json(base_run) -> None:
    out = base_run[3]
    m = _metrics(out / NAME / "metrics.json")
    for key in (
        "scenario",
        "cbf",
        "steps",
        "dt",
        "max_abs_u",
        "min_sigma",
        "min_barrier",
        "rms_task_error",
        "qp",
        "filter_time_us",
    ):
        assert key in m, key
    assert m["scenario"] == NAME and m["cbf"] is True
    assert m["steps"] == 1000 and m["dt"] == 0.01
    assert len(m["max_abs_u"]) == 2 and max(m["max_abs_u"]) < 10
    assert m["min_sigma"] >= np.sqrt(0.05 - 1e-6)
    assert m["min_barrier"] >= -1e-6
    assert 0 < m["rms_task_error"] < 1
    for key in ("solved", "failed", "largest_constraint_violation"):
        assert key in m["qp"], key
    assert m["qp"]["failed"] == 0 and m["qp"]["solved"] > 0
    assert m["qp"]["largest_constraint_violation"] <= 1e-7
    ft = m["filter_time_us"]
    assert ft["median"] > 0 and ft["p99"] >= ft["median"]
    assert min(m["comparison"]["spike_ratio"]) >= 50
    nominal = _metrics(out / f"{NAME}-nocbf" / "metrics.json")
    assert nominal["cbf"] is False and nominal["min_sigma"] < 0.01
    assert nominal["filter_time_us"]["median"] is None  # no filter in that run
    assert m["comparison"]["nominal_max_abs_u"] == nominal["max_abs_u"]


@pytest.mark.slow
def test_run_no_cbf(tmp_path: Path) -> None:
    rc, _, stderr = _call(["run", ARM, "--out", tmp_path, "--no-video", "--no-cbf"])
    assert rc == EXIT_OK, stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{NAME}-nocbf"]
    run_dir = tmp_path / f"{NAME}-nocbf"
    for name in ("rollout.npz", "metrics.json", *PLOTS):
        assert (run_dir / name).is_file(), name
    m = _metrics(run_dir / "metrics.json")
    assert m["cbf"] is False and "comparison" not in m
    assert m["min_barrier"] < 0 and m["qp"]["solved"] == 0


@pytest.mark.slow
def test_run_set_changes_metrics(base_run, tmp_path: Path) -> None:
    rc, _, stderr = _call(["run", ARM, "--out", tmp_path, "--no-video", "--set", "barrier.eps=0.1"])
    assert rc == EXIT_OK, stderr
    m = _metrics(tmp_path / NAME / "metrics.json")
    base = _metrics(base_run[3] / NAME / "metrics.json")
    assert m["eps"] == 0.1 and base["eps"] == 0.05
    assert m["min_sigma"] >= np.sqrt(0.1 - 1e-6) > base["min_sigma"]
    assert m["min_barrier"] >= -1e-6
    assert m["max_abs_u"] != base["max_abs_u"]
    assert m["rms_task_error"] > base["rms_task_error"]  # a wider margin, a larger error


@pytest.mark.slow
def test_run_writes_video(tmp_path: Path) -> None:
    video = tmp_path / "x.mp4"
    rc, stdout, stderr = _call(
        [
            "run",
            ARM,
            "--out",
            tmp_path / "runs",
            "--video",
            video,
            "--set",
            "simulation.duration=2.0",
            "--set",
            "video.width=160",
            "--set",
            "video.height=120",
            "--set",
            "video.fps=10",
            "--set",
            "video.duration=1.0",
        ]
    )
    assert rc == EXIT_OK, stderr
    assert video.is_file() and f"wrote {video}" in stdout
    reader = imageio.get_reader(str(video))
    frames = [np.asarray(f) for f in reader]
    reader.close()
    # the nominal run beside the filtered one: two 160 x 120 panels
    assert len(frames) == 10 and frames[0].shape == (120, 320, 3)
    m = _metrics(tmp_path / "runs" / NAME / "metrics.json")
    assert m["video"]["frames"] == 10 and m["video"]["path"] == str(video)
    assert m["video"]["layout"] == "side_by_side"


# --- inspect ---------------------------------------------------------------------------------
def test_inspect_json_at_singularity(monkeypatch) -> None:
    monkeypatch.chdir(ROOT)  # the README's relative path
    rc, stdout, stderr = _call(
        ["inspect", "scenarios/two_link_singularity.yaml", "--state", "0.3", "0.0", "--json"]
    )
    assert rc == EXIT_OK, stderr
    info = json.loads(stdout)
    for key in ("phi", "singular_values", "eigenvalues", "barriers"):
        assert key in info, key
    q1 = 0.3
    J = np.array([[-2 * np.sin(q1), -np.sin(q1)], [2 * np.cos(q1), np.cos(q1)]])
    np.testing.assert_allclose(info["phi"], J, atol=1e-12)
    sv = np.array(info["singular_values"])
    assert sv.shape == (2,) and sv[-1] < 1e-9 and sv[0] == pytest.approx(np.sqrt(5), abs=1e-9)
    np.testing.assert_allclose(info["eigenvalues"], [0.0, 5.0], atol=1e-9)
    assert info["barriers"] == {"lambda_1": pytest.approx(-0.05, abs=1e-12)}
    assert info["rank"] == 1 and info["full_rank"] is False
    assert info["state"] == [0.3, 0.0]


def test_inspect_text(capsys) -> None:
    rc, stdout, _ = _call(["inspect", ARM, "--state", "0.3", "1.0"])
    assert rc == EXIT_OK
    assert "singular values" in stdout and "barrier lambda_1" in stdout
    assert "outside the safe set" not in stdout
    rc, stdout, _ = _call(["inspect", ARM, "--state", "0.3", "0.0"])
    assert "outside the safe set" in stdout and "DEFICIENT" in stdout


# --- user errors -----------------------------------------------------------------------------
def _write_scenario(tmp_path: Path, edit, name: str = "bad.yaml") -> Path:
    return edited_arm_scenario(tmp_path, edit, name)


def _assert_user_error(rc: int, stdout: str, stderr: str, *needles: str) -> None:
    assert rc == EXIT_USAGE, (rc, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr and "internal error" not in stderr
    assert lines[0].startswith("mjcbf: error: ")
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert stdout == ""


def _set(key, value):
    def edit(data):
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            node = node[part]
        node[parts[-1]] = value

    return edit


def test_error_missing_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    rc, out, err = _call(["run", missing, "--out", tmp_path, "--no-video"])
    _assert_user_error(rc, out, err, str(missing), "not found")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("key", "value", "needles"),
    [
        ("barrier.gama", 2.0, ["barrier.gama", "unknown key", "did you mean 'gamma'"]),
        ("simulation.durations", 2.0, ["simulation.durations", "did you mean 'duration'"]),
        ("barrier.eps", "small", ["barrier.eps", "must be a number", "'small'"]),
        ("simulation.duration", [1, 2], ["simulation.duration", "must be a number"]),
        ("controller.kp", [1.0, 2.0, 3.0], ["controller.kp", "2 entries"]),
        ("barrier.type", "eigen", ["barrier.type", "must be one of", "'eigen'"]),
        ("system.site", "tool_tip", ["system.site", "tool_tip", "end_effector"]),
        ("system.joints", ["shoulder", "wrist"], ["system.joints", "wrist"]),
        ("system.model", "no_such_model.xml", ["system.model", "file not found"]),
        ("filter.solver", "qpsolvers:nope", ["filter.solver", "nope"]),
    ],
)
def test_error_in_scenario_file(tmp_path: Path, key, value, needles) -> None:
    path = _write_scenario(tmp_path, _set(key, value))
    rc, out, err = _call(["run", path, "--out", tmp_path / "runs", "--no-video"])
    _assert_user_error(rc, out, err, str(path), *needles)
    assert not (tmp_path / "runs").exists()  # nothing simulated, nothing written


@pytest.mark.parametrize(
    ("override", "needles"),
    [
        ("barrier.eps", ["--set", "barrier.eps", "KEY=VALUE"]),
        ("barrier.eps=[1", ["--set", "barrier.eps", "cannot parse"]),
        ("barrier.epsilon=0.1", ["barrier.epsilon", "did you mean 'eps'"]),
        ("barrier.eps=-1", ["barrier.eps", "> 0"]),
        ("simulation.duration=0.015", ["simulation.duration", "multiple of control_dt"]),
    ],
)
def test_error_bad_set(tmp_path: Path, override: str, needles) -> None:
    rc, out, err = _call(["run", ARM, "--out", tmp_path, "--no-video", "--set", override])
    _assert_user_error(rc, out, err, str(ARM), *needles)


def test_error_wrong_state_length() -> None:
    rc, out, err = _call(["inspect", ARM, "--state", "0.1"])
    _assert_user_error(rc, out, err, "--state", "2")
    rc, out, err = _call(["inspect", ARM, "--state", "0.1", "0.2", "0.3"])
    _assert_user_error(rc, out, err, "--state", "3")


def test_error_wrong_state_length_names_the_file() -> None:
    rc, out, err = _call(["inspect", ARM, "--state", "0.1"])
    _assert_user_error(rc, out, err, str(ARM), "--state")


def test_model_path_relative_to_the_yaml_file(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "arm.xml").write_text(MODEL.read_text())
    sub = tmp_path / "scenarios"
    sub.mkdir()
    path = _write_scenario(sub, _set("system.model", "../models/arm.xml"), name="ok.yaml")
    rc, stdout, err = _call(["inspect", path, "--state", "0.3", "1.0", "--json"])
    assert rc == EXIT_OK, err
    assert json.loads(stdout)["scenario"] == NAME
    # The same file one directory up: the relative path no longer reaches the model, even
    # from a current directory where it would.
    moved = tmp_path / "ok.yaml"
    moved.write_text(path.read_text())
    monkeypatch.chdir(sub)
    rc, out, err = _call(["inspect", moved, "--state", "0.3", "1.0"])
    _assert_user_error(rc, out, err, str(moved), "system.model", "file not found")


def test_error_unknown_camera_is_a_user_error(tmp_path: Path) -> None:
    rc, out, err = _call(
        [
            "run",
            ARM,
            "--out",
            tmp_path,
            "--video",
            tmp_path / "v.mp4",
            "--set",
            "simulation.duration=0.1",
            "--set",
            "video.camera=nope",
        ]
    )
    assert rc == EXIT_USAGE, err
    assert "video.camera" in err


def test_run_stopped_at_first_step_reports_the_stop(tmp_path: Path) -> None:
    # At q2 = 0 the barrier's gradient vanishes and h = -eps: the first QP is infeasible.
    rc, out, err = _call(
        ["run", ARM, "--out", tmp_path, "--no-video", "--set", "system.initial_state=[0.5, 0.0]"]
    )
    assert rc == EXIT_INTERNAL
    assert "internal error" not in err and "stopped early" in err
