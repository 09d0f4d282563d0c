"""Figures from finished rollouts, with matplotlib's object-oriented API (no pyplot state, no
backend switch), each written atomically.

Every ``*_figure`` function returns the Figure (the tests read its labels and legends); the
``plot_*`` functions write it. What every mjcbf figure keeps to: a unit in brackets on every
axis (as the system declares them, ``ControlAffineSystem.units``); the run without the barrier
dashed red and the run with it solid blue, in every panel; legends that list drawn lines only;
constrained layout and a tight bounding box, so no label is clipped.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjcbf.barriers.base import Barrier, BarrierDisplay
from mjcbf.sim.rollout import Rollout
from mjcbf.storage.io import atomic_path
from mjcbf.systems.units import SignalUnits, joined

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from mjcbf.scenario.build import Setup
    from mjcbf.scenario.model import Scenario

#: font size [pt] of the names written beside lines
NAME_SIZE = 7
#: line style of each run, the same in every figure
RUN_STYLES: dict[str, dict[str, Any]] = {
    "without CBF": {"color": "tab:red", "ls": "--", "lw": 1.3},
    "with CBF": {"color": "tab:blue", "ls": "-", "lw": 1.6},
}


def new_figure(
    nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] = (8, 6), **kwargs: Any
) -> tuple[Figure, Any]:
    """A figure (constrained layout) on the Agg canvas and its axes (``Figure.subplots``
    keywords)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def save_figure(fig: Figure, path: Path, dpi: float = 120) -> None:
    """Write the figure as PNG under ``path`` once it is complete. Constrained layout already
    fits every label inside the figure; a figure with 3-D axes (whose projected panes leave
    wide margins) is cropped to its content as well (a second layout pass: 20-25 % of a
    figure's time, measured, so not for the others)."""
    crop = any(getattr(ax, "name", "") == "3d" for ax in fig.axes)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight" if crop else None)


def axis_label(name: str, unit: str | None) -> str:
    """'name [unit]', or the name alone where the unit is not known."""
    return f"{name} [{unit}]" if unit else name


def add_legend(ax: Axes, **kwargs: Any) -> None:
    """A legend of the axes' labelled artists, if there are any."""
    if ax.get_legend_handles_labels()[1]:
        ax.legend(**{"fontsize": 8, **kwargs})


def runs_of(nominal: Rollout | None, filtered: Rollout | None) -> list[tuple[str, Rollout]]:
    """(title, rollout) of the runs that exist: without the barrier first."""
    return [(name, r) for name, r in (("without CBF", nominal), ("with CBF", filtered)) if r]


# --- joints.png -----------------------------------------------------------------------------
def joints_figure(
    nominal: Rollout | None,
    filtered: Rollout | None,
    joint_names: list[str] | None = None,
    units: SignalUnits | None = None,
) -> Figure:
    """Like the paper's Fig. 2: joint angles and velocities, without the barrier beside with it
    (one colour per joint in every panel; the run without the barrier dashed, as everywhere),
    each column titled by its run."""
    runs = runs_of(nominal, filtered)
    fig, axes = new_figure(
        2, len(runs), figsize=(5.4 * len(runs) + 1.2, 6), sharex=True, squeeze=False
    )
    state_unit = joined(units.state) if units else None
    input_unit = joined(units.input) if units else None
    what = "state" if units is None else "joint angle" if state_unit == "rad" else "joint position"
    for col, (title, r) in enumerate(runs):
        names = joint_names or [f"q{j + 1}" for j in range(r.x.shape[1])]
        top, bottom = axes[0, col], axes[1, col]
        ls = RUN_STYLES[title]["ls"]
        for j, name in enumerate(names):
            colour = f"C{j % 10}"
            top.plot(r.t, r.x[:, j], color=colour, ls=ls, lw=1.3, label=name)
            bottom.plot(r.t, r.u[:, j], color=colour, ls=ls, lw=1.3)
        top.set_title(title + (" (dashed)" if ls == "--" else " (solid)"))
        top.set_ylabel(axis_label(what, state_unit))
        bottom.set_ylabel(
            axis_label("velocity u" if units is None else "joint velocity u", input_unit)
        )
        bottom.set_xlabel("time [s]")
        peak = np.abs(r.u).max(axis=0) if r.steps else []
        bottom.text(
            0.02,
            0.95,
            axis_label("max |u|", input_unit) + ": " + ", ".join(f"{p:.3g}" for p in peak),
            transform=bottom.transAxes,
            va="top",
            fontsize=8,
        )
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
    add_legend(axes[0, -1], loc="upper left", bbox_to_anchor=(1.02, 1.0), title="joint")
    return fig


def plot_joints(
    nominal: Rollout | None,
    filtered: Rollout | None,
    path: Path,
    joint_names: list[str] | None = None,
    units: SignalUnits | None = None,
) -> None:
    """Write :func:`joints_figure` to ``path``."""
    save_figure(joints_figure(nominal, filtered, joint_names, units), path)


# --- barriers.png ---------------------------------------------------------------------------
def barrier_groups(
    labels: Sequence[str], barriers: Sequence[Barrier] | None, units: SignalUnits | None
) -> list[tuple[BarrierDisplay, slice]]:
    """The rollout's barrier columns, one group per Barrier (in order) with its display; one
    group of every column where ``barriers`` does not match the labels."""
    groups, start = [], 0
    for b in barriers or []:
        groups.append((b.display(units), slice(start, start + b.n_rows)))
        start += b.n_rows
    names = [label for b in barriers or [] for label in b.labels]
    if not barriers or names != list(labels):
        return [(BarrierDisplay(title="barriers"), slice(0, len(labels)))] if labels else []
    return groups


def barriers_figure(
    nominal: Rollout | None,
    filtered: Rollout | None,
    barriers: Sequence[Barrier] | None = None,
    units: SignalUnits | None = None,
    threshold: tuple[str, float] | None = None,
) -> Figure:
    """sigma_min of phi and the barriers over time, both runs.

    One panel per barrier: the eigenvalue barriers as lambda_i = h_i + eps on a log axis (the
    smallest one readable however far apart they lie), every other barrier as its smallest
    row's h. ``threshold`` (name, value) is drawn on the sigma_min panel.
    """
    runs = runs_of(nominal, filtered)
    groups = barrier_groups(runs[0][1].barrier_labels if runs else [], barriers, units)
    n = 1 + len(groups)
    fig, axes = new_figure(n, 1, figsize=(8.5, 1.2 + 2.6 * n), sharex=True, squeeze=False)
    axes = axes[:, 0]
    ax = axes[0]
    for title, r in runs:
        ax.semilogy(r.t, np.maximum(r.sigma_min, 1e-12), **RUN_STYLES[title], label=title)
    if threshold is not None:
        name, value = threshold
        ax.axhline(value, color="k", lw=0.9, ls=":", label=f"{name} = {value:.3g}")
    ax.set_ylabel(axis_label("sigma_min(phi)", units.phi if units else None))
    ax.set_title("smallest singular value of phi", fontsize=10)
    for ax, (display, rows) in zip(axes[1:], groups, strict=True):
        if display.offset is not None:
            _eigenvalue_panel(ax, runs, display, rows)
        else:
            _smallest_row_panel(ax, runs, display, rows)
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        named = any(t.get_position()[0] > 1.0 for t in ax.texts)  # names right of the axes
        add_legend(ax, loc="upper left", bbox_to_anchor=(1.1 if named else 1.01, 1.0))
    return fig


def _eigenvalue_panel(
    ax: Axes, runs: list[tuple[str, Rollout]], display: BarrierDisplay, rows: slice
) -> None:
    """Every row as h + offset on a log axis; the smallest one bold, each named at its end."""
    offset = float(display.offset or 0.0)
    for title, r in runs:
        values = np.maximum(r.h[:, rows] + offset, 1e-16)
        style = RUN_STYLES[title]
        for k in range(values.shape[1]):
            ax.semilogy(
                r.t,
                values[:, k],
                color=style["color"],
                ls=style["ls"],
                lw=style["lw"] * (1.3 if k == 0 else 0.8),
                alpha=1.0 if k == 0 else 0.6,
                label=title if k == 0 else None,
            )
    ax.axhline(offset, color="k", lw=0.9, ls=":", label=f"eps = {offset:.3g}")
    _name_rows(ax, runs[-1], rows, offset)
    s = display.symbol
    ax.set_ylabel(axis_label(f"{s}_i", display.unit))
    ax.set_title(f"{display.title}: h_i = {s}_i - eps >= 0", fontsize=10)


def _name_rows(ax: Axes, run: tuple[str, Rollout], rows: slice, offset: float) -> None:
    """Each row's name just right of the axes at the height where its line (of ``run``) ends,
    moved apart by a line of text where lines end close together (off the data; the panel's
    legend sits to the right of the names)."""
    title, r = run
    ends = np.maximum(r.h[-1, rows] + offset, 1e-16)
    lo, hi = np.log10(ax.get_ylim())  # autoscaled now; kept, so the names stay where put
    ax.set_ylim(10**lo, 10**hi)
    frac = np.clip((np.log10(ends) - lo) / (hi - lo), 0.0, 1.0)
    fig = ax.get_figure(root=True)
    height_pt = (
        (fig.get_size_inches()[1] if fig is not None else 6.0) * 72 * ax.get_position().height
    )
    gap = NAME_SIZE * 1.35 / max(height_pt, 1.0)  # [axes fraction] a line of small text
    placed, order = frac.copy(), np.argsort(frac)
    for below, above in zip(order[:-1], order[1:], strict=True):
        placed[above] = max(placed[above], placed[below] + gap)
    placed -= max(0.0, placed.max() - 1.0) if placed.size else 0.0
    for name, y in zip(r.barrier_labels[rows], placed, strict=True):
        ax.text(1.01, y, name, transform=ax.transAxes, ha="left", va="center", clip_on=False,
                fontsize=NAME_SIZE, color=RUN_STYLES[title]["color"])  # fmt: skip


def _smallest_row_panel(
    ax: Axes, runs: list[tuple[str, Rollout]], display: BarrierDisplay, rows: slice
) -> None:
    """The smallest row's h at each time (rows out of reach, h = inf, are left out)."""
    drawn, gaps = False, False
    for title, r in runs:
        h = np.where(np.isfinite(r.h[:, rows]), r.h[:, rows], np.nan)
        finite = np.isfinite(h).any(axis=1)
        if not finite.any():
            continue
        low = np.full(len(h), np.nan)
        low[finite] = np.nanmin(h[finite], axis=1)
        gaps |= not finite.all()
        ax.plot(r.t, low, **RUN_STYLES[title], label=title)
        drawn = True
    ax.axhline(0.0, color="k", lw=0.8)
    if not drawn:
        ax.text(0.5, 0.5, "no row in reach", transform=ax.transAxes, ha="center", va="center")
    count = rows.stop - rows.start
    ax.set_ylabel(axis_label("h" if count == 1 else "min_k h_k", display.unit))
    ax.set_title(
        display.title
        + (f": the smallest of {count} rows" if count > 1 else "")
        + ("; gaps: no row in reach" if gaps else ""),
        fontsize=10,
    )


def plot_barriers(
    nominal: Rollout | None,
    filtered: Rollout | None,
    path: Path,
    eps: float | None = None,
    barriers: Sequence[Barrier] | None = None,
    units: SignalUnits | None = None,
    threshold: tuple[str, float] | None = None,
) -> None:
    """Write :func:`barriers_figure` to ``path`` (``eps``: the threshold sqrt(eps))."""
    if threshold is None and eps is not None:
        threshold = ("sqrt(eps)", float(np.sqrt(eps)))
    save_figure(barriers_figure(nominal, filtered, barriers, units, threshold), path)


# --- task_path.png --------------------------------------------------------------------------
def task_path_figure(
    nominal: Rollout | None,
    filtered: Rollout | None,
    targets: np.ndarray | None = None,
    names: list[str] | None = None,
    units: SignalUnits | None = None,
    position_rows: Sequence[int] = (),
) -> Figure:
    """The task-space path of both runs, with its start and the targets: one view of the first
    two position rows (the first two rows where there are no position rows), or three views
    (x-y, x-z, y-z) where three rows are positions, so a spatial arm's vertical motion shows.
    The legend sits beside the views, off the data."""
    runs = runs_of(nominal, filtered)
    d = runs[0][1].z.shape[1] if runs else 2
    rows = list(position_rows)
    if len(rows) >= 3:
        views = [(rows[0], rows[1]), (rows[0], rows[2]), (rows[1], rows[2])]
    elif len(rows) == 2:
        views = [(rows[0], rows[1])]
    else:
        views = [(0, min(1, d - 1))]
    names = names or [f"z{k + 1}" for k in range(d)]
    size = (6.5, 5.2) if len(views) == 1 else (4.6 * len(views) + 0.4, 4.8)
    fig, axes = new_figure(1, len(views), figsize=size, squeeze=False)
    for ax, (i, j) in zip(axes[0], views, strict=True):
        for title, r in runs:
            ax.plot(r.z[:, i], r.z[:, j], **RUN_STYLES[title], label=title)
        if runs and runs[0][1].steps:
            z0 = runs[0][1].z[0]
            ax.plot(z0[i], z0[j], "o", color="k", ms=6, zorder=7, label="start")
        if targets is not None and len(targets):
            ax.plot(targets[:, i], targets[:, j], "*", color="tab:green", ms=13, mec="k",
                    mew=0.6, zorder=6, label="targets")  # fmt: skip
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(axis_label(names[i], units.task[i] if units else None))
        ax.set_ylabel(axis_label(names[j], units.task[j] if units else None))
        ax.set_title(f"task-space path, {names[i]}-{names[j]}", fontsize=10)
        ax.grid(alpha=0.3)
        ax.margins(0.08)
    first = axes[0, 0]
    handles, labels = first.get_legend_handles_labels()
    if labels:
        if len(views) == 1:
            first.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
        else:
            fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8)
    return fig


def plot_task_path(
    nominal: Rollout | None,
    filtered: Rollout | None,
    path: Path,
    targets: np.ndarray | None = None,
    names: list[str] | None = None,
    units: SignalUnits | None = None,
    position_rows: Sequence[int] = (),
) -> None:
    """Write :func:`task_path_figure` to ``path``."""
    save_figure(task_path_figure(nominal, filtered, targets, names, units, position_rows), path)


def write_default_plots(
    scn: Scenario,
    setup: Setup,
    nominal: Rollout | None,
    filtered: Rollout | None,
    out_dir: Path,
) -> list[Path]:
    """joints.png, barriers.png and task_path.png (the figures any case gets by default)."""
    system = setup.system
    units = system.units()
    plot_joints(nominal, filtered, out_dir / "joints.png", system.state_names(), units)
    plot_barriers(
        nominal, filtered, out_dir / "barriers.png", scn.barrier.eps, setup.barriers, units
    )
    waypoints = scn.controller.waypoints
    targets = np.array([w.target for w in waypoints]) if waypoints else None
    plot_task_path(
        nominal,
        filtered,
        out_dir / "task_path.png",
        targets,
        system.task_names(),
        units,
        system.task_split()[0],
    )
    return [out_dir / n for n in ("joints.png", "barriers.png", "task_path.png")]
