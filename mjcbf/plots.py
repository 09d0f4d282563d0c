"""Figures from finished rollouts (matplotlib, Agg; written atomically)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjcbf.io import atomic_path  # noqa: E402
from mjcbf.rollout import Rollout  # noqa: E402


def _save(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)


def _runs(nominal: Rollout | None, filtered: Rollout | None):
    return [(name, r) for name, r in (("without CBF", nominal), ("with CBF", filtered)) if r]


def plot_joints(nominal, filtered, path: Path, joint_names=None) -> None:
    """Like the paper's Fig. 2: joint angles and velocities, without the barrier beside with it."""
    runs = _runs(nominal, filtered)
    fig, axes = plt.subplots(2, len(runs), figsize=(5.2 * len(runs), 6), sharex=True, squeeze=False)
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
    _save(fig, path)


def plot_barriers(nominal, filtered, path: Path, eps: float | None = None) -> None:
    """Barrier values and sigma_min over time for both runs."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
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
    _save(fig, path)


def plot_task_path(nominal, filtered, path: Path, targets: np.ndarray | None = None) -> None:
    """The task-space path (first two components) of both runs, with the targets."""
    fig, ax = plt.subplots(figsize=(6, 6))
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
    _save(fig, path)
