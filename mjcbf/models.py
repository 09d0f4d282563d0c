"""The MJCF model a scenario names: a path, or ``menagerie:<robot>/<file>.xml``; loaded with
user errors that say what is wrong."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco

from mjcbf.exceptions import ScenarioError
from mjcbf.menagerie import MenagerieUnavailable, is_menagerie, menagerie_path

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario
    from mjcbf.scenario.schema import Section


def model_path(sec: Section, name: str, base: Path) -> Path:
    """The file of ``sec[name]``: a path relative to ``base`` (the scenario's folder), or a
    MuJoCo Menagerie model ``menagerie:<robot>/<file>.xml`` (see mjcbf.menagerie)."""
    value = sec.raw(name)
    if isinstance(value, str) and is_menagerie(value):
        try:
            return menagerie_path(value)
        except MenagerieUnavailable as exc:
            sec.fail(name, str(exc))
    path: Path = sec.path_to(name, base)
    return path


def load_mjcf(path: Path, file: Path | str, key: str) -> mujoco.MjModel:
    """A fresh MjModel of ``path``; a model MuJoCo refuses is a ScenarioError naming ``file``
    (the scenario) and ``key``, with MuJoCo's first line."""
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "cannot load"
        raise ScenarioError(f"{file}: {key}: {path}: {first}") from None


@functools.lru_cache(maxsize=8)
def _probe(path: str, mtime_ns: int, size: int, file: str, key: str) -> mujoco.MjModel:
    return load_mjcf(Path(path), file, key)


def probe_model(path: Path, file: Path | str, key: str = "system.model") -> mujoco.MjModel:
    """A model for reading names, ranges and keyframes while a scenario is parsed, loaded once
    per file version. Shared: never simulate, render or change it (build loads a fresh one)."""
    st = path.stat()
    return _probe(str(path), st.st_mtime_ns, st.st_size, str(file), key)


def load_model(scn: Scenario, path: Path, key: str = "system.model") -> mujoco.MjModel:
    """A fresh MjModel of ``path`` (named by the scenario's ``key``), and the scenario's video
    camera checked to exist in it."""
    model = load_mjcf(path, scn.file, key)
    camera = scn.video.camera
    if camera is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ScenarioError(
            f"{scn.file}: video.camera: camera '{camera}' does not exist in {path.name}; "
            f"available cameras: {names}"
        )
    return model
