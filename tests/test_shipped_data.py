"""The example scenarios, their models and the sweeps ship inside the package: found by name
through importlib.resources (mjcbf.scenario.shipped), not through the source tree."""

from __future__ import annotations

import fnmatch
import tomllib
from importlib.resources import files
from pathlib import Path

import pytest
import yaml

from mjcbf.app.cli import EXIT_OK, EXIT_USAGE, main
from mjcbf.app.sweep import load_sweep
from mjcbf.exceptions import ScenarioError
from mjcbf.scenario import load_scenario
from mjcbf.scenario.shipped import (
    resolve_scenario,
    resolve_sweep,
    shipped_dir,
    shipped_scenario,
    shipped_scenarios,
    shipped_sweep,
    shipped_sweeps,
)
from mjcbf.systems.menagerie import MenagerieUnavailable, is_menagerie, menagerie_path

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(str(files("mjcbf").joinpath("data")))
CASE_STUDIES = {"two_link_singularity", "three_link_singularity", "needle_suture"}


def test_shipped_scenarios_are_found_by_name_through_importlib_resources() -> None:
    found = shipped_scenarios()
    assert set(found) >= CASE_STUDIES | {"ur_singularities", "ur5e_singularities"}
    assert list(found) == sorted(found)
    for name, path in found.items():
        assert path == DATA / "scenarios" / f"{name}.yaml" and path.is_file()
        assert shipped_scenario(name) == path
        assert resolve_scenario(name) == path
    assert shipped_dir("assets") == DATA / "assets"
    assert set(shipped_sweeps()) >= {"two_link_random", "robustness_two_link"}


def test_a_bare_name_loads_the_shipped_scenario_from_any_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    scn = load_scenario("two_link_singularity")
    assert scn.name == "two_link_singularity"
    assert scn.file == shipped_scenario("two_link_singularity")


def test_a_bare_name_is_the_shipped_sweep_from_any_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    name = "robustness_two_link"  # 15 runs to plan (two_link_random's 200 cost 1 s)
    path = shipped_sweeps()[name]
    assert shipped_sweep(name) == resolve_sweep(name) == path
    sweep = load_sweep(name)
    assert sweep.name == name and len(sweep.runs) == 15
    assert main(["sweep", name, "--dry-run", "--out", str(tmp_path)]) == EXIT_OK
    assert f"{len(sweep.runs)} runs of " in capsys.readouterr().out
    with pytest.raises(ScenarioError) as info:
        load_sweep("no_such_sweep")
    message = str(info.value)
    assert "\n" not in message and message.startswith("no_such_sweep: no such file")
    assert all(name in message for name in shipped_sweeps())
    (tmp_path / name).write_text("name: mine\n")  # an existing path wins
    assert resolve_sweep(name) == Path(name)


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_every_shipped_scenario_model_is_an_existing_file(name: str) -> None:
    path = shipped_scenario(name)
    model = yaml.safe_load(path.read_text())["system"]["model"]
    if is_menagerie(model):
        try:
            resolved = menagerie_path(model)
        except MenagerieUnavailable as exc:  # not installed here (the menagerie extra)
            pytest.skip(str(exc))
    else:
        resolved = (path.parent / model).resolve()
        # relative to the scenario's folder: one of the shipped models
        assert resolved.parent == shipped_dir("assets").resolve()
    assert resolved.is_file(), f"{name}: {model} -> {resolved}"


@pytest.mark.parametrize("name", sorted(shipped_sweeps()))
def test_every_shipped_sweep_base_is_a_shipped_scenario(name: str) -> None:
    path = shipped_sweeps()[name]
    base = (path.parent / yaml.safe_load(path.read_text())["base"]).resolve()
    assert base in {p.resolve() for p in shipped_scenarios().values()}


def test_an_unknown_name_is_one_line_listing_the_shipped_names(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_scenario("no_such_scenario")
    message = str(info.value)
    assert "\n" not in message and message.startswith("no_such_scenario:")
    assert all(name in message for name in shipped_scenarios())
    assert main(["run", "no_such_scenario", "--no-video", "--out", str(tmp_path)]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mjcbf: error: no_such_scenario:")
    assert "two_link_singularity" in err and not (tmp_path / "no_such_scenario").exists()


def test_an_existing_path_wins_over_a_shipped_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert resolve_scenario("scenarios/two_link_singularity.yaml") == Path(
        "scenarios/two_link_singularity.yaml"
    )  # not a bare name: a missing file stays a missing file (its own error)
    (tmp_path / "two_link_singularity").write_text("name: mine\n")
    assert resolve_scenario("two_link_singularity") == Path("two_link_singularity")


def test_the_package_data_globs_cover_every_shipped_file() -> None:
    """pyproject's package-data puts every file of mjcbf/data/ in the wheel."""
    pyproject = ROOT / "pyproject.toml"
    if not pyproject.is_file():
        pytest.skip("not a source checkout")
    globs = tomllib.loads(pyproject.read_text())["tool"]["setuptools"]["package-data"]["mjcbf"]
    shipped = [
        f"data/{kind}/{p.name}"
        for kind in ("scenarios", "assets", "sweeps")
        for p in shipped_dir(kind).iterdir()  # the checkout's are links: rglob stops at them
        if p.is_file()
    ]
    assert shipped
    missing = [f for f in shipped if not any(fnmatch.fnmatch(f, g) for g in globs)]
    assert not missing, f"not in [tool.setuptools.package-data]: {missing}"


def test_the_checkout_folders_are_the_shipped_ones() -> None:
    """scenarios/, assets/ and sweeps/ of the repository are the package's folders (links)."""
    if not (ROOT / "pyproject.toml").is_file():
        pytest.skip("not a source checkout")
    for kind in ("scenarios", "assets", "sweeps"):
        assert (ROOT / kind).resolve() == shipped_dir(kind).resolve()
