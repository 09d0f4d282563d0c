"""The needle case (``system.type: magnetic_needle``): a planar magnet driven by coil currents."""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from mjcbf.barriers.types import BarrierType
from mjcbf.case import BenchSettings, Case, Command
from mjcbf.cases.needle.barrier_type import SingularSetType
from mjcbf.cases.needle.config import (
    NeedleConfig,
    PathConfig,
    check_substeps,
    parse_needle,
    parse_path,
)
from mjcbf.exceptions import ModelError, ScenarioError

if TYPE_CHECKING:
    from mjcbf.app.build import Setup
    from mjcbf.cases.needle.system import MagneticNeedle
    from mjcbf.scenario.model import Scenario
    from mjcbf.scenario.schema import Section
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.base import ControlAffineSystem


class NeedleCase(Case):
    """Registered as ``magnetic_needle``. Heavy modules (mujoco, the geometry) load when a
    scenario is read or built, not when the case registers."""

    name = "magnetic_needle"
    description = "a magnetic needle in a dish, moved by the currents of a coil array"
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
    summary_keys = (
        ("rms_position_error_mm", "RMS position error [mm]"),
        ("rms_orientation_error_rad", "RMS orientation error [rad]"),
        ("max_current_A", "max current [A]"),
    )
    bench = BenchSettings(
        quick_overrides=("simulation.duration=12.0", "video.duration=0.5"),
        rollout_repeats=3,
        filter_target_us=100.0,
        piece_labels=(
            ("closest_points", "closest-point query (part of the barrier; its neighbor list)"),
            (
                "closest_points_uncached",
                "closest-point query, a KD-tree query each time (for comparison)",
            ),
        ),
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
        from mjcbf.models import load_model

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
        barrier = setup.barriers[0] if setup.barriers else None
        if isinstance(barrier, SingularSetBarrier):
            out["barrier_rows_truncated"] = int(barrier.truncations)
            d = np.array([barrier.distance(x) for x in r.x])
            out["min_obstacle_distance"] = float(d.min())
            out["min_distance_barrier"] = float(0.5 * (d.min() ** 2 - barrier.delta**2))
        return out

    def write_plots(
        self,
        scn: Scenario,
        setup: Setup,
        nominal: Rollout | None,
        filtered: Rollout | None,
        out_dir: Path,
    ) -> list[Path]:
        from mjcbf.app.plots import plot_barriers
        from mjcbf.cases.needle.figures import plot_needle_signals, plot_snapshots
        from mjcbf.cases.needle.maps import map_threshold, scenario_singular_map
        from mjcbf.cases.needle.singular_map import plot_singular_map

        shown = filtered or nominal
        assert shown is not None
        path_points = scn.controller.reference.build().sample()
        threshold = map_threshold(scn)
        plot_snapshots(shown, path_points, out_dir / "snapshots.png", scn.system.workspace_radius)
        plot_singular_map(
            scenario_singular_map(scn), out_dir / "trajectory_3d.png", shown.x, times=shown.t
        )
        plot_needle_signals(nominal, filtered, out_dir / "signals.png", threshold, _limit(scn))
        plot_barriers(
            nominal,
            filtered,
            out_dir / "barriers.png",
            barriers=setup.barriers,
            units=setup.system.units(),
            threshold=("map threshold", threshold),
        )
        names = ("snapshots.png", "trajectory_3d.png", "signals.png", "barriers.png")
        return [out_dir / n for n in names]

    def render_video(
        self,
        scn: Scenario,
        setup: Setup,
        rollout: Rollout,
        path: Path,
        log: TextIO,
        render_times_ns: list[int] | None = None,
        nominal: Rollout | None = None,
    ) -> int:
        from mjcbf.cases.needle.maps import map_threshold
        from mjcbf.cases.needle.system import MagneticNeedle
        from mjcbf.cases.needle.video import render_needle_video

        points = scn.controller.reference.points
        system = setup.system
        assert isinstance(system, MagneticNeedle)
        return render_needle_video(
            scn,
            system,
            rollout,
            path,
            points,
            map_threshold(scn),
            log,
            render_times_ns,
            nominal=nominal,
            filtered=setup.safety_filter is not None,
        )

    def inspect_details(self, system: ControlAffineSystem, state: np.ndarray) -> dict:
        """The rig's parameters and maps at a state (public keys of 'inspect --json')."""
        from mjcbf.cases.needle.system import MagneticNeedle

        assert isinstance(system, MagneticNeedle)
        coils = system.coils
        return {
            "coils": [
                {
                    "position": coils.positions[c].tolist(),
                    "moment_per_amp": coils.moments_per_amp[c].tolist(),
                }
                for c in range(coils.count)
            ],
            "needle_moment": system.needle_moment,
            "drag": {"translational": system.c_t, "rotational": system.c_r},
            "actuation_matrix": system.actuation_matrix(state).tolist(),
            "velocity_map": system.input_matrix(state).tolist(),
            "coil_model": system.plant_field.name,
            "filter_coil_model": system.filter_field.name,
            "plant_actuation_matrix": system.plant_actuation_matrix(state).tolist(),
        }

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

    def bench_pieces(self, setup: Setup, x: np.ndarray) -> dict[str, Callable[[], object]]:
        """The barrier's closest-point query (its neighbor list, refreshed as the rollout
        moves) and the plain ObstacleSet query (a KD-tree query every time), for comparison."""
        from mjcbf.cases.needle.singular_set import SingularSetBarrier

        pieces: dict[str, Callable[[], object]] = {}
        for b in setup.barriers:
            if isinstance(b, SingularSetBarrier):
                s = b.geometry.to_unit(x)
                pieces["closest_points"] = partial(b.neighbors.closest_points, s)
                pieces["closest_points_uncached"] = partial(
                    b.geometry.obstacles.closest_points, s, b.activation_distance
                )
        return pieces

    def add_commands(self, subparsers: Any) -> dict[str, Command]:
        from mjcbf.cases.needle.commands import add_map_parser, cmd_map

        add_map_parser(subparsers)
        return {"map": cmd_map}


def _limit(scn: Scenario) -> float | None:
    """The largest current bound [A], if the filter has bounds."""
    upper = scn.filter.input_upper
    return None if upper is None else float(upper.max())
