"""The filter step of ``mjcbf bench`` broken into its pieces, each timed alone on the states of
a real rollout."""

from __future__ import annotations

import contextlib
import gc
import math
from typing import TYPE_CHECKING

import numpy as np

from mjcbf.app.bench.timing import ns, stats
from mjcbf.app.presenters.base import presenter_for

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario
    from mjcbf.sim.rollout import Rollout

#: the pieces every scenario has, and their labels (cases add theirs: BenchSettings)
GENERIC_PIECES = {
    "phi_jacobian": "phi / Jacobian (uncached state)",
    "barrier": "barrier evaluation (configured barrier)",
    "generic_eigenvalue_barrier": "generic EigenvalueBarrier (eigh + dphi), for comparison",
    "qp_assembly": "QP assembly (build_problem, barrier values given)",
    "nominal_controller": "nominal controller (pinv)",
    "physics_step": "physics step (system.step)",
}


def piece_labels() -> dict[str, str]:
    """Every piece's label: the generic ones, then each registered case's own."""
    from mjcbf.scenario import registry

    labels = dict(list(GENERIC_PIECES.items())[:2])
    for case in registry.cases():
        labels.update(dict(presenter_for(case).bench.piece_labels))
    labels.update(dict(list(GENERIC_PIECES.items())[2:]))
    labels.update(
        {
            "filter_call_replay": "whole filter call, tight replay",
            "filter_call_replay_solving": "  steps that call the solver",
            "filter_call_replay_inactive": "  steps where v is already safe",
        }
    )
    return labels


def time_pieces(scn: Scenario, rollout: Rollout, passes: int, max_states: int | None) -> dict:
    """Each piece of the filter step, timed alone on the rollout's states [us].

    phi is timed at a state not yet cached (the system caches per state); the other pieces
    run with phi cached, as in the control loop where the nominal controller asks first.
    """
    from mjcbf.barriers.eigenvalue import EigenvalueBarrier
    from mjcbf.exceptions import NoSolutionFound
    from mjcbf.scenario.build import build

    n = rollout.steps
    stride = 1 if not max_states or n <= max_states else int(math.ceil(n / max_states))
    idx = np.arange(0, n, stride)
    X, V, U, T = rollout.x[idx], rollout.u_ref[idx], rollout.u[idx], rollout.t[idx]
    setup = build(scn, cbf=True)
    system, flt, ctl = setup.system, setup.safety_filter, setup.controller
    assert flt is not None
    dummy = X[0] + 0.123  # a state that is never asked: it evicts the per-state caches
    generic = None
    if not any(isinstance(b, EigenvalueBarrier) for b in flt.barriers):
        with contextlib.suppress(NotImplementedError):
            system.compute_phi_derivatives(X[0])
            generic = EigenvalueBarrier(system, eps=scn.barrier.eps or 0.05)

    t: dict[str, list[int]] = {k: [] for k in piece_labels()}
    gc.collect()
    for _ in range(passes):
        for x, v, u, tt in zip(X, V, U, T, strict=True):
            system.compute_phi(dummy)
            t0 = ns()
            system.compute_phi(x)
            t["phi_jacobian"].append(ns() - t0)
            for name, piece in presenter_for(scn.case).bench_pieces(setup, x).items():
                t0 = ns()
                piece()
                t[name].append(ns() - t0)
            t0 = ns()
            values = flt.evaluate_barriers(x)
            t["barrier"].append(ns() - t0)
            if generic is not None:
                t0 = ns()
                generic.evaluate(system, x)
                t["generic_eigenvalue_barrier"].append(ns() - t0)
            t0 = ns()
            flt.build_problem(x, v, values)
            t["qp_assembly"].append(ns() - t0)
            t0 = ns()
            ctl.compute(float(tt), x)
            t["nominal_controller"].append(ns() - t0)
            system.set_state(x)
            t0 = ns()
            system.step(u, scn.control_dt)
            t["physics_step"].append(ns() - t0)

    # The whole filter call in a tight loop on the same states (phi cached, as in the loop);
    # a fresh filter per pass so its solver sees the rollout's warm-start sequence.
    calls, solving = [], []
    for _ in range(passes):
        setup = build(scn, cbf=True)
        system, flt = setup.system, setup.safety_filter
        assert flt is not None
        gc.collect()
        for x, v in zip(X, V, strict=True):
            system.compute_phi(x)
            t0 = ns()
            try:
                res = flt.filter(x, v)
            except NoSolutionFound:
                continue
            calls.append(ns() - t0)
            solving.append(res.solver_called)
    calls_a, solving_a = np.array(calls), np.array(solving, dtype=bool)
    pieces = {k: (stats(v) if v else None) for k, v in t.items() if not k.startswith("filter")}
    for k in ("phi_jacobian", "barrier", "qp_assembly", "nominal_controller", "physics_step"):
        pieces[k] = stats(t[k])
    pieces["filter_call_replay"] = stats(calls_a)
    pieces["filter_call_replay_solving"] = stats(calls_a[solving_a])
    pieces["filter_call_replay_inactive"] = stats(calls_a[~solving_a])
    return {"states": int(len(idx)), "stride": stride, "passes": passes, "pieces": pieces}
