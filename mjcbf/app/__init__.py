"""The application on top of the library: the command line, running scenarios into their
outputs, compare, sweep, bench, plots, video and the viewer."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_EXPORTS = {
    "simulate_scenario": "mjcbf.app.runner",
    "run_scenario": "mjcbf.app.runner",
    "RunOutput": "mjcbf.app.runner",
    "BenchSettings": "mjcbf.app.presenters.base",
    "Presenter": "mjcbf.app.presenters.base",
}

__all__ = ["BenchSettings", "Presenter", "RunOutput", "run_scenario", "simulate_scenario"]


def __getattr__(name: str) -> Any:  # the runner imports matplotlib's and MuJoCo's machinery
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mjcbf.app' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


if TYPE_CHECKING:
    from mjcbf.app.presenters.base import BenchSettings, Presenter
    from mjcbf.app.runner import RunOutput, run_scenario, simulate_scenario
