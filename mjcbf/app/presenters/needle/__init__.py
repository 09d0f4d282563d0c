"""The needle case's presentation: its figures (snapshots, the singular map in 3-D, currents and
barriers), its video (coils, the needle and the path), its ``map`` command and bench pieces."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from mjcbf.app.presenters.base import BenchSettings, Command, Presenter

if TYPE_CHECKING:
    from mjcbf.scenario.build import Setup
    from mjcbf.scenario.model import Scenario
    from mjcbf.sim.rollout import Rollout
    from mjcbf.systems.base import ControlAffineSystem


class NeedlePresenter(Presenter):
    """Presenter of ``system.type: magnetic_needle``."""

    summary_keys = (
        ("rms_position_error_mm", "RMS position error [mm]"),
        ("rms_orientation_error_rad", "RMS orientation error [rad]"),
        ("max_current_A", "max current [A]"),
    )

    bench = BenchSettings(
        quick_overrides=("simulation.duration=12.0", "video.duration=0.5"),
        rollout_repeats=3,
        filter_target_us=100.0,
        run_with_video_target_s=20.0,  # issue 25: mjcbf run with its video, a new process
        piece_labels=(
            ("closest_points", "closest-point query (part of the barrier; its neighbor list)"),
            (
                "closest_points_uncached",
                "closest-point query, a KD-tree query each time (for comparison)",
            ),
        ),
    )

    def write_plots(
        self,
        scn: Scenario,
        setup: Setup,
        nominal: Rollout | None,
        filtered: Rollout | None,
        out_dir: Path,
    ) -> list[Path]:
        from mjcbf.app.plots import plot_barriers
        from mjcbf.app.presenters.needle.figures import (
            plot_needle_signals,
            plot_singular_map,
            plot_snapshots,
        )
        from mjcbf.cases.needle.maps import map_threshold, scenario_singular_map

        shown = filtered or nominal
        assert shown is not None
        path_points = scn.controller.reference.build().sample()
        threshold = map_threshold(scn)
        beside = nominal if filtered is not None else None  # both runs where there are two
        radius = scn.system.workspace_radius
        label = "with CBF" if filtered is not None else "without CBF"
        plot_snapshots(
            shown, path_points, out_dir / "snapshots.png", radius, nominal=beside, label=label
        )
        plot_singular_map(
            scenario_singular_map(scn),
            out_dir / "trajectory_3d.png",
            shown.x,
            times=shown.t,
            nominal=None if beside is None else beside.x,
            label=label,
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
        from mjcbf.app.presenters.needle.video import render_needle_video
        from mjcbf.cases.needle.maps import map_threshold
        from mjcbf.cases.needle.system import MagneticNeedle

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
        from mjcbf.app.presenters.needle.commands import add_map_parser, cmd_map

        add_map_parser(subparsers)
        return {"map": cmd_map}


def _limit(scn: Scenario) -> float | None:
    """The largest current bound [A], if the filter has bounds."""
    upper = scn.filter.input_upper
    return None if upper is None else float(upper.max())


PRESENTER = NeedlePresenter()
