"""Scenario files: the declared keys, reading and validating, the case registry, and building a
validated scenario into the library's objects (:func:`build`).

:func:`build` and :class:`Setup` load on first use: reading scenario files and the case
registry never imports the filter, the QP backends or SciPy (``mjcbf``'s startup relies on it).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from mjcbf.scenario.barrier_types import BarrierType
from mjcbf.scenario.case import Case
from mjcbf.scenario.loader import (
    apply_overrides,
    load_scenario,
    parse_scenario,
    parse_waypoints,
)
from mjcbf.scenario.model import (
    BarrierConfig,
    ControllerConfig,
    FilterConfig,
    Scenario,
    VideoConfig,
    WaypointConfig,
    WaypointsConfig,
)
from mjcbf.scenario.registry import (
    case_names,
    get_case,
    register_barrier_type,
    register_case,
)
from mjcbf.scenario.schema import ScenarioError, Section
from mjcbf.scenario.yaml_reader import parse_yaml_value, read_yaml

if TYPE_CHECKING:
    from mjcbf.scenario.build import Setup, build

#: names that load their module on first use
_LAZY = {"Setup": "mjcbf.scenario.build", "build": "mjcbf.scenario.build"}

__all__ = [
    "BarrierConfig",
    "BarrierType",
    "Case",
    "Setup",
    "build",
    "case_names",
    "get_case",
    "register_barrier_type",
    "register_case",
    "ControllerConfig",
    "FilterConfig",
    "Scenario",
    "ScenarioError",
    "Section",
    "VideoConfig",
    "WaypointConfig",
    "WaypointsConfig",
    "apply_overrides",
    "load_scenario",
    "parse_scenario",
    "parse_waypoints",
    "parse_yaml_value",
    "read_yaml",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'mjcbf.scenario' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
