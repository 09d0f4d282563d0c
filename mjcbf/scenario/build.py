"""Scenario -> plain objects: system, nominal controller, barriers, safety filter.

Everything specific to a system comes from the scenario's case and barrier type
(``Scenario.case``, ``Scenario.barrier_type``); nothing here names one.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np

from mjcbf.barriers.base import Barrier
from mjcbf.barriers.class_k import make_class_k
from mjcbf.control.controllers import TaskSpaceController
from mjcbf.exceptions import ModelError, QpError, ScenarioError
from mjcbf.filter.safety_filter import SafetyFilter
from mjcbf.scenario.budgets import check_run_memory
from mjcbf.scenario.model import Scenario
from mjcbf.scenario.roundoff import stated
from mjcbf.systems.base import ControlAffineSystem


@dataclass
class Setup:
    """Everything one run needs, freshly built (runs never share state)."""

    scenario: Scenario
    system: ControlAffineSystem
    controller: TaskSpaceController
    barriers: list[Barrier]
    safety_filter: SafetyFilter | None
    warnings: list[str]
    #: what the case chose where the scenario left a default (e.g. the joints)
    notes: list[str] = field(default_factory=list)
    #: the system that moves, where ``faults.model_mismatch`` makes it differ from ``system``
    #: (the filter's and the controller's model); None: ``system`` itself
    plant: ControlAffineSystem | None = None


def build(scn: Scenario, cbf: bool = True, log: TextIO | None = None, check: bool = True) -> Setup:
    """Fresh objects for one run of ``scn``; ``cbf=False`` builds no filter (the barriers are
    still built, to be monitored). ``log`` receives progress (default stderr). ``check=False``
    skips the barrier type's check of the scenario (e.g. eps against 2000 sampled states),
    for a caller that runs many variants of one scenario already checked."""
    system = scn.case.build_system(scn)
    x0 = system.state()
    if check:
        scn.barrier_type.check(scn, system)
    barriers = scn.barrier_type.build(scn, system, log=log or sys.stderr)
    check_run_memory(scn, system, sum(b.n_rows for b in barriers), cbf)  # before any step
    flt = None
    if cbf:  # the case's own (e.g. an arm's torque-level filter), else the CBF-QP
        flt = scn.case.build_filter(scn, system, barriers) or build_filter(scn, system, barriers)
    warnings = setup_warnings(scn, system, barriers)
    system.set_state(x0)  # the checks must leave no trace
    notes = scn.case.setup_notes(scn, system)
    plant = None
    if scn.faults is not None and scn.faults.model_mismatch:
        plant = scn.case.build_plant(scn, system)
    controller = build_controller(scn, system)
    return Setup(scn, system, controller, barriers, flt, warnings, notes, plant)


def build_filter(
    scn: Scenario, system: ControlAffineSystem, barriers: list[Barrier]
) -> SafetyFilter:
    f = scn.filter
    gamma_reg = None if f.gamma_reg is None else np.diag(f.gamma_reg)  # d < m: a default
    try:
        return SafetyFilter(
            system,
            barriers,
            class_k=make_class_k(scn.barrier.class_k, scn.barrier.gamma),
            weight=None if f.weight is None else np.diag(f.weight),
            gamma_reg=gamma_reg,
            input_lower=f.input_lower,
            input_upper=f.input_upper,
            solver=f.solver,
            slack_penalty=f.slack_penalty,
            regularization=f.regularization,
            single_row_closed_form=f.single_row_closed_form,
            active_set_guess=f.active_set_guess,
            velocity_limit=f.velocity_limit,
            # barrier.sample_margin: auto: the margin between samples learned online
            control_dt=scn.control_dt if scn.barrier.sample_margin == "auto" else None,
        )
    except QpError as exc:
        raise ScenarioError(f"{scn.file}: filter.solver: {exc}") from None
    except ModelError as exc:  # e.g. input_lower above -velocity_limit's upper side
        raise ScenarioError(f"{scn.file}: filter: {exc}") from None


def build_controller(scn: Scenario, system: ControlAffineSystem) -> TaskSpaceController:
    """The case's nominal controller, else the task-space pseudo-inverse one."""
    own = scn.case.build_controller(scn, system)
    if own is not None:
        return own
    return TaskSpaceController(system, scn.controller.reference.build(), scn.controller.kp)


def setup_warnings(
    scn: Scenario, system: ControlAffineSystem, barriers: list[Barrier]
) -> list[str]:
    """Warnings about a scenario that runs but may not do what the user expects: the initial
    state (in the barrier type's terms, else singular or outside the safe set), then the
    case's own."""
    warnings = []
    x0 = system.state()
    h0 = np.concatenate([b.evaluate(system, x0).h for b in barriers]) if barriers else np.zeros(0)
    sigma0 = float(np.linalg.svd(system.compute_phi(x0), compute_uv=False)[-1])
    start = scn.barrier_type.initial_state_warning(scn, system, sigma0)
    if start is not None:
        warnings.append(start)
    elif sigma0 < 1e-9:
        # Only a violated row with no input gradient (the eigenvalue barriers at their
        # singularity) makes the QP infeasible; a distance barrier still has one.
        stuck = False
        for b in barriers:
            bv = b.evaluate(system, x0)
            lgh = np.linalg.norm(bv.grad @ system.input_matrix(x0), axis=1)
            stuck |= bool(np.any((bv.h < 0) & (lgh < 1e-12)))
        then = (
            "no input can move the barrier there at first order; without filter.slack_penalty "
            "the filtered run stops at the first QP"
            if stuck
            else "the filter drives it out (metrics: recovered_at_s)"
        )
        warnings.append(
            f"{scn.file}: system.initial_state: the initial state is singular "
            f"({stated('sigma_min', sigma0)}): {then}"
        )
    elif len(h0) and np.min(h0) < 0:
        warnings.append(
            f"{scn.file}: system.initial_state: the initial state is outside the safe set "
            f"({stated('min h', np.min(h0), '.3g')}); the filter drives it back "
            "(metrics: recovered_at_s)"
        )
    return warnings + scn.case.setup_warnings(scn, system, barriers)
