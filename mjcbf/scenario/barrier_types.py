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
from mjcbf.barriers.state_limits import StateLimitBarrier
from mjcbf.exceptions import ScenarioError
from mjcbf.scenario.model import BarrierConfig, EigenvalueBarrierConfig
from mjcbf.systems.base import ControlAffineSystem
from mjcbf.systems.singularity import compute_gram

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario
    from mjcbf.scenario.schema import Section


#: default margin of the joint-limit rows [rad or m]: h = q - (lo + margin), (hi - margin) - q
JOINT_LIMIT_MARGIN = 0.05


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

    def singular_threshold(self, scn: Scenario) -> tuple[float, str] | None:
        """The singular value of phi under which a state counts as near singular, and the
        scenario key it comes from ('sqrt(barrier.eps)'): the rank ``mjcbf inspect`` reports.
        None: numpy's numerical rank (sigma_max * max(d, m) * machine eps)."""
        return None


class EigenvalueType(BarrierType):
    """``eigenvalue``: h_i = lambda_i(M) - eps on every eigenvalue of M, on any system that
    gives d phi/dx (:class:`~mjcbf.barriers.EigenvalueBarrier`); plus, where the system's
    state has limits (an arm's joint ranges), their rows (``joint_limits``, default on)."""

    name = "eigenvalue"

    def parse(self, sec: Section) -> EigenvalueBarrierConfig:
        return EigenvalueBarrierConfig(
            type=self.name,
            eps=sec.number("eps", min=0, strict_min=True),
            class_k=sec.choice("class_k", tuple(CLASS_K_TYPES), "linear"),
            gamma=sec.number("gamma", 1.0, min=0, strict_min=True, unit="1/s"),
            joint_limits=sec.boolean("joint_limits", None) if sec.has("joint_limits") else None,
            joint_limit_margin=sec.number(
                "joint_limit_margin", JOINT_LIMIT_MARGIN, min=0, unit="rad or m"
            ),
            sample_margin=sample_margin(sec),
        )

    def limit_barriers(self, scn: Scenario, system: ControlAffineSystem) -> list[Barrier]:
        """The state-limit rows: on unless ``barrier.joint_limits: false``, where the system
        has limits."""
        cfg = scn.barrier
        if not isinstance(cfg, EigenvalueBarrierConfig) or cfg.joint_limits is False:
            return []
        try:
            limits = StateLimitBarrier.for_system(system, cfg.joint_limit_margin)
        except ValueError as exc:  # a range narrower than twice the margin
            raise ScenarioError(f"{scn.file}: barrier.joint_limit_margin: {exc}") from None
        return [limits] if limits is not None and limits.n_rows else []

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
        eps = scn.barrier.eps
        assert eps is not None  # required by this type's parse
        barrier = EigenvalueBarrier(system, eps=eps)
        barrier.sample_margin = numeric_margin(scn.barrier.sample_margin)
        return [barrier, *self.limit_barriers(scn, system)]

    def singular_threshold(self, scn: Scenario) -> tuple[float, str] | None:
        """lambda_i >= eps is sigma_i >= sqrt(eps): the barrier's own boundary."""
        eps = scn.barrier.eps
        return None if eps is None else (float(np.sqrt(eps)), "sqrt(barrier.eps)")


def sample_margin(sec: Section) -> float | str | None:
    """``barrier.sample_margin``: ``auto`` (default): the filter's sampled-data term learns
    the margin between samples online (mjcbf.filter.sampled_data); or a margin >= 0 in the
    barrier's units that the rows keep at the control samples instead (0: the
    continuous-time rows alone, h >= 0 at the samples only)."""
    if sec.raw("sample_margin", "auto") == "auto":
        return "auto"
    return sec.number("sample_margin", min=0)


def numeric_margin(value: float | str | None) -> float | None:
    """A barrier's own ``sample_margin`` from the scenario's: None where it is ``auto``
    (the filter's term) or unset."""
    return None if value is None or value == "auto" else float(value)


def refuse_unsatisfiable_eps(scn: Scenario, best: float, how: str) -> None:
    """Refuse an eps no state can meet (lambda_1 >= eps nowhere): the run could only fail."""
    eps = scn.barrier.eps
    if eps is not None and eps >= best:
        raise ScenarioError(
            f"{scn.file}: barrier.eps: {eps:g} can never be satisfied: lambda_1 of this "
            f"model is at most {best:.4g} ({how}); choose eps below it"
        )
