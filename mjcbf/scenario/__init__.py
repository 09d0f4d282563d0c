"""Scenario files: the declared keys, reading and validating, the case registry, and building a
validated scenario into the library's objects (:func:`build`)."""

from mjcbf.scenario.barrier_types import BarrierType
from mjcbf.scenario.build import Setup, build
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
