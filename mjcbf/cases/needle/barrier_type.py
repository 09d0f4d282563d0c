"""``barrier.type: singular_set``: distance barriers to the meshed numerical singular set."""

from __future__ import annotations

from typing import TYPE_CHECKING, TextIO

from mjcbf.barriers.base import Barrier
from mjcbf.barriers.class_k import CLASS_K_TYPES
from mjcbf.cases.needle.config import SingularSetConfig, parse_singular_set, singular_set_config
from mjcbf.scenario.barrier_types import BarrierType, numeric_margin
from mjcbf.scenario.roundoff import stated
from mjcbf.systems.base import ControlAffineSystem

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario
    from mjcbf.scenario.schema import Section


class SingularSetType(BarrierType):
    name = "singular_set"

    def parse(self, sec: Section) -> SingularSetConfig:
        return parse_singular_set(sec, self.name, tuple(CLASS_K_TYPES))

    def build(
        self, scn: Scenario, system: ControlAffineSystem, log: TextIO | None = None
    ) -> list[Barrier]:
        from mjcbf.cases.needle.maps import scenario_obstacles
        from mjcbf.cases.needle.singular_set import SingularSetBarrier

        cfg = singular_set_config(scn)
        _, geometry = scenario_obstacles(scn, log=log)
        barrier = SingularSetBarrier(geometry, cfg.delta, cfg.activation_distance, cfg.max_rows)
        barrier.sample_margin = numeric_margin(cfg.sample_margin)
        return [barrier]

    def singular_threshold(self, scn: Scenario) -> tuple[float, str] | None:
        """The map's: a pose with sigma_min below it belongs to the singular set."""
        from mjcbf.cases.needle.maps import map_threshold

        return map_threshold(scn), "barrier.map.threshold"

    def initial_state_warning(
        self, scn: Scenario, system: ControlAffineSystem, sigma0: float
    ) -> str | None:
        from mjcbf.cases.needle.maps import map_threshold

        threshold = map_threshold(scn)
        if sigma0 >= threshold:
            return None
        # The distance barrier measures the distance to the set's surface, unsigned: from
        # inside, its gradient points deeper in, so the filter cannot drive the needle out.
        return (
            f"{scn.file}: system.initial_state: the initial state lies in the singular set "
            f"({stated('sigma_min', sigma0)} < barrier.map.threshold {threshold:g} (m/s)/A): the "
            "distance barrier keeps the needle off the set's surface but cannot drive it out "
            "from inside; start outside the set (metrics: min_sigma)"
        )
