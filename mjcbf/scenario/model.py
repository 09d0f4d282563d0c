"""A validated scenario as plain dataclasses (what ``load_scenario`` returns).

The sections every scenario shares are typed here; ``Scenario.system`` and the reference of
``Scenario.controller`` are the case's own config objects (see ``mjcbf.scenario.case.Case``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from mjcbf.control.baselines import BaselineSettings
from mjcbf.control.references import Reference, Waypoint, WaypointReference
from mjcbf.sim.faults import FaultsConfig

if TYPE_CHECKING:
    from mjcbf.scenario.barrier_types import BarrierType
    from mjcbf.scenario.case import Case


class ReferenceConfig(Protocol):
    """A controller's reference as the scenario gives it: builds the reference z_ref(t)."""

    @property
    def segment_ends(self) -> list[float]:
        """End times [s] of the reference's segments (task_end_errors is taken at each)."""
        ...

    def build(self) -> Reference: ...


@dataclass
class WaypointConfig:
    target: np.ndarray  # (d,) task-space target
    until: float  # [s]


@dataclass
class WaypointsConfig:
    """``controller.waypoints``: piecewise-constant targets, each held until its time."""

    waypoints: list[WaypointConfig]

    @property
    def segment_ends(self) -> list[float]:
        return [w.until for w in self.waypoints]

    @property
    def targets(self) -> np.ndarray:
        """(W, d) the waypoints' targets."""
        return np.array([w.target for w in self.waypoints])

    def build(self) -> WaypointReference:
        return WaypointReference([Waypoint(w.target, w.until) for w in self.waypoints])


@dataclass
class ControllerConfig:
    kp: np.ndarray  # (d,) [1/s]
    reference: Any  # a ReferenceConfig

    @property
    def waypoints(self) -> list[WaypointConfig] | None:
        """The waypoints, for a waypoint reference (None otherwise)."""
        return getattr(self.reference, "waypoints", None)


@dataclass
class BarrierConfig:
    """The ``barrier`` section. Barrier types with more keys subclass it."""

    type: str
    eps: float | None  # eigenvalue barriers: lambda_i >= eps
    class_k: str
    gamma: float
    #: 'auto' (default): the margin between control samples learned online by the filter's
    #: sampled-data term (mjcbf.filter.sampled_data); a number: the rows keep h >=
    #: sample_margin at the samples instead (in the barrier's units; 0: no margin)
    sample_margin: float | str | None = "auto"


@dataclass
class EigenvalueBarrierConfig(BarrierConfig):
    """The eigenvalue barrier types' keys: and the state-limit rows with them."""

    joint_limits: bool | None = None  # None: on where the system's state has limits
    joint_limit_margin: float = 0.05  # [rad or m]


@dataclass
class FilterConfig:
    solver: str
    weight: np.ndarray | None  # diagonal of W
    gamma_reg: np.ndarray | None  # diagonal of Gamma
    input_lower: np.ndarray | None
    input_upper: np.ndarray | None
    slack_penalty: float | None
    regularization: float
    single_row_closed_form: bool  # exact projection instead of the solver for one row
    active_set_guess: bool  # certified active-set guess before the solver
    velocity_limit: np.ndarray | None = None  # |u_j| <= v_j: a box, with input_lower/upper


@dataclass
class VideoConfig:
    fps: float
    width: int
    height: int
    quality: str
    camera: str | None
    duration: float | None  # seconds of simulation to show (default: all)
    #: 'side_by_side': the nominal run beside the filtered one in one MP4; 'single': one run
    layout: str = "side_by_side"
    #: simulated seconds per second of video (2: the run plays at twice its speed)
    speed: float = 1.0


@dataclass
class Scenario:
    name: str
    description: str
    file: Path
    system_type: str  # the case's name
    system: Any  # the case's config (components, initial_state, ...)
    duration: float  # [s]
    control_dt: float  # [s]
    controller: ControllerConfig
    barrier: BarrierConfig
    filter: FilterConfig
    video: VideoConfig
    raw: dict = field(repr=False, default_factory=dict)
    baselines: BaselineSettings = field(default_factory=BaselineSettings)  # mjcbf compare
    faults: FaultsConfig | None = None  # between the filter and the plant (None: no faults)
    #: the registered case of ``system.type`` (resolved once, when the scenario is made)
    case: Case = field(default=None, repr=False, compare=False)  # type: ignore[assignment]
    #: the registered barrier type of ``barrier.type`` (resolved once, likewise)
    barrier_type: BarrierType = field(default=None, repr=False, compare=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        from mjcbf.scenario.registry import get_barrier_type, get_case

        if self.case is None:
            self.case = get_case(self.system_type)
        if self.barrier_type is None:
            self.barrier_type = get_barrier_type(self.barrier.type)

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.control_dt))
