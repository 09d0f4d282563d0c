"""mjcbf's control step, timed step by step on a scenario's whole path: what a user's own
loop pays per step (read the state, nominal controller, safety filter, integrate), without the
recorder's logging. The peer tools (mink) are timed on the same definition."""

from __future__ import annotations

import gc
from typing import TYPE_CHECKING

import numpy as np

from mjcbf.app.bench.timing import ns

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario

#: what the step timing covers, for the report
STEP_DEFINITION = (
    "x = system.state(); u_ref = controller.compute(t, x); u = filter.filter(x, u_ref).u; "
    "system.step(u, dt): perf_counter_ns around each step"
)


def time_control_step(scn: Scenario, repeats: int) -> dict:
    """Per-step timings [us] of ``repeats`` runs of the scenario's path (fresh setups)."""
    from mjcbf.app.build import build

    steps = int(round(scn.duration / scn.control_dt))
    pooled, per_run = [], []
    for _ in range(repeats):
        setup = build(scn, cbf=True)
        system, ctl, flt = setup.system, setup.controller, setup.safety_filter
        assert flt is not None
        dt = scn.control_dt
        times = np.empty(steps)
        gc.collect()
        for i in range(steps):
            t0 = ns()
            x = system.state()
            u_ref, _ = ctl.compute(i * dt, x)
            u = flt.filter(x, u_ref).u
            system.step(u, dt)
            times[i] = ns() - t0
        times /= 1e3
        pooled.append(times)
        per_run.append(float(np.median(times)))
    all_us = np.concatenate(pooled)
    return {
        "definition": STEP_DEFINITION,
        "median_us": float(np.median(all_us)),
        "p90_us": float(np.percentile(all_us, 90)),
        "mean_us": float(all_us.mean()),
        "per_run_median_us": per_run,
        "steps": steps,
        "runs": repeats,
    }
