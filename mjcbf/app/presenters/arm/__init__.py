"""The arm case's presentation: its video (the task path, the targets, sigma_min) and the peers
``mjcbf bench`` times it against."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from mjcbf.app.presenters.base import BenchSettings, Presenter

if TYPE_CHECKING:
    from mjcbf.scenario.build import Setup
    from mjcbf.scenario.model import Scenario
    from mjcbf.sim.rollout import Rollout


class ArmPresenter(Presenter):
    """Presenter of ``system.type: mujoco_arm``."""

    bench = BenchSettings(
        quick_overrides=("simulation.duration=2.0", "video.duration=0.5"),
        rollout_repeats=5,
        render_benchmark=True,
        run_with_video_target_s=20.0,  # issue 25: mjcbf run with its video, a new process
        scenario_targets=(
            (
                "two_link_singularity",
                (
                    ("filter_us", 30.0),
                    ("run_with_video_s", 10.0),
                    ("loop_over_filter", 2.0),
                    ("real_time_factor", 300.0),
                ),
            ),
        ),
    )

    def bench_peers(self, scn: Scenario) -> list | dict:
        from mjcbf.app.presenters.arm.peers import bench_peers

        return bench_peers(scn)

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
        from mjcbf.app.presenters.arm.video import render_arm_video
        from mjcbf.systems.mujoco_arm import MujocoArm

        system = setup.system
        assert isinstance(system, MujocoArm)
        return render_arm_video(
            scn,
            system,
            rollout,
            path,
            log=log,
            render_times_ns=render_times_ns,
            nominal=nominal,
            filtered=setup.safety_filter is not None,
        )


PRESENTER = ArmPresenter()
