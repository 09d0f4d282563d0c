"""A case: everything specific to one kind of system, behind one object.

The general modules (scenario loading, building, running, the command line, compare, sweep,
bench) ask the scenario's case (``Scenario.case``, looked up by ``system.type`` in
``mjcbf.registry``) and never name one. A case owns its ``system`` section and validation, its
reference, the system it builds, setup warnings, extra metrics, plots, video decorations,
``inspect`` details, cache prewarming, extra commands and bench settings. Register a new one
with :func:`mjcbf.register_case` or the entry-point group ``mjcbf.cases``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

if TYPE_CHECKING:
    from mjcbf.app.build import Setup
    from mjcbf.barriers.base import Barrier
    from mjcbf.scenario.model import Scenario
    from mjcbf.scenario.schema import Section
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.base import ControlAffineSystem

Command = Callable[[argparse.Namespace], int]


@dataclass(frozen=True)
class BenchSettings:
    """How ``mjcbf bench`` measures a case's scenarios."""

    #: overrides of ``--quick`` (short runs that still call the solver)
    quick_overrides: tuple[str, ...] = ()
    #: clean rollouts pooled for the filter-step statistics
    rollout_repeats: int = 3
    #: acceptance target of the filter step median [us] (None: no target)
    filter_target_us: float | None = None
    #: target of the whole run with video [s] and whether ``mjcbf run`` is timed in a new
    #: process (None: neither)
    run_with_video_target_s: float | None = None
    #: whether this case's scenario is the one the rendering benchmark renders
    render_benchmark: bool = False
    #: pieces of the filter step the case times itself (``Case.bench_pieces``): name -> label
    piece_labels: tuple[tuple[str, str], ...] = ()
    #: targets of named scenarios, replacing the case-wide ones above: 'filter_us',
    #: 'run_with_video_s', 'loop_over_filter' (whole loop step / filter step, means) and
    #: 'real_time_factor' (the simulation alone)
    scenario_targets: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = ()

    def target(self, scenario: str, key: str) -> float | None:
        """The target ``key`` of scenario ``scenario`` (None: no target)."""
        for name, targets in self.scenario_targets:
            if name == scenario:
                return dict(targets).get(key)
        return {
            "filter_us": self.filter_target_us,
            "run_with_video_s": self.run_with_video_target_s,
        }.get(key)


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
    #: (metrics key, label) pairs that ``mjcbf run`` prints after a run
    summary_keys: tuple[tuple[str, str], ...] = ()
    bench: BenchSettings = BenchSettings()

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

    def setup_notes(self, scn: Scenario, system: ControlAffineSystem) -> list[str]:
        """What the scenario left to defaults and the case chose (printed by ``mjcbf run``)."""
        return []

    # --- outputs --------------------------------------------------------------------------
    def extra_metrics(self, scn: Scenario, setup: Setup, rollout: Rollout) -> dict:
        """Metrics of the case's own, added to metrics.json (keys in ``metric_keys``)."""
        return {}

    def sweep_metric_keys(self, scn: Scenario) -> tuple[str, ...]:
        """The case's metrics that a sweep of ``scn`` keeps (one column each)."""
        return self.metric_keys

    def write_plots(
        self,
        scn: Scenario,
        setup: Setup,
        nominal: Rollout | None,
        filtered: Rollout | None,
        out_dir: Path,
    ) -> list[Path]:
        """The run's figures (default: states and inputs, barriers, the task path)."""
        from mjcbf.app import plots

        return plots.write_default_plots(scn, setup, nominal, filtered, out_dir)

    def render_video(
        self,
        scn: Scenario,
        setup: Setup,
        rollout: Rollout,
        path: Path,
        log: TextIO,
        render_times_ns: list[int] | None = None,
        nominal: Rollout | None = None,
    ) -> int:
        """The MP4 of ``rollout``; returns its frame count (default: the MuJoCo model as it
        moves, without decorations). With ``nominal`` (the run without the filter), the two side
        by side on one time base, the nominal one left. ``render_times_ns`` receives each
        frame's render time."""
        from mjcbf.app import render

        return render.render_system_video(
            scn,
            setup.system,
            rollout,
            path,
            log=log,
            render_times_ns=render_times_ns,
            nominal=nominal,
        )

    def inspect_details(self, system: ControlAffineSystem, state: np.ndarray) -> dict:
        """Extra keys of ``mjcbf inspect --json`` at ``state``."""
        return {}

    def prewarm(self, scenarios: list[Scenario], log: TextIO) -> None:
        """Build what the runs of a sweep share (caches), once, before the workers start."""

    def bench_pieces(self, setup: Setup, x: np.ndarray) -> dict[str, Callable[[], object]]:
        """Parts of the filter step at state x that ``mjcbf bench`` times one by one, beyond
        the generic ones (names as in ``bench.piece_labels``)."""
        return {}

    def bench_peers(self, scn: Scenario) -> list[Any] | dict[str, str]:
        """Other tools' control loops on the same model and path, for ``mjcbf bench``'s peer
        section: steppers (``mjcbf.app.bench.step.Stepper``), timed in lockstep with mjcbf's
        step; ``{"skipped": why}`` where the peer tool is not installed; [] for none."""
        return []

    def add_commands(self, subparsers: Any) -> dict[str, Command]:
        """Subcommands of the case's own (e.g. ``map``): add parsers, return their handlers."""
        return {}

    def __repr__(self) -> str:
        return f"<mjcbf case {self.name!r}>"
