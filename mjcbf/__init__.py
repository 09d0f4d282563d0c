"""mjcbf: task-space singularity avoidance with control barrier functions on MuJoCo models.

The library's concepts are exported here; scenario files live under :mod:`mjcbf.scenario`
and the application (command line, runner, plots, video) under :mod:`mjcbf.app`.
``import mjcbf`` is light (names load on first use) and changes no environment variable, no
import machinery and no matplotlib backend.

    import mjcbf
    arm = mjcbf.MujocoArm(model, site="attachment_site", data=data)
    barrier = mjcbf.EigenvalueBarrier(arm, eps=0.01)
    flt = mjcbf.SafetyFilter(arm, [barrier], velocity_limit=3.14)
    u = flt.filter(arm.state(), u_nominal).u
"""

from __future__ import annotations

import importlib
import warnings
from typing import TYPE_CHECKING, Any

__version__ = "0.2.0"

#: public name -> module that defines it
_EXPORTS = {
    # the filter, its result and the errors a caller catches
    "SafetyFilter": "mjcbf.filter.safety_filter",
    "TorqueSafetyFilter": "mjcbf.filter.torque_filter",
    "TorqueFilterResult": "mjcbf.filter.torque_filter",
    "FilterResult": "mjcbf.filter.result",
    "FilterStatus": "mjcbf.filter.result",
    "CbfProblem": "mjcbf.filter.result",
    "MjcbfError": "mjcbf.exceptions",
    "ModelError": "mjcbf.exceptions",
    "NoSolutionFound": "mjcbf.exceptions",
    "QpError": "mjcbf.exceptions",
    "ScenarioError": "mjcbf.exceptions",
    # systems
    "ControlAffineSystem": "mjcbf.systems.base",
    "MujocoArm": "mjcbf.systems.mujoco_arm",
    "ArmDynamics": "mjcbf.systems.arm_dynamics",
    "MagneticNeedle": "mjcbf.cases.needle.system",
    "CoilArray": "mjcbf.cases.needle.magnetics",
    "menagerie_path": "mjcbf.systems.menagerie",
    "analyze": "mjcbf.systems.singularity",
    # barriers and class-K functions
    "Barrier": "mjcbf.barriers.base",
    "BarrierValues": "mjcbf.barriers.base",
    "EigenvalueBarrier": "mjcbf.barriers.eigenvalue",
    "StateLimitBarrier": "mjcbf.barriers.state_limits",
    "SecondOrderEigenvalueBarrier": "mjcbf.barriers.second_order",
    "JointRangeBarrier": "mjcbf.barriers.second_order",
    "JointSpeedBarrier": "mjcbf.barriers.second_order",
    "TwoLinkAnalyticBarrier": "mjcbf.cases.arm.two_link",
    "ClassK": "mjcbf.barriers.class_k",
    "LinearClassK": "mjcbf.barriers.class_k",
    "OddQuadraticClassK": "mjcbf.barriers.class_k",
    "make_class_k": "mjcbf.barriers.class_k",
    # QP backends
    "QpSolver": "mjcbf.qp.base",
    "QpSolution": "mjcbf.qp.base",
    "make_solver": "mjcbf.qp",
    "solver_names": "mjcbf.qp",
    "register_solver": "mjcbf.qp.registry",
    # controllers, references, the loop and its record
    "TaskSpaceController": "mjcbf.control.controllers",
    "WaypointReference": "mjcbf.control.references",
    "PathReference": "mjcbf.control.references",
    "Waypoint": "mjcbf.control.references",
    "simulate": "mjcbf.sim.loop",
    "Rollout": "mjcbf.sim.rollout",
    "compute_metrics": "mjcbf.sim.metrics",
    # the compute backend
    "set_backend": "mjcbf.accel",
    "get_backend": "mjcbf.accel",
}

#: names exported here before 0.2 that now live under mjcbf.scenario or mjcbf.app: still
#: found (with a DeprecationWarning naming the new place), not listed in __all__
_MOVED = {
    "Scenario": "mjcbf.scenario",
    "load_scenario": "mjcbf.scenario",
    "build": "mjcbf.scenario",
    "Setup": "mjcbf.scenario",
    "Case": "mjcbf.scenario",
    "BarrierType": "mjcbf.scenario",
    "register_case": "mjcbf.scenario",
    "register_barrier_type": "mjcbf.scenario",
    "get_case": "mjcbf.scenario",
    "case_names": "mjcbf.scenario",
    "RegistryError": "mjcbf.exceptions",
    "VideoUnavailable": "mjcbf.exceptions",
    "simulate_scenario": "mjcbf.app",
    "run_scenario": "mjcbf.app",
    "RunOutput": "mjcbf.app",
    "BenchSettings": "mjcbf.app",
}

__all__ = [
    "ArmDynamics",
    "Barrier",
    "BarrierValues",
    "CbfProblem",
    "ClassK",
    "CoilArray",
    "ControlAffineSystem",
    "EigenvalueBarrier",
    "FilterResult",
    "FilterStatus",
    "JointRangeBarrier",
    "JointSpeedBarrier",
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
    "Rollout",
    "SafetyFilter",
    "ScenarioError",
    "SecondOrderEigenvalueBarrier",
    "StateLimitBarrier",
    "TaskSpaceController",
    "TorqueFilterResult",
    "TorqueSafetyFilter",
    "TwoLinkAnalyticBarrier",
    "Waypoint",
    "WaypointReference",
    "__version__",
    "analyze",
    "compute_metrics",
    "get_backend",
    "make_class_k",
    "make_solver",
    "menagerie_path",
    "register_solver",
    "set_backend",
    "simulate",
    "solver_names",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value  # later lookups skip __getattr__
        return value
    moved = _MOVED.get(name)
    if moved is not None:
        warnings.warn(f"mjcbf.{name} moved to {moved}.{name}", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(moved), name)
    raise AttributeError(f"module 'mjcbf' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:
    from mjcbf.accel import get_backend, set_backend
    from mjcbf.barriers.base import Barrier, BarrierValues
    from mjcbf.barriers.class_k import ClassK, LinearClassK, OddQuadraticClassK, make_class_k
    from mjcbf.barriers.eigenvalue import EigenvalueBarrier
    from mjcbf.barriers.second_order import (
        JointRangeBarrier,
        JointSpeedBarrier,
        SecondOrderEigenvalueBarrier,
    )
    from mjcbf.barriers.state_limits import StateLimitBarrier
    from mjcbf.cases.arm.two_link import TwoLinkAnalyticBarrier
    from mjcbf.cases.needle.magnetics import CoilArray
    from mjcbf.cases.needle.system import MagneticNeedle
    from mjcbf.control.controllers import TaskSpaceController
    from mjcbf.control.references import PathReference, Waypoint, WaypointReference
    from mjcbf.exceptions import MjcbfError, ModelError, NoSolutionFound, QpError, ScenarioError
    from mjcbf.filter.result import CbfProblem, FilterResult, FilterStatus
    from mjcbf.filter.safety_filter import SafetyFilter
    from mjcbf.filter.torque_filter import TorqueFilterResult, TorqueSafetyFilter
    from mjcbf.qp import make_solver, solver_names
    from mjcbf.qp.base import QpSolution, QpSolver
    from mjcbf.qp.registry import register_solver
    from mjcbf.sim.loop import simulate
    from mjcbf.sim.metrics import compute_metrics
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.arm_dynamics import ArmDynamics
    from mjcbf.systems.menagerie import menagerie_path
    from mjcbf.systems.mujoco_arm import MujocoArm
    from mjcbf.systems.singularity import analyze
