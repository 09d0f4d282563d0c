"""Figures from finished rollouts, with matplotlib's object-oriented API (no pyplot state, no
backend switch), each written atomically."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjcbf.io import atomic_path
from mjcbf.sim.rollout import Rollout

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mjcbf.app.build import Setup
    from mjcbf.scenario.model import Scenario


def new_figure(
    nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] = (8, 6), **kwargs: Any
) -> tuple[Figure, Any]:
    """A figure on the Agg canvas and its axes (``Figure.subplots`` keywords)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def save_figure(fig: Figure, path: Path, dpi: float = 120) -> None:
    """Write the figure as PNG under ``path`` once it is complete."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)


def _runs(nominal: Rollout | None, filtered: Rollout | None) -> list[tuple[str, Rollout]]:
    return [(name, r) for name, r in (("without CBF", nominal), ("with CBF", filtered)) if r]


def plot_joints(
    nominal: Rollout | None,
    filtered: Rollout | None,
    path: Path,
    joint_names: list[str] | None = None,
) -> None:
    """Like the paper's Fig. 2: joint angles and velocities, without the barrier beside with it."""
    runs = _runs(nominal, filtered)
    fig, axes = new_figure(2, len(runs), figsize=(5.2 * len(runs), 6), sharex=True, squeeze=False)
    for col, (title, r) in enumerate(runs):
        names = joint_names or [f"q{j + 1}" for j in range(r.x.shape[1])]
        for j, name in enumerate(names):
            axes[0, col].plot(r.t, r.x[:, j], label=name)
            axes[1, col].plot(r.t, r.u[:, j], label=f"{name} rate")
        axes[0, col].set_title(title)
        axes[0, col].set_ylabel("joint angle [rad]")
        axes[1, col].set_ylabel("joint velocity [rad/s]")
        axes[1, col].set_xlabel("time [s]")
        peak = np.abs(r.u).max(axis=0) if r.steps else []
        axes[1, col].text(
            0.02,
            0.95,
            "max |u| = " + ", ".join(f"{p:.3g}" for p in peak),
            transform=axes[1, col].transAxes,
            va="top",
            fontsize=8,
        )
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)


def plot_barriers(
    nominal: Rollout | None, filtered: Rollout | None, path: Path, eps: float | None = None
) -> None:
    """Barrier values and sigma_min over time for both runs."""
    fig, (a1, a2) = new_figure(2, 1, figsize=(8, 6), sharex=True)
    for (title, r), style in zip(_runs(nominal, filtered), ("--", "-"), strict=False):
        for k, label in enumerate(r.barrier_labels):
            a1.plot(r.t, r.h[:, k], style, label=f"h ({label}), {title}")
        a2.semilogy(r.t, np.maximum(r.sigma_min, 1e-12), style, label=title)
    a1.axhline(0.0, color="k", lw=0.8)
    a1.set_ylabel("barrier h")
    if eps is not None:
        a2.axhline(np.sqrt(eps), color="r", lw=0.8, ls=":", label="sqrt(eps)")
    a2.set_ylabel("sigma_min(phi)")
    a2.set_xlabel("time [s]")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def plot_task_path(
    nominal: Rollout | None,
    filtered: Rollout | None,
    path: Path,
    targets: np.ndarray | None = None,
) -> None:
    """The task-space path (first two components) of both runs, with the targets."""
    fig, ax = new_figure(figsize=(6, 6))
    for (title, r), style in zip(_runs(nominal, filtered), ("--", "-"), strict=False):
        ax.plot(r.z[:, 0], r.z[:, 1], style, label=title)
    if targets is not None:
        ax.plot(targets[:, 0], targets[:, 1], "r*", ms=12, label="targets")
    ax.set_aspect("equal")
    ax.set_xlabel("z1")
    ax.set_ylabel("z2")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def write_default_plots(
    scn: Scenario,
    setup: Setup,
    nominal: Rollout | None,
    filtered: Rollout | None,
    out_dir: Path,
) -> list[Path]:
    """joints.png, barriers.png and task_path.png (the figures any case gets by default)."""
    plot_joints(nominal, filtered, out_dir / "joints.png", setup.system.state_names())
    plot_barriers(nominal, filtered, out_dir / "barriers.png", eps=scn.barrier.eps)
    waypoints = scn.controller.waypoints
    targets = np.array([w.target for w in waypoints]) if waypoints else None
    plot_task_path(nominal, filtered, out_dir / "task_path.png", targets)
    return [out_dir / n for n in ("joints.png", "barriers.png", "task_path.png")]
