"""The simulation loop, its recorded Rollout, and the metrics that summarize one."""

from mjcbf.sim.loop import NominalController, simulate
from mjcbf.sim.metrics import compute_metrics, spike_ratio
from mjcbf.sim.rollout import STATUS_CODES, Rollout

__all__ = [
    "STATUS_CODES",
    "NominalController",
    "Rollout",
    "compute_metrics",
    "simulate",
    "spike_ratio",
]
