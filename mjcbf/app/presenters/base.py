"""How a case's runs are shown: the application's side of a case.

A :class:`Presenter` draws a run's figures, renders its video, adds keys to ``mjcbf inspect``,
adds subcommands and tells ``mjcbf bench`` how to measure the case. A case names its presenter
by ``Case.presenter`` (``"module:object"``); :func:`presenter_for` loads it once. The defaults
here suit any system: states and inputs, barriers and the task path, the model's video.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from mjcbf.exceptions import RegistryError

if TYPE_CHECKING:
    from mjcbf.scenario.build import Setup
    from mjcbf.scenario.case import Case
    from mjcbf.scenario.model import Scenario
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
    #: acceptance target of the filter step median [us], or None for no target
    filter_target_us: float | None = None
    #: target of the whole run with video [s] and whether ``mjcbf run`` is timed in a new
    #: process (None: neither)
    run_with_video_target_s: float | None = None
    #: whether this case's scenario is the one the rendering benchmark renders
    render_benchmark: bool = False
    #: pieces of the filter step the case times itself (``Case.bench_pieces``): name -> label
    piece_labels: tuple[tuple[str, str], ...] = ()
    #: targets of named scenarios, replacing the case-wide ones above; the keys are
    #: 'filter_us', 'run_with_video_s', 'loop_over_filter' (whole loop step / filter step,
    #: means) and 'real_time_factor' (the simulation alone)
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


class Presenter:
    """Base class of presenters: every hook has a default that suits any system."""

    #: (metrics key, label) pairs that ``mjcbf run`` prints after a run
    summary_keys: tuple[tuple[str, str], ...] = ()
    bench: BenchSettings = BenchSettings()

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


_PRESENTERS: dict[str, Presenter] = {}


def presenter_for(case: Case) -> Presenter:
    """The presenter ``case.presenter`` names (loaded once), or the default one."""
    ref = getattr(case, "presenter", "")
    if not ref:
        return _PRESENTERS.setdefault("", Presenter())
    found = _PRESENTERS.get(ref)
    if found is None:
        module, _, attr = ref.partition(":")
        try:
            found = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise RegistryError(
                f"case {case.name!r}: presenter {ref!r} cannot be loaded ({exc})"
            ) from None
        if isinstance(found, type):
            found = found()
        if not isinstance(found, Presenter):
            raise RegistryError(f"case {case.name!r}: {ref!r} is not a mjcbf.app.Presenter")
        _PRESENTERS[ref] = found
    return found
