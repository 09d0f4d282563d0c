"""Barrier types: what a scenario's ``barrier.type`` names.

A barrier type reads its keys of the scenario's ``barrier`` section, refuses settings no state
can satisfy, and builds the :class:`~mjcbf.barriers.Barrier` objects of a run. Cases list the
types they accept (``Case.barrier_types``); a package adds its own with
:func:`mjcbf.register_barrier_type` or the entry-point group ``mjcbf.barriers``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TextIO

import numpy as np

from mjcbf.barriers.base import Barrier
from mjcbf.barriers.class_k import CLASS_K_TYPES
from mjcbf.barriers.eigenvalue import EigenvalueBarrier
from mjcbf.exceptions import ScenarioError
from mjcbf.scenario.model import BarrierConfig
from mjcbf.singularity import compute_gram
from mjcbf.systems.base import ControlAffineSystem

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario
    from mjcbf.scenario.schema import Section


class BarrierType:
    """One value of ``barrier.type``: its scenario keys, its checks and its barriers."""

    #: the value of ``barrier.type``
    name: str = ""
    #: cases (``system.type`` values) that accept this type besides those that list it
    cases: tuple[str, ...] = ()

    def parse(self, sec: Section) -> BarrierConfig:
        """The type's keys of the ``barrier`` section (``type`` is already read)."""
        raise NotImplementedError

    def check(self, scn: Scenario, system: ControlAffineSystem) -> None:
        """Refuse settings no state of ``system`` can satisfy (raise ScenarioError)."""

    def build(
        self, scn: Scenario, system: ControlAffineSystem, log: TextIO | None = None
    ) -> list[Barrier]:
        """The barriers of one run (fresh objects: runs never share state)."""
        raise NotImplementedError

    def initial_state_warning(
        self, scn: Scenario, system: ControlAffineSystem, sigma0: float
    ) -> str | None:
        """A warning about the initial state that replaces the generic ones, or None."""
        return None


class EigenvalueType(BarrierType):
    """``eigenvalue``: h_i = lambda_i(M) - eps on every eigenvalue of M, on any system that
    gives d phi/dx (:class:`~mjcbf.barriers.EigenvalueBarrier`)."""

    name = "eigenvalue"

    def parse(self, sec: Section) -> BarrierConfig:
        return BarrierConfig(
            type=self.name,
            eps=sec.number("eps", min=0, strict_min=True),
            class_k=sec.choice("class_k", tuple(CLASS_K_TYPES), "linear"),
            gamma=sec.number("gamma", 1.0, min=0, strict_min=True, unit="1/s"),
        )

    def check(self, scn: Scenario, system: ControlAffineSystem) -> None:
        rng = np.random.default_rng(0)
        samples = rng.uniform(-np.pi, np.pi, (2000, system.n_state))
        best = max(
            float(np.linalg.eigvalsh(compute_gram(system.compute_phi(q)))[0]) for q in samples
        )
        refuse_unsatisfiable_eps(scn, best, "the largest over 2000 sampled states")

    def build(
        self, scn: Scenario, system: ControlAffineSystem, log: TextIO | None = None
    ) -> list[Barrier]:
        return [EigenvalueBarrier(system, eps=scn.barrier.eps)]


def refuse_unsatisfiable_eps(scn: Scenario, best: float, how: str) -> None:
    """Refuse an eps no state can meet (lambda_1 >= eps nowhere): the run could only fail."""
    eps = scn.barrier.eps
    if eps is not None and eps >= best:
        raise ScenarioError(
            f"{scn.file}: barrier.eps: {eps:g} can never be satisfied: lambda_1 of this "
            f"model is at most {best:.4g} ({how}); choose eps below it"
        )
