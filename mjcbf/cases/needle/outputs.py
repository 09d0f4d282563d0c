"""Figures of the magnetic-needle case study (read a finished Rollout); the video is in
mjcbf.cases.needle.video."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjcbf.app.plots import new_figure, save_figure
from mjcbf.cases.needle.system import wrap_angle
from mjcbf.sim.rollout import Rollout

if TYPE_CHECKING:
    pass

NEEDLE_HALF_LENGTH = 0.009  # [m] for drawing


def _segment(pose: np.ndarray, half: float = NEEDLE_HALF_LENGTH) -> np.ndarray:
    x, y, th = pose
    d = half * np.array([np.cos(th), np.sin(th)])
    return np.array([[x, y] - d, [x, y] + d])


def plot_snapshots(
    r: Rollout, path_points: np.ndarray, out: Path, radius: float, n: int = 6
) -> None:
    """Like the paper's Fig. 5: snapshots of the needle (dark) over its reference ghost (grey)."""
    times = np.linspace(0, r.steps - 1, n + 2).astype(int)[1:-1]
    # Show the moment of largest tilt (where the barrier acts) in place of its nearest snapshot.
    tilt = np.abs(wrap_angle(r.z[:, 2] - r.z_ref[:, 2]))
    peak = int(np.argmax(tilt))
    times[int(np.argmin(np.abs(times - peak)))] = peak
    times = np.unique(times)
    cols = 3
    rows = int(np.ceil(n / cols))
    fig, axes = new_figure(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    circle = np.linspace(0, 2 * np.pi, 200)
    for ax, idx, label in zip(axes.ravel(), times, "abcdefghij", strict=False):
        ax.plot(radius * 1e3 * np.cos(circle), radius * 1e3 * np.sin(circle), "k-", lw=0.6)
        ax.axhline(0.0, color="#c66", lw=3, alpha=0.4)  # the incision
        ax.plot(path_points[:, 0] * 1e3, path_points[:, 1] * 1e3, "b-", lw=1, alpha=0.7)
        ax.plot(r.z[: idx + 1, 0] * 1e3, r.z[: idx + 1, 1] * 1e3, "-", color="orange", lw=1)
        ghost, needle = _segment(r.z_ref[idx]) * 1e3, _segment(r.z[idx]) * 1e3
        ax.plot(ghost[:, 0], ghost[:, 1], "-", color="0.6", lw=5, alpha=0.6, label="reference")
        ax.plot(needle[:, 0], needle[:, 1], "-", color="0.15", lw=3, label="needle")
        ax.plot(needle[1, 0], needle[1, 1], "o", color="#c22", ms=4)
        err = np.degrees(wrap_angle(r.z[idx, 2] - r.z_ref[idx, 2]))
        ax.set_title(f"{label}) t = {r.t[idx]:.1f} s, tilt {err:+.0f} deg", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-radius * 1e3, radius * 1e3)
        ax.set_ylim(-radius * 1e3, radius * 1e3)
        ax.set_xlabel("x [mm]", fontsize=8)
        ax.set_ylabel("y [mm]", fontsize=8)
    axes.ravel()[0].legend(fontsize=7, loc="lower right")
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.tight_layout()
    save_figure(fig, out)


def plot_needle_signals(
    nominal: Rollout | None,
    filtered: Rollout | None,
    out: Path,
    threshold: float,
    current_limit: float | None,
) -> None:
    """Coil currents, tracking errors and sigma_min over time, both runs."""
    runs = [(n, r) for n, r in (("without CBF", nominal), ("with CBF", filtered)) if r]
    fig, axes = new_figure(4, 1, figsize=(9, 10), sharex=True)
    for (title, r), style in zip(runs, ("--", "-"), strict=False):
        e = r.z_ref - r.z
        axes[1].plot(r.t, 1e3 * np.hypot(e[:, 0], e[:, 1]), style, label=title)
        axes[2].plot(r.t, wrap_angle(e[:, 2]), style, label=title)
        axes[3].semilogy(r.t, np.maximum(r.sigma_min, 1e-12), style, label=title)
    shown = filtered or nominal
    assert shown is not None  # the caller plots only runs that exist
    for c in range(shown.u.shape[1]):
        axes[0].plot(shown.t, shown.u[:, c], label=f"coil {c}")
    if current_limit is not None:
        for s in (-1, 1):
            axes[0].axhline(s * current_limit, color="r", lw=0.8, ls=":")
    axes[0].set_ylabel(f"current [A] ({'with' if filtered else 'without'} CBF)")
    axes[1].set_ylabel("position error [mm]")
    axes[2].set_ylabel("orientation error [rad]")
    axes[3].axhline(threshold, color="r", lw=0.8, ls=":", label="map threshold")
    axes[3].set_ylabel("sigma_min [m/s per A]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    save_figure(fig, out)
