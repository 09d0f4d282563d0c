"""mjcbf: task-space singularity avoidance with control barrier functions on MuJoCo models.

What a user's own script needs is exported here; ``import mjcbf`` is light (names load on first
use) and changes no environment variable and no matplotlib backend.

    import mjcbf
    arm = mjcbf.MujocoArm(model, site="end_effector", data=data)
    barrier = mjcbf.EigenvalueBarrier(arm, eps=0.05)
    flt = mjcbf.SafetyFilter(arm, [barrier])
    u = flt.filter(arm.state(), u_nominal).u
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: public name -> module that defines it
_EXPORTS = {
    # the filter, its result and the errors a caller catches
    "SafetyFilter": "mjcbf.filter.safety_filter",
    "FilterResult": "mjcbf.filter.safety_filter",
    "CbfProblem": "mjcbf.filter.safety_filter",
    "MjcbfError": "mjcbf.exceptions",
    "ScenarioError": "mjcbf.exceptions",
    "ModelError": "mjcbf.exceptions",
    "NoSolutionFound": "mjcbf.exceptions",
    "QpError": "mjcbf.exceptions",
    "RegistryError": "mjcbf.exceptions",
    "VideoUnavailable": "mjcbf.exceptions",
    # systems
    "ControlAffineSystem": "mjcbf.systems.base",
    "MujocoArm": "mjcbf.cases.arm.system",
    "MagneticNeedle": "mjcbf.cases.needle.system",
    "CoilArray": "mjcbf.cases.needle.magnetics",
    # barriers and class-K functions
    "Barrier": "mjcbf.barriers.base",
    "BarrierValues": "mjcbf.barriers.base",
    "EigenvalueBarrier": "mjcbf.barriers.eigenvalue",
    "TwoLinkAnalyticBarrier": "mjcbf.cases.arm.two_link",
    "LinearClassK": "mjcbf.barriers.class_k",
    "OddQuadraticClassK": "mjcbf.barriers.class_k",
    "make_class_k": "mjcbf.barriers.class_k",
    # QP backends
    "make_solver": "mjcbf.qp",
    "solver_names": "mjcbf.qp",
    "QpSolver": "mjcbf.qp.base",
    "QpSolution": "mjcbf.qp.base",
    # controllers, references, the loop and its record
    "TaskSpaceController": "mjcbf.control.controllers",
    "WaypointReference": "mjcbf.control.references",
    "PathReference": "mjcbf.control.references",
    "Waypoint": "mjcbf.control.references",
    "simulate": "mjcbf.sim.loop",
    "Rollout": "mjcbf.sim.rollout",
    "compute_metrics": "mjcbf.sim.metrics",
    "analyze": "mjcbf.singularity",
    "StateLimitBarrier": "mjcbf.barriers.state_limits",
    "menagerie_path": "mjcbf.menagerie",
    # scenarios: loading, building, running
    "Scenario": "mjcbf.scenario.model",
    "load_scenario": "mjcbf.scenario.loader",
    "build": "mjcbf.app.build",
    "Setup": "mjcbf.app.build",
    "simulate_scenario": "mjcbf.app.runner",
    "run_scenario": "mjcbf.app.runner",
    "RunOutput": "mjcbf.app.runner",
    # the registry of cases and barrier types
    "Case": "mjcbf.case",
    "BenchSettings": "mjcbf.case",
    "BarrierType": "mjcbf.barriers.types",
    "register_case": "mjcbf.registry",
    "register_barrier_type": "mjcbf.registry",
    "get_case": "mjcbf.registry",
    "case_names": "mjcbf.registry",
}

__all__ = [
    "Barrier",
    "BarrierType",
    "BarrierValues",
    "BenchSettings",
    "Case",
    "CbfProblem",
    "CoilArray",
    "ControlAffineSystem",
    "EigenvalueBarrier",
    "FilterResult",
    "LinearClassK",
    "MagneticNeedle",
    "MjcbfError",
    "ModelError",
    "MujocoArm",
    "NoSolutionFound",
    "OddQuadraticClassK",
    "PathReference",
    "QpError",
    "QpSolution",
    "QpSolver",
    "RegistryError",
    "Rollout",
    "RunOutput",
    "SafetyFilter",
    "Scenario",
    "ScenarioError",
    "Setup",
    "StateLimitBarrier",
    "TaskSpaceController",
    "TwoLinkAnalyticBarrier",
    "VideoUnavailable",
    "Waypoint",
    "WaypointReference",
    "analyze",
    "build",
    "case_names",
    "compute_metrics",
    "get_case",
    "load_scenario",
    "make_class_k",
    "make_solver",
    "menagerie_path",
    "register_barrier_type",
    "register_case",
    "run_scenario",
    "simulate",
    "simulate_scenario",
    "solver_names",
    "__version__",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        if name.startswith("__"):
            raise AttributeError(f"module 'mjcbf' has no attribute {name!r}")
        _legacy = importlib.import_module("mjcbf._legacy")
        if name in _legacy.MODULES:  # an old module path, e.g. mjcbf.safety_filter
            return importlib.import_module(f"mjcbf.{name}")
        return _legacy.legacy_attribute("", name)
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def _install_legacy_paths() -> None:
    importlib.import_module("mjcbf._legacy").install()


_install_legacy_paths()

if TYPE_CHECKING:
    from mjcbf.app.build import Setup, build
    from mjcbf.app.runner import RunOutput, run_scenario, simulate_scenario
    from mjcbf.barriers.base import Barrier, BarrierValues
    from mjcbf.barriers.class_k import LinearClassK, OddQuadraticClassK, make_class_k
    from mjcbf.barriers.eigenvalue import EigenvalueBarrier
    from mjcbf.barriers.state_limits import StateLimitBarrier
    from mjcbf.barriers.types import BarrierType
    from mjcbf.case import BenchSettings, Case
    from mjcbf.cases.arm.system import MujocoArm
    from mjcbf.cases.arm.two_link import TwoLinkAnalyticBarrier
    from mjcbf.cases.needle.magnetics import CoilArray
    from mjcbf.cases.needle.system import MagneticNeedle
    from mjcbf.control.controllers import TaskSpaceController
    from mjcbf.control.references import PathReference, Waypoint, WaypointReference
    from mjcbf.exceptions import (
        MjcbfError,
        ModelError,
        NoSolutionFound,
        QpError,
        RegistryError,
        ScenarioError,
        VideoUnavailable,
    )
    from mjcbf.filter.safety_filter import CbfProblem, FilterResult, SafetyFilter
    from mjcbf.menagerie import menagerie_path
    from mjcbf.qp import make_solver, solver_names
    from mjcbf.qp.base import QpSolution, QpSolver
    from mjcbf.registry import case_names, get_case, register_barrier_type, register_case
    from mjcbf.scenario.loader import load_scenario
    from mjcbf.scenario.model import Scenario
    from mjcbf.sim.loop import simulate
    from mjcbf.sim.metrics import compute_metrics
    from mjcbf.sim.rollout import Rollout
    from mjcbf.singularity import analyze
