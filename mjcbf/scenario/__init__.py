"""Scenario files: reading, validating, and the dataclasses a validated scenario is made of."""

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
from mjcbf.scenario.schema import ScenarioError, Section
from mjcbf.scenario.yaml_reader import parse_yaml_value, read_yaml

__all__ = [
    "BarrierConfig",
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
