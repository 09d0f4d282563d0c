"""Outputs you can trust (issue 27): safe writes, consistent run folders, caches that cannot lie,
bounded work, sweep ids that cover the model, one set of checks for the CLI and the API.

Every planted link, FIFO and device lives in ``tmp_path`` (never the real /dev).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import stat
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjcbf.app.cli import EXIT_USAGE, main
from mjcbf.cases.needle.magnetics import CoilArray
from mjcbf.cases.needle.singular_map import MapGrid, SingularMap, build_singular_map
from mjcbf.exceptions import OutputError, ScenarioError
from mjcbf.storage.io import atomic_path, output_mode, write_json
from mjcbf.storage.lock import FolderLock

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "scenarios" / "two_link_singularity.yaml"
NAME = "two_link_singularity"
SHORT = ["--set", "simulation.duration=0.2", "--no-video"]


def _call(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def _one_error_line(err: str) -> str:
    assert "Traceback" not in err and "internal error" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith("mjcbf: error: ")]
    assert len(lines) == 1, err
    return lines[0]


def _victim(tmp_path: Path) -> Path:
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    victim.chmod(0o600)
    return victim


def _untouched(victim: Path) -> None:
    assert victim.read_text() == "keep me\n"
    assert stat.S_IMODE(victim.stat().st_mode) == 0o600


# --- 1. writes follow nothing, replace only regular files ---------------------------------


def _device(path: Path) -> bool:
    """A character device like /dev/null at ``path`` (root only); False where not allowed."""
    try:
        os.mknod(path, 0o600 | stat.S_IFCHR, os.makedev(1, 3))
    except (OSError, AttributeError):
        return False
    return True


def test_writes_refuse_a_link_fifo_folder_or_device_at_the_target(tmp_path: Path) -> None:
    victim = _victim(tmp_path)
    (tmp_path / "link.json").symlink_to(victim)
    os.mkfifo(tmp_path / "fifo.json")
    (tmp_path / "folder.json").mkdir()
    targets = {"link.json": "a symbolic link", "fifo.json": "a FIFO", "folder.json": "a directory"}
    if _device(tmp_path / "null.json"):
        targets["null.json"] = "a character device"
    for name, kind in targets.items():
        with pytest.raises(OutputError, match=f"{name}: is {kind}"):
            write_json(tmp_path / name, {"a": 1})
    _untouched(victim)
    assert (tmp_path / "link.json").is_symlink()
    assert stat.S_ISFIFO(os.lstat(tmp_path / "fifo.json").st_mode)
    if "null.json" in targets:
        assert stat.S_ISCHR(os.lstat(tmp_path / "null.json").st_mode)
    assert not [p for p in tmp_path.iterdir() if ".partial-" in p.name]


def test_a_link_planted_at_the_old_temporary_name_is_not_followed(tmp_path: Path) -> None:
    """Temporary names were '.<stem>.partial-<pid><suffix>': guessable, opened with open()."""
    victim = _victim(tmp_path)
    (tmp_path / f".metrics.partial-{os.getpid()}.json").symlink_to(victim)
    write_json(tmp_path / "metrics.json", {"a": 1})
    _untouched(victim)
    assert json.loads((tmp_path / "metrics.json").read_text()) == {"a": 1}
    assert stat.S_IMODE((tmp_path / "metrics.json").stat().st_mode) == output_mode()


def test_temporary_names_are_random_and_made_exclusively(tmp_path: Path) -> None:
    names = set()
    for _ in range(2):
        with atomic_path(tmp_path / "a.bin") as tmp:
            names.add(tmp.name)
            assert tmp.exists() and tmp.parent == tmp_path  # made O_EXCL, in the target folder
            tmp.write_bytes(b"x")
    assert len(names) == 2 and all(n.startswith(".a.partial-") for n in names)


def test_run_into_a_planted_metrics_link_exits_2_before_simulating(tmp_path: Path) -> None:
    victim = _victim(tmp_path)
    run_dir = tmp_path / "out" / NAME
    run_dir.mkdir(parents=True)
    (run_dir / "metrics.json").symlink_to(victim)
    rc, _, err = _call(["run", ARM, "--out", tmp_path / "out", *SHORT])
    assert rc == EXIT_USAGE
    assert "metrics.json: is a symbolic link" in _one_error_line(err)
    _untouched(victim)
    assert not (run_dir / "rollout.npz").exists()  # refused before anything ran


def test_a_planted_lock_link_is_not_truncated(tmp_path: Path) -> None:
    victim = _victim(tmp_path)
    (tmp_path / "sweep").mkdir()
    (tmp_path / "sweep" / ".lock").symlink_to(victim)
    with pytest.raises(OutputError, match="is a symbolic link"):
        with FolderLock(tmp_path / "sweep" / ".lock", "busy"):
            pass
    _untouched(victim)


def test_sweep_log_link_is_not_followed(tmp_path: Path) -> None:
    victim = _victim(tmp_path)
    sweep = tmp_path / "s.yaml"
    data = {"name": "tiny", "base": str(ARM), "set": {"simulation.duration": 0.1}}
    data["grid"] = {"barrier.eps": [0.05]}
    sweep.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    (out / "tiny").mkdir(parents=True)
    (out / "tiny" / "sweep.log").symlink_to(victim)
    rc, _, err = _call(["sweep", sweep, "--out", out, "--workers", "1"])
    assert rc == EXIT_USAGE and "sweep.log: is a symbolic link" in _one_error_line(err)
    _untouched(victim)


def test_outputs_that_cannot_be_written_exit_2_before_simulating(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("")
    rc, out, err = _call(["run", ARM, "--out", tmp_path / "afile", *SHORT])
    assert rc == EXIT_USAGE and "afile is not a folder" in _one_error_line(err)
    rc, out, err = _call(["run", ARM, "--out", tmp_path / "o", "--video", tmp_path / "v"])
    assert rc == EXIT_USAGE and "needs a file suffix" in _one_error_line(err)
    assert not (tmp_path / "o").exists()  # nothing simulated, nothing written
    os.mkfifo(tmp_path / "b.json")
    rc, out, err = _call(["bench", "--quick", "--json", tmp_path / "b.json"])
    assert rc == EXIT_USAGE and "b.json: is a FIFO" in _one_error_line(err)


def test_a_full_disk_is_a_user_error_naming_the_file(tmp_path: Path, monkeypatch) -> None:
    def full(self, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(OutputError, match=r"m\.json: cannot write \(No space left on device\)"):
        write_json(tmp_path / "m.json", {"a": 1})
    assert list(tmp_path.iterdir()) == []


# --- 2. a run folder is consistent or visibly unfinished ---------------------------------


def test_a_rerun_that_dies_leaves_no_old_metrics_beside_new_files(tmp_path: Path, monkeypatch):
    rc, _, _ = _call(["run", ARM, "--out", tmp_path, *SHORT, "--set", "barrier.eps=0.02"])
    assert rc == 0 and (tmp_path / NAME / "metrics.json").exists()
    import mjcbf.app.runner as runner

    def killed(*args, **kwargs):
        raise SystemExit(137)  # as a kill during the plots: nothing after this runs

    monkeypatch.setattr(runner._Run, "write_plots", killed)
    with pytest.raises(SystemExit):
        _call(["run", ARM, "--out", tmp_path, *SHORT, "--set", "barrier.eps=0.09"])
    run_dir = tmp_path / NAME
    assert not (run_dir / "metrics.json").exists()  # visibly unfinished
    assert not (tmp_path / f"{NAME}-nocbf" / "metrics.json").exists() or json.loads(
        (tmp_path / f"{NAME}-nocbf" / "metrics.json").read_text()
    )["eps"] == pytest.approx(0.09)
    with np.load(run_dir / "rollout.npz") as r:  # the new run's rollout
        assert r["t"].size > 0


def test_a_second_run_into_a_held_folder_exits_2_at_once(tmp_path: Path) -> None:
    with FolderLock.on_folder(tmp_path / NAME, "busy"):  # as a first `mjcbf run` holds it
        rc, _, err = _call(["run", ARM, "--out", tmp_path, *SHORT])
    assert rc == EXIT_USAGE
    assert "another mjcbf run is writing it" in _one_error_line(err)
    assert not (tmp_path / NAME / "rollout.npz").exists()
    with FolderLock.on_folder(tmp_path / f"{NAME}-nocbf", "busy"):  # a --no-cbf run's folder
        rc, _, err = _call(["run", ARM, "--out", tmp_path, "--no-cbf", *SHORT])
    assert rc == EXIT_USAGE and "-nocbf: another mjcbf run is writing it" in _one_error_line(err)
    assert list((tmp_path / f"{NAME}-nocbf").iterdir()) == []  # a lock adds no file


# --- 3. caches that cannot lie ------------------------------------------------------------

GRID = MapGrid(workspace_radius=0.0175, nx=9, ny=9, ntheta=6)
MAP_ARGS = dict(needle_moment=0.0383, c_t=0.151, c_r=7.0e-7, grid=GRID, threshold=1e-3)


def _map(cache: Path, warnings: list[str]) -> SingularMap:
    return build_singular_map(
        CoilArray.planar_ring(), **MAP_ARGS, cache_dir=cache, warn=warnings.append
    )


@pytest.mark.parametrize("how", ["other_owner", "group_writable"])
def test_a_cache_entry_others_could_write_is_not_believed(tmp_path: Path, how: str) -> None:
    cache = tmp_path / "new" / "cache"
    warnings: list[str] = []
    good = _map(cache, warnings)
    assert stat.S_IMODE(cache.stat().st_mode) == 0o700  # made private
    (entry,) = cache.glob("singular_map-*.npz")
    forged = SingularMap(**{**good.__dict__, "points": good.points[:1], "sigma": good.sigma[:1]})
    forged.save(entry)  # a valid checksum: it covers only the file's own arrays
    if how == "other_owner":
        if os.geteuid() != 0:
            pytest.skip("chown to another user needs root")
        os.chown(entry, 4242, 4242)
        why = "is owned by uid 4242"
    else:
        entry.chmod(0o664)
        why = "is writable by others (mode 0664)"
    again = _map(cache, warnings)
    assert len(warnings) == 1 and why in warnings[0] and warnings[0].endswith("; rebuilt")
    assert len(again.points) == len(good.points)  # the honest map, rebuilt
    assert os.stat(entry).st_uid == os.geteuid()


def test_needle_cross_check_warns_when_sigma_fell_below_the_map_while_barriers_held() -> None:
    from types import SimpleNamespace

    from mjcbf.scenario import load_scenario

    scn = load_scenario(ROOT / "scenarios" / "needle_suture.yaml")
    setup = SimpleNamespace(safety_filter=object(), barriers=[object()])
    honest = {"min_sigma": 1.7e-3, "min_barrier": 2.3e-4}
    forged = {"min_sigma": 8.5e-7, "min_barrier": float("inf")}
    inside = {"min_sigma": 8.5e-7, "min_barrier": -2e-4}  # the barrier saw it: no lie
    assert scn.case.run_warnings(scn, setup, honest) == []
    assert scn.case.run_warnings(scn, setup, inside) == []
    (w,) = scn.case.run_warnings(scn, setup, forged)
    assert "sigma_min fell to 8.5e-07" in w and "barrier.map.threshold 0.001" in w
    nominal = SimpleNamespace(safety_filter=None, barriers=[])
    assert scn.case.run_warnings(scn, nominal, forged) == []


# --- 6. the API runs the loader's checks ---------------------------------------------------


def _built(name: str):
    from mjcbf.scenario import load_scenario
    from mjcbf.scenario.build import build

    return build(load_scenario(name), cbf=True)


def test_constructors_refuse_what_the_loader_refuses() -> None:
    import mjcbf
    from mjcbf.exceptions import ModelError

    two, three = _built("two_link_singularity"), _built("three_link_singularity")
    arm, barriers = two.system, two.barriers
    bad = {
        "slack_penalty must be > 0": dict(slack_penalty=0.0),
        "slack_penalty must be > 0, got -1": dict(slack_penalty=-1.0),
        "regularization must be >= 0, got -1": dict(regularization=-1.0),
        "regularization must be finite": dict(regularization=float("nan")),
        "regularization must be <= 1e+06": dict(regularization=1e7),
        "active_tolerance must be >= 0": dict(active_tolerance=-1e-3),
        "class_k must be a class-K function": dict(class_k=3.0),
    }
    for message, kwargs in bad.items():
        with pytest.raises(ModelError, match=re.escape(message)):
            mjcbf.SafetyFilter(arm, barriers, **kwargs)
    with pytest.raises(ModelError, match=r"made for phi of shape \(2, 3\); .* is \(2, 2\)"):
        mjcbf.SafetyFilter(arm, three.barriers[:1])  # a barrier built on another system
    limits = mjcbf.StateLimitBarrier([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0])
    with pytest.raises(ModelError, match="ranges for 3 state entries; .* has 2"):
        mjcbf.SafetyFilter(arm, [limits])
    for make, message in [
        (lambda: mjcbf.EigenvalueBarrier(arm, eps=-1), "eps must be > 0, got -1"),
        (lambda: mjcbf.EigenvalueBarrier(arm, eps=float("inf")), "eps must be finite"),
        (lambda: mjcbf.LinearClassK(-1.0), r"gamma must be > 0 \[1/s\], got -1"),
        (lambda: mjcbf.OddQuadraticClassK(float("nan")), "gamma must be finite"),
        (lambda: mjcbf.make_class_k("cubic", 1.0), "unknown class_k 'cubic'"),
        (lambda: mjcbf.StateLimitBarrier([0.0, np.nan], [1.0, 1.0]), "has a NaN end"),
        (lambda: mjcbf.TwoLinkAnalyticBarrier(0.05, l1=float("nan")), "l1 must be finite"),
    ]:
        with pytest.raises(ModelError, match=message):
            make()


def test_filter_checks_the_state_and_the_nominal() -> None:
    from mjcbf.exceptions import ModelError, NoSolutionFound

    for name in ("two_link_singularity", "three_link_singularity"):
        setup = _built(name)
        flt, n = setup.safety_filter, setup.system.n_state
        x, v = setup.system.state().copy(), np.full(n, 0.3)
        reference = flt.filter(x, v).u
        np.testing.assert_array_equal(flt.filter(x.tolist(), v.tolist()).u, reference)
        with pytest.raises(ModelError, match=rf"x \(the state\) must have shape \({n},\), got"):
            flt.filter(x[:1], v)  # was broadcast to every joint
        with pytest.raises(ModelError, match=r"v \(the nominal\) must have shape"):
            flt.filter(x, np.zeros(n + 1))  # was numpy's matmul error
        with pytest.raises(ModelError, match=r"x \(the state\) must be finite"):
            flt.filter(np.r_[x[:-1], np.inf], v)
        with pytest.raises(NoSolutionFound) as info:  # as before: the row data are not finite
            flt.filter(x, np.r_[np.nan, v[1:]])
        assert info.value.solution.status == "non_finite_input_or_barrier_row"


def test_nan_joint_range_and_nan_geometry_are_refused_naming_the_joint(
    tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo logs 'XML contains a NaN' to ./MUJOCO_LOG.TXT
    import mujoco

    from mjcbf.exceptions import ModelError
    from mjcbf.systems.mujoco_arm import MujocoArm

    xml = (ROOT / "assets" / "two_link.xml").read_text()
    elbow = '<joint name="elbow" type="hinge" axis="0 0 1"/>'
    assert elbow in xml
    limited = xml.replace(elbow, elbow[:-2] + ' limited="true" range="-1 nan"/>')
    model = mujoco.MjModel.from_xml_string(limited)
    with pytest.raises(ModelError, match=r"joint 'elbow' is limited but its range \[-1.0, nan\]"):
        MujocoArm(model, site="end_effector")
    nan_pos = xml.replace('<body name="link2" pos="1 0 0">', '<body name="link2" pos="nan 0 0">')
    with pytest.raises(ModelError, match="body 'link2' has a non-finite pos"):
        MujocoArm(mujoco.MjModel.from_xml_string(nan_pos), site="end_effector")
    # from a scenario: exit 2 naming the key
    (tmp_path / "arm.xml").write_text(nan_pos)
    scenario = yaml.safe_load(ARM.read_text())
    scenario["system"]["model"] = str(tmp_path / "arm.xml")
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(scenario))
    rc, _, err = _call(["run", tmp_path / "s.yaml", "--out", tmp_path / "o", *SHORT])
    assert rc == EXIT_USAGE and "system.model: the model's body 'link2'" in _one_error_line(err)


def test_inspect_refuses_a_non_finite_state() -> None:
    for value in ("nan", "1e400"):
        rc, _, err = _call(["inspect", ARM, "--state", value, "1.0"])
        assert rc == EXIT_USAGE and "--state: must be finite numbers" in _one_error_line(err)


# --- 7. one filter, two threads ------------------------------------------------------------


def test_a_filter_used_from_two_threads_at_once_raises_and_never_answers_wrong() -> None:
    import sys
    import threading

    from mjcbf.exceptions import ConcurrentUseError
    from mjcbf.scenario import load_scenario
    from mjcbf.scenario.build import build

    # Without the sampled-data term: it learns from consecutive calls (a filter that knows its
    # control period is stateful by design), so answers in another call order could differ
    # by what it learned, which is not what this test is about.
    setup = build(load_scenario("three_link_singularity", ["barrier.sample_margin=0"]))
    flt, n = setup.safety_filter, setup.system.n_state
    assert flt.sampled_data is None
    rng = np.random.default_rng(3)
    cases = [(rng.uniform(-2, 2, n), rng.uniform(-1, 1, n)) for _ in range(40)]
    expected = [flt.filter(x, v).u.copy() for x, v in cases]
    wrong, refused = [], []

    def work(seed: int) -> None:
        for k in range(600):
            i = (k * 7 + seed) % len(cases)
            try:
                u = flt.filter(*cases[i]).u
            except ConcurrentUseError:
                refused.append(i)
                continue
            if not np.allclose(u, expected[i], rtol=0, atol=1e-9):
                wrong.append(i)

    previous = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads often, mid-step
    try:
        threads = [threading.Thread(target=work, args=(s,)) for s in (0, 1)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(previous)
    assert wrong == []
    assert refused  # the overlap happened and was caught
    assert flt.filter(*cases[0]).u.tolist() == expected[0].tolist()  # usable afterwards


# --- 8. smaller: gamma beyond one step, library warnings, numba's cache --------------------


def test_gamma_beyond_one_control_step_is_refused_naming_the_number() -> None:
    from mjcbf.scenario import load_scenario

    with pytest.raises(ScenarioError) as info:
        load_scenario(ARM, ["barrier.gamma=1e12"])
    message = str(info.value)
    assert "barrier.gamma: gamma * simulation.control_dt = 1e+10 exceeds 1" in message
    assert "gamma <= 1 / control_dt = 100 1/s" in message
    load_scenario(ARM, ["barrier.gamma=100"])  # exactly one step: allowed
    load_scenario(ARM, ["barrier.gamma=1e12", "barrier.class_k=odd_quadratic"])  # not linear


def test_library_warnings_stay_off_stderr_unless_debug(tmp_path: Path, monkeypatch) -> None:
    import warnings

    import mjcbf.app.runner as runner

    original = runner._Run.write_plots

    def noisy(self, out, nominal):
        warnings.warn("Tight layout not applied", UserWarning, stacklevel=1)  # as matplotlib's
        return original(self, out, nominal)

    monkeypatch.setattr(runner._Run, "write_plots", noisy)
    rc, _, err = _call(["run", ARM, "--out", tmp_path, *SHORT])
    assert rc == 0 and "Tight layout" not in err
    with pytest.warns(UserWarning, match="Tight layout"):
        rc, _, err = _call(["--debug", "run", ARM, "--out", tmp_path / "d", *SHORT])


def test_numba_cache_lives_in_the_users_cache_folder(tmp_path: Path) -> None:
    import subprocess
    import sys

    pytest.importorskip("numba")
    code = "import mjcbf.accel as a; a.compiled(); import numba; print(numba.config.CACHE_DIR)"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["MJCBF_CACHE_DIR"] = str(tmp_path / "cache")
    p = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == str(tmp_path / "cache" / "numba")
    assert stat.S_IMODE((tmp_path / "cache" / "numba").stat().st_mode) == 0o700


# --- 4. work and memory bounded before work starts -----------------------------------------


def test_a_panda_run_of_ten_million_steps_is_refused_before_simulating(monkeypatch) -> None:
    pytest.importorskip("mujoco_menagerie")
    import mjcbf.app.runner as runner

    def never(*args, **kwargs):
        raise AssertionError("simulated")

    monkeypatch.setattr(runner, "simulate_setup", never)
    argv = ["run", "panda_singularities", "--no-video", "--set", "simulation.duration=20000"]
    rc, _, err = _call(argv)  # 20000 s / 0.002 s: 10^7 steps, ~36 GiB
    assert rc == EXIT_USAGE
    line = _one_error_line(err)
    assert "simulation.duration: 10,000,000 control steps need about" in line
    assert "the memory budget is" in line and "at most about" in line


def test_the_memory_estimate_follows_the_steps_and_the_budget(monkeypatch) -> None:
    import mjcbf.scenario.budgets as budgets
    from mjcbf.scenario import load_scenario

    setup = _built("two_link_singularity")
    short = load_scenario(ARM, ["simulation.duration=10"])
    long = load_scenario(ARM, ["simulation.duration=1000"])
    one = budgets.run_bytes(short, setup.system, 1, True)
    assert budgets.run_bytes(long, setup.system, 1, True) == pytest.approx(100 * one, rel=1e-3)
    assert 500 < one / 1000 < 1000  # bytes per step of the 2-link arm (measured ~750)
    monkeypatch.setattr(budgets, "memory_budget", lambda: 10 * one)
    budgets.check_run_memory(short, setup.system, 1, True)
    with pytest.raises(ScenarioError, match="simulation.duration: 100,000 control steps"):
        budgets.check_run_memory(long, setup.system, 1, True)


def test_a_video_beyond_the_pixel_budget_is_refused_before_simulating(tmp_path: Path) -> None:
    argv = ["run", ARM, "--out", tmp_path, "--set", "simulation.duration=100000"]
    rc, _, err = _call(argv)
    assert rc == EXIT_USAGE
    assert "video: 3,000,000 frames of 2 x 640 x 480 pixels" in _one_error_line(err)
    assert not any(tmp_path.iterdir())


def test_sweep_workers_are_clamped_to_the_usable_cores(tmp_path: Path) -> None:
    from mjcbf.app.sweep.command import _usable_cores

    sweep = tmp_path / "s.yaml"
    data = {"name": "tiny", "base": str(ARM), "set": {"simulation.duration": 0.1}}
    data["grid"] = {"barrier.eps": [0.05]}
    sweep.write_text(yaml.safe_dump(data))
    rc, _, err = _call(["sweep", sweep, "--out", tmp_path / "out", "--workers", "10000"])
    assert rc == 0
    assert f"--workers 10000: clamped to the {_usable_cores()} usable cores" in err


def test_a_sweep_checks_a_bounded_number_of_runs_per_call(tmp_path: Path) -> None:
    from mjcbf.scenario.budgets import MAX_CHECKED_RUNS

    sweep = tmp_path / "s.yaml"
    side = int(MAX_CHECKED_RUNS**0.5) + 1  # side**2 > MAX_CHECKED_RUNS runs
    grid = {"barrier.eps": [0.02 + 1e-6 * i for i in range(side)]}
    grid["barrier.gamma"] = [1.0 + 1e-3 * i for i in range(side)]
    sweep.write_text(yaml.safe_dump({"name": "big", "base": str(ARM), "grid": grid}))
    rc, _, err = _call(["sweep", sweep, "--out", tmp_path / "out", "--dry-run"])
    assert rc == EXIT_USAGE
    assert f"at most {MAX_CHECKED_RUNS:,} per call: pass --limit" in _one_error_line(err)


def test_files_a_model_names_are_capped_in_size(tmp_path: Path) -> None:
    from mjcbf.scenario.models import MAX_MODEL_FILE_BYTES

    mesh = tmp_path / "huge.obj"
    with open(mesh, "wb") as fh:  # sparse: no disk used
        fh.truncate(MAX_MODEL_FILE_BYTES + 1)
    xml = (ROOT / "assets" / "two_link.xml").read_text()
    xml = xml.replace("<asset>", f'<asset>\n    <mesh name="huge" file="{mesh}"/>')
    (tmp_path / "arm.xml").write_text(xml)
    scenario = yaml.safe_load(ARM.read_text())
    scenario["system"]["model"] = str(tmp_path / "arm.xml")
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(scenario))
    rc, _, err = _call(["run", tmp_path / "s.yaml", "--out", tmp_path / "o", *SHORT])
    assert rc == EXIT_USAGE
    line = _one_error_line(err)  # long paths (a deep tmp folder) are elided in the middle
    assert "huge.obj" in line and "model files of at most 64 MiB each" in line


def test_needle_physics_steps_in_all_are_bounded() -> None:
    from mjcbf.scenario import load_scenario

    needle = ROOT / "scenarios" / "needle_suture.yaml"
    with pytest.raises(ScenarioError, match=r"system.physics_dt: gives 3.4e\+08 physics steps in"):
        load_scenario(needle, ["system.physics_dt=1e-7"])  # 4 s per control step: ~4 h per run
    load_scenario(needle, ["system.physics_dt=1e-5"])  # 3.4e6 in all: allowed


# --- 5. sweep ids cover the model files and mjcbf's version --------------------------------


def _model_sweep(tmp_path: Path) -> Path:
    (tmp_path / "arm.xml").write_text((ROOT / "assets" / "two_link.xml").read_text())
    scenario = yaml.safe_load(ARM.read_text())
    scenario["system"]["model"] = "arm.xml"  # relative to the base scenario
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(scenario))
    sweep = {"name": "edit", "base": "base.yaml", "set": {"simulation.duration": 0.2}}
    sweep["grid"] = {"barrier.eps": [0.03, 0.05]}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(sweep))
    return tmp_path / "s.yaml"


def _longer_link(tmp_path: Path) -> None:
    xml = (tmp_path / "arm.xml").read_text()
    (tmp_path / "arm.xml").write_text(
        xml.replace('name="link2" pos="1 0 0"', 'name="link2" pos="0.8 0 0"')
    )


def test_run_ids_change_with_the_model_files_and_the_version(tmp_path: Path, monkeypatch) -> None:
    import mjcbf
    from mjcbf.app.sweep.plan import load_sweep

    path = _model_sweep(tmp_path)
    ids = [r.id for r in load_sweep(path).runs]
    content = [r.content_id for r in load_sweep(path).runs]
    assert [r.id for r in load_sweep(path).runs] == ids  # the same files: the same ids
    _longer_link(tmp_path)
    edited = load_sweep(path).runs
    assert not set(r.id for r in edited) & set(ids)
    assert [r.content_id for r in edited] == content  # the scenario text is the same
    monkeypatch.setattr(mjcbf, "__version__", "9.9.9")
    assert not set(r.id for r in load_sweep(path).runs) & set(r.id for r in edited)


@pytest.mark.slow
def test_a_resume_after_editing_the_model_says_so_and_reruns(tmp_path: Path) -> None:
    path = _model_sweep(tmp_path)
    out = tmp_path / "out"
    rc, _, err = _call(["sweep", path, "--out", out, "--workers", "1"])
    assert rc == 0
    before = json.loads((out / "edit" / "summary.json").read_text())
    _longer_link(tmp_path)
    rc, _, err = _call(["sweep", path, "--out", out, "--workers", "1"])
    assert rc == 0
    assert "2 stored runs were made with other model files or another mjcbf version" in err
    assert "0 already done, 2 to run" in err
    after = json.loads((out / "edit" / "summary.json").read_text())
    assert after["runs"]["ok"] == 2
    assert after["distributions"]["final_task_error"] != before["distributions"]["final_task_error"]
