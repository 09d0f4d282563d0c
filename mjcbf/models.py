"""Loading the MJCF model a scenario names, with user errors that say what is wrong."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import mujoco

from mjcbf.exceptions import ScenarioError

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario


def load_model(scn: Scenario, path: Path, key: str = "system.model") -> mujoco.MjModel:
    """The MjModel of ``path`` (named by the scenario's ``key``), and the scenario's video
    camera checked to exist in it."""
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "cannot load"
        raise ScenarioError(f"{scn.file}: {key}: {path}: {first}") from None
    camera = scn.video.camera
    if camera is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ScenarioError(
            f"{scn.file}: video.camera: camera '{camera}' does not exist in {path.name}; "
            f"available cameras: {names}"
        )
    return model
