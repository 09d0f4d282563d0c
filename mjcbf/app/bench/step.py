"""The control step, timed step by step on a scenario's whole path: what a user's own loop pays
per step (read the state, nominal controller, safety filter, integrate), without the recorder's
logging; and other tools' steps on the same path (a case's ``bench_peers``).

Every stepper advances in lockstep, one step each in turn, so that the host's speed changes
(this machine switches between two speed states within seconds) hit all of them alike: their
ratio is what the comparison is about.
"""

from __future__ import annotations

import gc
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from mjcbf.app.bench.timing import ns

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario

#: what the mjcbf step covers, for the report
STEP_DEFINITION = (
    "x = system.state(); u_ref = controller.compute(t, x); u = filter.filter(x, u_ref).u; "
    "system.step(u, dt): perf_counter_ns around each step"
)


class Stepper(Protocol):
    """One tool's control loop on a scenario's path, advanced a step at a time."""

    key: str  # the results' key ("mjcbf", "mink", ...)

    def reset(self) -> None:
        """Back to the scenario's initial state (fresh objects)."""

    def step(self, i: int) -> None:
        """Control step i (the timed part)."""

    def after_step(self, i: int) -> None:
        """Bookkeeping after step i, not timed (e.g. sigma_min)."""

    def summary(self) -> dict[str, Any]:
        """What the report shows beside the timings."""


class MjcbfStepper:
    """mjcbf's nominal controller, safety filter and system step, as ``simulate`` runs them."""

    key = "mjcbf"

    def __init__(self, scn: Scenario) -> None:
        self.scn = scn
        self.dt = scn.control_dt

    def reset(self) -> None:
        from mjcbf.scenario.build import build

        setup = build(self.scn, cbf=True)
        assert setup.safety_filter is not None
        self.system, self.ctl, self.flt = setup.system, setup.controller, setup.safety_filter

    def step(self, i: int) -> None:
        x = self.system.state()
        u_ref, _ = self.ctl.compute(i * self.dt, x)
        self.system.step(self.flt.filter(x, u_ref).u, self.dt)

    def after_step(self, i: int) -> None:
        pass

    def summary(self) -> dict[str, Any]:
        return {"definition": STEP_DEFINITION}


def time_interleaved(steppers: list[Stepper], steps: int, repeats: int) -> dict[str, dict]:
    """Per-step timings [us] of every stepper over ``repeats`` runs of ``steps`` steps each,
    advanced in lockstep; per stepper: median, p90, mean, each run's median, and its summary."""
    times = {s.key: np.empty((repeats, steps)) for s in steppers}
    for r in range(repeats):
        for s in steppers:
            s.reset()
        gc.collect()
        for i in range(steps):
            for s in steppers:
                t0 = ns()
                s.step(i)
                times[s.key][r, i] = ns() - t0
                s.after_step(i)
    out = {}
    for s in steppers:
        us = times[s.key] / 1e3
        out[s.key] = {
            "median_us": float(np.median(us)),
            "p90_us": float(np.percentile(us, 90)),
            "mean_us": float(us.mean()),
            "per_run_median_us": [float(v) for v in np.median(us, axis=1)],
            "steps": steps,
            "runs": repeats,
            **s.summary(),
        }
    return out


def time_control_step(scn: Scenario, repeats: int, peers: list[Stepper] | None = None) -> dict:
    """mjcbf's step on the scenario's path, and each peer's, in lockstep: ``{"mjcbf": ...,
    <peer key>: ...}``."""
    steps = int(round(scn.duration / scn.control_dt))
    return time_interleaved([MjcbfStepper(scn), *(peers or [])], steps, repeats)
