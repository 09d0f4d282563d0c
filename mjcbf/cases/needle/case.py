"""The needle case (``system.type: magnetic_needle``): a planar magnet driven by coil currents."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from mjcbf.cases.needle.barrier_type import SingularSetType
from mjcbf.cases.needle.config import (
    NeedleConfig,
    PathConfig,
    check_substeps,
    parse_needle,
    parse_path,
)
from mjcbf.exceptions import ModelError, ScenarioError
from mjcbf.scenario.barrier_types import BarrierType
from mjcbf.scenario.case import Case

if TYPE_CHECKING:
    from mjcbf.cases.needle.system import MagneticNeedle
    from mjcbf.scenario.build import Setup
    from mjcbf.scenario.model import Scenario
    from mjcbf.scenario.schema import Section
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.base import ControlAffineSystem


class NeedleCase(Case):
    """Registered as ``magnetic_needle``. Heavy modules (mujoco, the geometry) load when a
    scenario is read or built, not when the case registers."""

    name = "magnetic_needle"
    description = "a magnetic needle in a dish, moved by the currents of a coil array"
    presenter = "mjcbf.app.presenters.needle:PRESENTER"
    barrier_types = ("singular_set",)
    metric_keys = (
        "rms_position_error_mm",
        "max_position_error_mm",
        "rms_orientation_error_rad",
        "max_current_A",
        "min_obstacle_distance",
        "min_distance_barrier",
        "barrier_rows_truncated",
    )

    def own_barrier_types(self) -> list[BarrierType]:
        return [SingularSetType()]

    # --- the scenario ---------------------------------------------------------------------
    def parse_system(self, sec: Section, base: Path) -> NeedleConfig:
        return parse_needle(sec, base)

    def input_count(self, cfg: NeedleConfig) -> int:
        return len(cfg.coil_positions)

    def state_count(self, cfg: NeedleConfig) -> int:
        return 3  # x [m], y [m], theta [rad]

    def parse_mismatch(self, sec: Section, cfg: NeedleConfig) -> dict[str, float | str]:
        """``coil_moment_scale`` (the plant's coil moment per ampere over the model's) and
        ``drag_scale`` (the plant's c_t, c_r over the model's); the coil model itself is
        ``system.coil_model`` vs ``system.filter_coil_model``."""
        out: dict[str, float | str] = {}
        for key in ("coil_moment_scale", "drag_scale"):
            value = sec.number(key, None, min=0, strict_min=True)
            if value is not None and value != 1.0:
                out[key] = value
        return out

    def build_plant(self, scn: Scenario, system: ControlAffineSystem) -> ControlAffineSystem:
        from mjcbf.cases.needle.system import MagneticNeedle

        assert isinstance(system, MagneticNeedle) and scn.faults is not None
        mm = scn.faults.model_mismatch
        system.set_plant_mismatch(
            float(mm.get("coil_moment_scale", 1.0)), float(mm.get("drag_scale", 1.0))
        )
        return system

    def parse_reference(self, ctl: Section, cfg: NeedleConfig) -> PathConfig:
        return parse_path(ctl, cfg)

    def check_timing(
        self, sim: Section, sys_sec: Section, cfg: NeedleConfig, control_dt: float
    ) -> None:
        check_substeps(sim, sys_sec, cfg, control_dt)

    # --- building -------------------------------------------------------------------------
    def build_system(self, scn: Scenario) -> MagneticNeedle:
        from mjcbf.cases.needle.maps import coil_field
        from mjcbf.cases.needle.system import MagneticNeedle
        from mjcbf.scenario.models import load_model

        cfg = scn.system
        model = load_model(scn, cfg.model)
        try:
            system = MagneticNeedle(
                model,
                cfg.coils,
                cfg.needle_moment,
                cfg.c_t,
                cfg.c_r,
                physics_dt=cfg.physics_dt,
                dynamics=cfg.dynamics,
                plant_field=coil_field(cfg, cfg.coil_model),
                filter_field=coil_field(cfg, cfg.filter_coil_model),
            )
        except ModelError as exc:
            raise ScenarioError(f"{scn.file}: system.model: {exc}") from None
        system.set_state(cfg.initial_state)
        return system

    def setup_notes(self, scn: Scenario, system: ControlAffineSystem) -> list[str]:
        """With a solenoid model: its winding's moment beside the dipole's, and its map."""
        from mjcbf.cases.needle.maps import solenoid_field_map
        from mjcbf.cases.needle.solenoid import winding_moment_per_amp

        cfg = scn.system
        if "solenoid" not in (cfg.coil_model, cfg.filter_coil_model):
            return []
        fmap = solenoid_field_map(cfg)
        dipole = float(np.linalg.norm(cfg.coil_moments, axis=1).max())
        return [
            f"coils: plant {cfg.coil_model}, filter {cfg.filter_coil_model}; the solenoid's "
            f"winding has a moment of {winding_moment_per_amp(cfg.solenoid.winding):.4g} "
            f"A m^2 per A (the dipole's: {dipole:.4g}); its field map has "
            f"{fmap.grid.nodes} x {fmap.grid.nodes} nodes {fmap.grid.spacing * 1e3:.3g} mm "
            f"apart over +-{fmap.grid.half_width * 1e3:.3g} mm"
        ]

    # --- outputs --------------------------------------------------------------------------
    def extra_metrics(self, scn: Scenario, setup: Setup, rollout: Rollout) -> dict:
        """The paper's needle numbers: RMS position [mm] and orientation [rad] error, peak
        current [A], and the distance to the singular set."""
        from mjcbf.cases.needle.singular_set import SingularSetBarrier
        from mjcbf.cases.needle.system import wrap_angle

        r = rollout
        if not r.steps:
            return {}
        e = r.z_ref - r.z
        pos = np.hypot(e[:, 0], e[:, 1])
        ang = wrap_angle(e[:, 2])
        out: dict[str, Any] = {
            "rms_position_error_mm": float(1e3 * np.sqrt(np.mean(pos**2))),
            "max_position_error_mm": float(1e3 * pos.max()),
            "rms_orientation_error_rad": float(np.sqrt(np.mean(ang**2))),
            "max_current_A": float(np.abs(r.u).max()),
        }
        from mjcbf.cases.needle.maps import map_threshold

        threshold = map_threshold(scn)  # [(m/s)/A]: where the map calls a pose singular
        out["singular_threshold"] = float(threshold)
        out["steps_below_threshold"] = int((r.sigma_min < threshold).sum())
        barrier = setup.barriers[0] if setup.barriers else None
        if isinstance(barrier, SingularSetBarrier):
            out["barrier_rows_truncated"] = int(barrier.truncations)
            d = np.array([barrier.distance(x) for x in r.x])
            out["min_obstacle_distance"] = float(d.min())
            out["min_distance_barrier"] = float(0.5 * (d.min() ** 2 - barrier.delta**2))
        return out

    def run_warnings(self, scn: Scenario, setup: Setup, metrics: dict) -> list[str]:
        """The map cross-check: sigma_min below the map's threshold while every distance
        barrier stayed >= 0 means the run met singular poses the map does not hold (a wrong
        map, or a forged cache entry)."""
        from mjcbf.cases.needle.maps import map_threshold

        if setup.safety_filter is None or not setup.barriers:
            return []
        sigma, h = metrics.get("min_sigma"), metrics.get("min_barrier")
        threshold = map_threshold(scn)
        if sigma is None or h is None or not sigma < threshold or not h >= 0:
            return []
        return [
            f"{scn.file}: barrier.map: the run's sigma_min fell to {sigma:.3g} m/s per A, below "
            f"barrier.map.threshold {threshold:g}, while every distance barrier stayed >= 0 "
            f"(min {h:.3g}): the singular map misses poses the run went through (a wrong map or "
            "a tampered cache entry; delete the cache entry to rebuild it)"
        ]

    def prewarm(self, scenarios: list[Scenario], log: TextIO) -> None:
        """Runs sharing one singular map: build it once here (the workers read the cache), and
        every solenoid field map the runs need."""
        from mjcbf.cases.needle.maps import (
            field_map_key_of,
            scenario_map_key,
            scenario_singular_map,
            solenoid_field_map,
        )

        solenoid = {
            field_map_key_of(s.system): s.system
            for s in scenarios
            if "solenoid" in (s.system.coil_model, s.system.filter_coil_model)
        }
        for cfg in solenoid.values():
            solenoid_field_map(cfg)
        if scenarios and len({scenario_map_key(s) for s in scenarios}) == 1:
            t0 = time.perf_counter()
            scenario_singular_map(scenarios[0])
            print(f"singular map ready ({time.perf_counter() - t0:.1f} s)", file=log)
