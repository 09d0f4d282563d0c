"""The architecture holds: a case defined outside the package registers and runs through every
general path; general modules never import a case module; ``import mjcbf`` is side-effect free;
every exported name imports; the old module paths still work."""

from __future__ import annotations

import ast
import contextlib
import io
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from point_robot_case import SCENARIO, PointRobotCase

import mjcbf
import mjcbf.app
import mjcbf.exceptions
import mjcbf.scenario
from mjcbf.app.cli import EXIT_OK, main
from mjcbf.scenario import registry
from mjcbf.sim.rollout import Rollout

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mjcbf"
TESTS = Path(__file__).resolve().parent


@pytest.fixture
def point_robot():
    case = mjcbf.scenario.register_case(PointRobotCase())
    yield case
    registry.unregister_case(case.name)


def _call(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


# --- a third case, registered in-process --------------------------------------------------------
@pytest.mark.slow
def test_a_new_case_runs_through_mjcbf_run(point_robot, tmp_path) -> None:
    scenario = tmp_path / "crossing.yaml"
    scenario.write_text(SCENARIO)
    video = tmp_path / "v.mp4"
    rc, out, err = _call(["run", scenario, "--out", tmp_path / "runs", "--video", video])
    assert rc == EXIT_OK, err
    run = tmp_path / "runs" / "point_robot_crossing"
    nominal = tmp_path / "runs" / "point_robot_crossing-nocbf"
    for name in ("rollout.npz", "metrics.json", "joints.png", "barriers.png", "task_path.png"):
        assert (run / name).stat().st_size > 0, name
    assert (nominal / "rollout.npz").is_file() and (nominal / "metrics.json").is_file()
    m = json.loads((run / "metrics.json").read_text())
    n = json.loads((nominal / "metrics.json").read_text())
    # The filter keeps |x_1| >= sqrt(eps) / gain = 0.2: sigma_min = 0.2 at the boundary, and
    # the robot never reaches the line; the nominal run crosses it and spikes its input.
    assert m["complete"] and m["qp"]["failed"] == 0 and m["qp"]["solved"] > 0
    assert m["min_sigma"] >= 0.2 - 1e-6 and m["min_barrier"] >= -1e-6
    assert m["time_near_singular_line_s"] == 0.0  # the case's own metric
    assert n["min_sigma"] < 0.05 and n["time_near_singular_line_s"] > 0
    assert max(m["comparison"]["spike_ratio"]) > 3
    assert m["video"]["frames"] == 40 and video.stat().st_size > 0  # default video, 4 s x 10
    r = Rollout.load(run / "rollout.npz")
    assert r.barrier_labels == ["lambda_1", "lambda_2"] and r.qpos.shape == (400, 2)
    assert np.all(r.x[:, 0] <= -0.2 + 1e-6)
    assert "time near the singular line [s] 0" in out  # its summary line


def test_a_new_case_in_inspect_and_errors(point_robot, tmp_path) -> None:
    scenario = tmp_path / "crossing.yaml"
    scenario.write_text(SCENARIO)
    rc, out, err = _call(["inspect", scenario, "--state", "0.1", "0.0", "--json"])
    assert rc == EXIT_OK, err
    info = json.loads(out)
    np.testing.assert_allclose(info["singular_values"], [1.0, 0.1])
    assert info["barriers"] == {"lambda_1": pytest.approx(0.01 - 0.04), "lambda_2": 0.96}
    # Its keys are validated like any other: the error names the file, the key, the allowed.
    bad = tmp_path / "bad.yaml"
    bad.write_text(SCENARIO.replace("gain: 1.0", "gain: -1.0"))
    rc, out, err = _call(["run", bad, "--no-video", "--out", tmp_path / "x"])
    assert rc == 2 and err == f"mjcbf: error: {bad}: system.gain: must be > 0 [1/m], got -1\n"
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text(SCENARIO.replace("type: eigenvalue", "type: singular_set"))
    rc, out, err = _call(["run", wrong, "--no-video", "--out", tmp_path / "x"])
    assert err == (
        f"mjcbf: error: {wrong}: barrier.type: must be one of ['eigenvalue'] for system type "
        "'point_robot'\n"
    )


@pytest.mark.slow
def test_a_new_case_in_a_sweep(point_robot, tmp_path) -> None:
    (tmp_path / "crossing.yaml").write_text(SCENARIO)
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        textwrap.dedent(
            """
            name: robot_gains
            base: crossing.yaml
            set: {simulation.duration: 1.0}
            grid: {system.gain: [0.5, 1.0]}
            """
        )
    )
    rc, out, err = _call(["sweep", sweep, "--out", tmp_path / "sw", "--workers", "2"])
    assert rc == EXIT_OK, err
    rows = (tmp_path / "sw" / "robot_gains" / "results.csv").read_text().splitlines()
    assert len(rows) == 3 and "time_near_singular_line_s" in rows[0]


def test_registering_a_name_twice_is_refused(point_robot) -> None:
    with pytest.raises(mjcbf.exceptions.RegistryError, match="already registered"):
        mjcbf.scenario.register_case(PointRobotCase())
    unknown = "unknown system type 'nope'; registered: "
    with pytest.raises(mjcbf.exceptions.RegistryError, match=unknown):
        mjcbf.scenario.get_case("nope")


def test_a_case_from_an_installed_entry_point(tmp_path) -> None:
    """A package that declares ``[project.entry-points."mjcbf.cases"]`` is found by name."""
    site = tmp_path / "site"
    dist = site / "robot_plugin-1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: robot-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[mjcbf.cases]\npoint_robot = point_robot_case:PointRobotCase\n"
    )
    code = (
        "import mjcbf.scenario; print(mjcbf.scenario.case_names()); "
        "print(type(mjcbf.scenario.get_case('point_robot')).__name__)"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(TESTS)]))
    p = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines() == [
        "['mujoco_arm', 'magnetic_needle', 'point_robot']",
        "PointRobotCase",
    ]


# --- the layout -------------------------------------------------------------------------------
def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every module an import statement of the file names (at any depth, lazy ones too)."""
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


CASES = {p.name for p in (PACKAGE / "cases").iterdir() if (p / "__init__.py").is_file()}


def _is_case_module(name: str) -> bool:
    """A module of a case's own subpackage (mjcbf.cases itself only lists entry points)."""
    parts = name.split(".")
    return parts[:2] == ["mjcbf", "cases"] and len(parts) > 2 and parts[2] in CASES


def test_general_modules_never_import_a_case_module() -> None:
    """Exempt: the package root, which re-exports the case studies' systems for users'
    scripts (by name, on first use), the cases' presenters (the app side of each case) and the
    bridges to other tools (mjcbf.integrations). The layers themselves are import-linter's
    contracts (pyproject.toml, run by .ci/run)."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    exempt = {"mjcbf"} | {
        m for m in modules if m.startswith(("mjcbf.integrations", "mjcbf.app.presenters"))
    }
    general = [m for m in modules if not _is_case_module(m) and m not in exempt]
    assert len(general) > 40 and "mjcbf.app.runner" in general
    offenders = {m: sorted(i for i in _imports(modules[m]) if _is_case_module(i)) for m in general}
    assert {m: i for m, i in offenders.items() if i} == {}
    # The general code names no case either: no branch on a system or barrier type name. The
    # built-in cases' entry points (mjcbf.scenario.registry.BUILTIN) name them by design, and
    # the general module mjcbf.systems.mujoco_arm shares the arm's type name.
    for m in general:
        if m in ("mjcbf.cases", "mjcbf.scenario.registry"):
            continue
        text = modules[m].read_text().replace("systems.mujoco_arm", "systems.<module>")
        for name in ("mujoco_arm", "magnetic_needle", "two_link_analytic", "singular_set"):
            assert name not in text, f"{m} names '{name}'"
    from mjcbf.scenario.registry import BUILTIN

    assert set(BUILTIN) == {"mujoco_arm", "magnetic_needle"}
    assert all(v.startswith("mjcbf.cases.") for v in BUILTIN.values())


def test_no_module_is_longer_than_700_lines() -> None:
    long = {
        _module_name(p): n
        for p in PACKAGE.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 700
    }
    assert long == {}


def test_import_mjcbf_changes_no_environment_and_no_backend() -> None:
    code = textwrap.dedent(
        """
        import os, sys, matplotlib
        # the rcParams entry as stored (get_backend() would resolve it, importing pyplot)
        backend = lambda: dict.__getitem__(matplotlib.rcParams, 'backend')
        before = backend(), dict(os.environ)
        import mjcbf
        for name in mjcbf.__all__:
            getattr(mjcbf, name)
        assert 'MUJOCO_GL' not in os.environ, os.environ.get('MUJOCO_GL')
        assert (backend(), dict(os.environ)) == before
        assert 'matplotlib.pyplot' not in sys.modules
        print('ok')
        """
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "MPLBACKEND")}
    p = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0 and p.stdout == "ok\n", p.stderr


def test_import_mjcbf_is_light() -> None:
    """The package, its registry and both built-in cases load without mujoco, matplotlib,
    scipy or ProxSuite (the command line's startup, and its GL error handling, rely on it)."""
    heavy = "{'mujoco', 'matplotlib', 'scipy', 'proxsuite'}"
    code = (
        "import sys, mjcbf.scenario.registry as r; r.cases(); "
        f"print(sorted({heavy} & set(sys.modules)))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout == "[]\n", p.stderr


def test_every_exported_name_imports() -> None:
    assert len(mjcbf.__all__) == len(set(mjcbf.__all__))
    for name in mjcbf.__all__:
        assert getattr(mjcbf, name) is not None, name
    assert {"SafetyFilter", "MujocoArm", "EigenvalueBarrier", "simulate", "Rollout"} <= set(
        mjcbf.__all__
    )
    assert not set(mjcbf.__all__) & set(mjcbf._MOVED)  # moved names warn, never listed
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        mjcbf.nope  # noqa: B018


def test_names_moved_to_scenario_and_app_warn_and_resolve() -> None:
    import mjcbf.app
    import mjcbf.scenario

    with pytest.warns(DeprecationWarning, match="mjcbf.load_scenario moved to mjcbf.scenario"):
        assert mjcbf.load_scenario is mjcbf.scenario.load_scenario  # type: ignore[attr-defined]
    with pytest.warns(DeprecationWarning, match="mjcbf.run_scenario moved to mjcbf.app"):
        assert mjcbf.run_scenario is mjcbf.app.run_scenario  # type: ignore[attr-defined]
    assert "load_scenario" not in mjcbf.__all__ and "Case" not in mjcbf.__all__


@pytest.mark.slow
def test_the_console_script_and_simulate_after_importing_the_runner() -> None:
    """The console script's module runs with every warning an error; importing the app never
    shadows the exported function ``mjcbf.simulate``."""
    env = {**os.environ, "PYTHONWARNINGS": "error"}
    p = subprocess.run(
        [sys.executable, "-m", "mjcbf", "--help"], capture_output=True, text=True, timeout=60,
        env=env,
    )  # fmt: skip
    assert p.returncode == 0 and "inspect" in p.stdout, p.stderr
    code = (
        "import sys; before = list(sys.meta_path); import mjcbf, mjcbf.app.runner; "
        "assert sys.meta_path == before; assert callable(mjcbf.simulate), mjcbf.simulate"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
