"""A case: everything specific to one kind of system on the scenario's side, behind one object.

Scenario loading and building ask the scenario's case (``Scenario.case``, resolved once from
``system.type`` when the scenario is read) and never name one. A case owns its ``system``
section and validation, its reference, the system it builds, setup warnings and notes, extra
metrics and cache prewarming. How its runs are shown (plots, video, ``inspect`` details, extra
commands, bench settings) is the application's: a :class:`mjcbf.app.Presenter` named by
:attr:`Case.presenter`. Register a new case with :func:`mjcbf.scenario.register_case` or the
entry-point group ``mjcbf.cases``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

if TYPE_CHECKING:
    from mjcbf.barriers.base import Barrier
    from mjcbf.scenario.build import Setup
    from mjcbf.scenario.model import Scenario
    from mjcbf.scenario.schema import Section
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.base import ControlAffineSystem


class Case:
    """Base class of cases. Subclasses set ``name`` and implement the four abstract hooks;
    the others have defaults that suit any system."""

    #: the value of ``system.type``
    name: str = ""
    description: str = ""
    #: ``barrier.type`` values the case accepts, in the order error messages list them
    barrier_types: tuple[str, ...] = ()
    #: scalar metrics that ``extra_metrics`` adds (one column each in sweep tables)
    metric_keys: tuple[str, ...] = ()
    #: ``"module:object"`` of the case's app-side presenter (:class:`mjcbf.app.Presenter`);
    #: empty: the default presenter (states and inputs, barriers, the task path, the model's video)
    presenter: str = ""

    # --- the scenario ---------------------------------------------------------------------
    def parse_system(self, sec: Section, base: Path) -> Any:
        """The ``system`` section (``type`` is read): a config with ``components`` (task
        component names) and ``initial_state``; paths relative to ``base``."""
        raise NotImplementedError

    def input_count(self, cfg: Any) -> int:
        """m, the number of inputs of a system built from ``cfg`` (for the filter's vectors)."""
        raise NotImplementedError

    def parse_reference(self, ctl: Section, cfg: Any) -> Any:
        """The reference keys of ``controller`` (``kp`` is read): a ReferenceConfig."""
        raise NotImplementedError

    def state_count(self, cfg: Any) -> int:
        """n, the length of a system's state built from ``cfg`` (default: m, as for qdot = u)."""
        return self.input_count(cfg)

    def parse_mismatch(self, sec: Section, cfg: Any) -> dict[str, float | str]:
        """``faults.model_mismatch``: the plant's parameters that differ from the model's (every
        key read here; ``sec.finish()`` refuses the others). A case without any refuses all."""
        return {}

    def build_plant(self, scn: Scenario, system: ControlAffineSystem) -> ControlAffineSystem:
        """The system that moves under ``faults.model_mismatch``: a new one, or ``system`` with
        its plant-side parameters changed (the filter's model must stay as it was built)."""
        return system

    def check_timing(self, sim: Section, sys_sec: Section, cfg: Any, control_dt: float) -> None:
        """Refuse timing the system cannot run at (e.g. control_dt not a multiple of its
        physics step)."""

    # --- building -------------------------------------------------------------------------
    def build_system(self, scn: Scenario) -> ControlAffineSystem:
        """A fresh system at the scenario's initial state."""
        raise NotImplementedError

    def setup_warnings(
        self, scn: Scenario, system: ControlAffineSystem, barriers: list[Barrier]
    ) -> list[str]:
        """Warnings about a scenario that runs but may not do what the user expects."""
        return []

    def build_controller(self, scn: Scenario, system: ControlAffineSystem) -> Any:
        """The nominal controller; default None: the task-space pseudo-inverse controller
        (:class:`~mjcbf.control.TaskSpaceController`) on the scenario's reference."""
        return None

    def build_filter(self, scn: Scenario, system: ControlAffineSystem, barriers: list) -> Any:
        """The case's own safety filter for the loop (``filter(x, u_ref)``, ``barriers``,
        ``sampled_data``, ``describe()``); default None: the CBF-QP
        (:class:`~mjcbf.filter.SafetyFilter`) on ``barriers``."""
        return None

    def setup_notes(self, scn: Scenario, system: ControlAffineSystem) -> list[str]:
        """What the scenario left to defaults and the case chose (printed by ``mjcbf run``)."""
        return []

    # --- outputs --------------------------------------------------------------------------
    def extra_metrics(self, scn: Scenario, setup: Setup, rollout: Rollout) -> dict:
        """Metrics of the case's own, added to metrics.json (keys in ``metric_keys``)."""
        return {}

    def run_warnings(self, scn: Scenario, setup: Setup, metrics: dict) -> list[str]:
        """Warnings about a finished run, from its ``metrics`` (e.g. a cross-check that the
        barrier's data agreed with what the run met); added to metrics.json's ``warnings``."""
        return []

    def sweep_metric_keys(self, scn: Scenario) -> tuple[str, ...]:
        """The case's metrics that a sweep of ``scn`` keeps (one column each)."""
        return self.metric_keys

    def prewarm(self, scenarios: list[Scenario], log: TextIO) -> None:
        """Build what the runs of a sweep share (caches), once, before the workers start."""

    def __repr__(self) -> str:
        return f"<mjcbf case {self.name!r}>"
