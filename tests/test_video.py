"""Offscreen rendering to MP4 (EGL; Mesa's software renderer on machines without GPU): the arm
alone and side by side with its nominal run, the needle from above; frames read back and checked
for what a viewer should see."""

from __future__ import annotations

import io
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

from mjcbf.app.presenters.arm.video import render_arm_video as render_rollout_video
from mjcbf.app.presenters.base import presenter_for
from mjcbf.app.render import frame_indices, render_video
from mjcbf.app.runner import simulate_scenario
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
    """Pixels of the arm's links (material rgba 0.96 0.62 0.22, lit to yellow-orange): red and
    green well above blue, unlike the grey floor and the cyan trail."""
    f = frame.astype(int)
    return (f[..., 0] > 150) & (f[..., 1] > 100) & (f[..., 0] > f[..., 2] + 90)


@pytest.mark.slow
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
    fast = frame_indices(200, 0.01, 10, speed=2.0)  # video.speed: 2 simulated s a second
    np.testing.assert_array_equal(fast, np.arange(10) * 20)  # frame k shows t = 2 k / fps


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


# --- what the videos show -----------------------------------------------------------------
SIDE = (320, 240)  # panel size of the checks below (text is readable from here up)


def _colour(frame: np.ndarray, rgb, tol: int = 40) -> np.ndarray:
    return np.abs(frame.astype(int) - np.asarray(rgb)).max(axis=-1) <= tol


def _run_pair(scenario: Path, overrides: list[str]):
    scn = load_scenario(scenario, overrides)
    filtered, _, setup = simulate_scenario(scn, cbf=True)
    nominal, _, _ = simulate_scenario(scn, cbf=False)
    return scn, setup, filtered, nominal


def _frames(path: Path) -> list[np.ndarray]:
    reader = imageio.get_reader(str(path))
    frames = [np.asarray(f) for f in reader]
    reader.close()
    return frames


@pytest.mark.slow
def test_arm_side_by_side(tmp_path: Path) -> None:
    """Both runs in one frame (nominal left), labelled, with time, sigma_min and h drawn."""
    from mjcbf.app.overlay import GOOD, WARN

    w, h = SIDE
    small = ["simulation.duration=6.0", f"video.width={w}", f"video.height={h}", "video.fps=5"]
    scn, setup, filtered, nominal = _run_pair(ARM, small)
    path = tmp_path / "both.mp4"
    n = presenter_for(scn.case).render_video(
        scn, setup, filtered, path, io.StringIO(), nominal=nominal
    )
    frames = _frames(path)
    assert n == len(frames) == 30 and all(f.shape == (h, 2 * w, 3) for f in frames)
    # t = 5 s: the nominal arm is stretched straight, the filtered one keeps its elbow bent
    left, right = frames[25][:, :w], frames[25][:, w:]
    assert _blue(left).sum() > 100 and _blue(right).sum() > 100
    assert (_blue(left) != _blue(right)).sum() > 100
    # the labels, in their runs' colours, in the top-left boxes; the text around them
    top = slice(0, h // 3)
    assert _colour(left[top, : w // 2], WARN, 60).sum() > 20
    assert _colour(right[top, : w // 2], GOOD, 60).sum() > 20
    assert not _colour(left[top, : w // 2], GOOD, 30).sum() > 20  # nominal is at sigma < eps
    bright = (frames[25][top].min(axis=-1) > 200).sum()
    assert bright > 150  # white text: time, waypoint


@pytest.mark.slow
def test_needle_video_from_above(tmp_path: Path) -> None:
    """The dish fills the frame; the needle is large and dark on it; the four coils are at the
    frame's edges, their colours follow their currents."""
    needle = ARM.parent / "needle_suture.yaml"
    w, h = SIDE
    small = [
        "simulation.duration=3.0",
        f"video.width={w}",
        f"video.height={h}",
        "video.fps=5",
        "video.layout=single",
    ]
    scn, setup, filtered, _ = _run_pair(needle, small)
    path = tmp_path / "needle.mp4"
    presenter_for(scn.case).render_video(scn, setup, filtered, path, io.StringIO())
    frames = _frames(path)
    assert all(f.shape == (h, w, 3) for f in frames)
    f = frames[5]
    dish = (f.min(axis=-1) > 235).mean()
    # the white dish fills the frame's height (its disk: ~50 % of the area, less the shaded
    # singular band and the 24-sided outline of the fast preset)
    assert dish > 0.33
    dark = f.max(axis=-1) < 90  # the needle (dark steel) and the text boxes
    assert dark[h // 6 : -h // 6, w // 6 : -w // 6].mean() > 0.004  # the needle, mid-frame
    # coil indicators: a square at each edge's middle (about 1.3 % of the frame each), filled
    # with its current's colour: white at 0 A (the start), red once coil 0 drives
    size = max(8, int(26 * h / 480))
    inner = slice(h // 2 - size + 3, h // 2 + size - 3), slice(w - 2 * size + 3, w - 4)
    start, driving = frames[0][inner], frames[-1][inner]
    assert filtered.u[0, 0] == 0.0 and filtered.u[-1, 0] > 0.05
    white = np.median(start.reshape(-1, 3), axis=0)
    red = np.median(driving.reshape(-1, 3), axis=0)
    assert white.min() > 220, white  # 0 A: the colour map's middle
    assert red[0] > red[2] + 40, red  # + current: red


@pytest.mark.slow
def test_mjcbf_run_writes_both_runs_side_by_side(tmp_path: Path) -> None:
    from mjcbf.app.runner import run_scenario

    w, h = SIDE
    small = ["simulation.duration=1.0", f"video.width={w}", f"video.height={h}", "video.fps=5"]
    for layout, width in (("side_by_side", 2 * w), ("single", w)):
        scn = load_scenario(ARM, [*small, f"video.layout={layout}"])
        video = tmp_path / f"{layout}.mp4"
        out = run_scenario(scn, tmp_path / "runs", video=video, log=io.StringIO())
        assert out.metrics["video"]["layout"] == layout
        assert all(f.shape == (h, width, 3) for f in _frames(video))


@pytest.mark.slow
def test_run_flag_video_layout_single_writes_the_filtered_run_alone(tmp_path: Path) -> None:
    import contextlib
    import json

    from mjcbf.app.cli import main

    w, h = SIDE
    argv = ["run", str(ARM), "--out", str(tmp_path), "--video-layout", "single"]
    for kv in ("simulation.duration=1.0", f"video.width={w}", f"video.height={h}", "video.fps=5"):
        argv += ["--set", kv]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(argv) == 0
    metrics = json.loads((tmp_path / "two_link_singularity" / "metrics.json").read_text())
    assert metrics["video"]["layout"] == "single"
    frames = _frames(tmp_path / "two_link_singularity.mp4")
    assert frames and all(f.shape == (h, w, 3) for f in frames)
