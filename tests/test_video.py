"""Offscreen rendering of the arm to MP4 (EGL; Mesa's software renderer on machines without GPU)."""

from __future__ import annotations

import io
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

from mjcbf.app.render import frame_indices, render_video
from mjcbf.app.runner import simulate_scenario
from mjcbf.cases.arm.video import render_arm_video as render_rollout_video
from mjcbf.scenario import load_scenario

ARM = Path(__file__).resolve().parents[1] / "scenarios" / "two_link_singularity.yaml"
W, H, FPS, DURATION = 160, 120, 10, 1.5
SMALL = [
    "simulation.duration=2.0",
    f"video.width={W}",
    f"video.height={H}",
    f"video.fps={FPS}",
    f"video.duration={DURATION}",
]


@pytest.fixture(scope="module")
def arm_run():
    scn = load_scenario(ARM, SMALL)
    rollout, _, setup = simulate_scenario(scn, cbf=True)
    return scn, rollout, setup


def _blue(frame: np.ndarray) -> np.ndarray:
    """Pixels of the arm's links (material rgba 0.25 0.45 0.75): clearly bluer than grey."""
    f = frame.astype(int)
    return (f[..., 2] > f[..., 0] + 40) & (f[..., 2] > f[..., 1] + 15)


def test_arm_video(arm_run, tmp_path: Path) -> None:
    scn, rollout, setup = arm_run
    path = tmp_path / "arm.mp4"
    n = render_rollout_video(scn, setup.system, rollout, path, log=io.StringIO())
    assert n == round(DURATION * FPS) == 15
    assert path.is_file() and path.stat().st_size > 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.mp4"]  # no partial files left

    reader = imageio.get_reader(str(path))
    meta = reader.get_meta_data()
    frames = [np.asarray(f) for f in reader]
    reader.close()
    assert meta["fps"] == pytest.approx(FPS)
    assert len(frames) == 15
    assert all(f.shape == (H, W, 3) for f in frames)
    assert all(f.std() > 5 for f in frames)  # not blank: floor grid, arm, targets
    # The arm (blue links) is in every frame.
    assert all(_blue(f).sum() >= 30 for f in frames)
    # It moves: the first and last frames differ, and so do the arm's pixels.
    diff = np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean()
    assert diff > 0.5
    assert (_blue(frames[0]) != _blue(frames[-1])).sum() > 10


def test_frame_indices() -> None:
    idx = frame_indices(200, 0.01, 10, duration=1.5)
    np.testing.assert_array_equal(idx, np.arange(15) * 10)  # frame k shows t = k / fps
    assert len(frame_indices(200, 0.01, 30)) == 60  # whole rollout by default
    assert len(frame_indices(200, 0.01, 30, duration=100.0)) == 60  # never past the end
    assert frame_indices(200, 0.01, 7).max() <= 199


def test_failed_render_leaves_no_file(arm_run, tmp_path: Path) -> None:
    scn, rollout, setup = arm_run
    path = tmp_path / "broken.mp4"
    calls = []

    def decorate(scene, idx, data):
        calls.append(idx)
        if len(calls) == 3:
            raise RuntimeError("decoration failed on frame 3")

    with pytest.raises(RuntimeError, match="frame 3"):
        render_video(
            setup.system.model,
            rollout.qpos,
            rollout.dt,
            path,
            fps=FPS,
            width=W,
            height=H,
            decorate=decorate,
            duration=DURATION,
        )
    assert len(calls) == 3
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []  # the temporary file is gone too


def test_unknown_camera_leaves_no_file(arm_run, tmp_path: Path) -> None:
    scn, rollout, setup = arm_run
    path = tmp_path / "cam.mp4"
    with pytest.raises(ValueError, match="overview"):
        render_video(
            setup.system.model, rollout.qpos, rollout.dt, path, width=W, height=H, camera="nope"
        )
    assert list(tmp_path.iterdir()) == []
