"""The simulation loop, its recorded Rollout, and the metrics that summarize one.

The names load their modules on first use, so that a light submodule (``mjcbf.sim.faults``,
which the scenario dataclasses use) does not import the loop, the filter and SciPy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mjcbf.sim.loop import NominalController, simulate
    from mjcbf.sim.metrics import compute_metrics, spike_ratio
    from mjcbf.sim.rollout import STATUS_CODES, Rollout

#: public name -> module that defines it
_EXPORTS = {
    "STATUS_CODES": "mjcbf.sim.rollout",
    "NominalController": "mjcbf.sim.loop",
    "Rollout": "mjcbf.sim.rollout",
    "compute_metrics": "mjcbf.sim.metrics",
    "simulate": "mjcbf.sim.loop",
    "spike_ratio": "mjcbf.sim.metrics",
}

__all__ = [
    "STATUS_CODES",
    "NominalController",
    "Rollout",
    "compute_metrics",
    "simulate",
    "spike_ratio",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mjcbf.sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
