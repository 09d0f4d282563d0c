"""Figures of the magnetic-needle case study (read a finished Rollout or a singular map).

The conventions of mjcbf.app.plots hold here too: units on every axis, the run without the
barrier dashed red and the one with it solid blue, legends of drawn artists only.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from mjcbf.app.plots import RUN_STYLES, add_legend, new_figure, runs_of, save_figure
from mjcbf.cases.needle.system import wrap_angle
from mjcbf.sim.rollout import Rollout

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mjcbf.cases.needle.singular_map import SingularMap

NEEDLE_HALF_LENGTH = 0.009  # [m] for drawing
#: sigma_min of the velocity map V, as the singular map's threshold
SIGMA_UNIT = "(m/s)/A"
#: coil colours: none of them red or blue (the runs' colours)
COIL_COLOURS = ("tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan", "tab:pink")
#: more map points than this are subsampled (deterministically) in the 3-D scatter
PLOT_MAX_POINTS = 20_000


def _segment(pose: np.ndarray, half: float = NEEDLE_HALF_LENGTH) -> np.ndarray:
    x, y, th = pose
    d = half * np.array([np.cos(th), np.sin(th)])
    return np.array([[x, y] - d, [x, y] + d])


def snapshots_figure(
    r: Rollout,
    path_points: np.ndarray,
    radius: float,
    n: int = 6,
    nominal: Rollout | None = None,
    label: str = "with CBF",
) -> Figure:
    """Like the paper's Fig. 5: snapshots of the needle over its reference ghost (grey);
    ``radius`` [m] of the dish, ``path_points`` (P, 2+) [m]. ``r`` is the run ``label``
    ("with CBF" or "without CBF", drawn in its style); with ``nominal`` (the run without the
    barrier) both runs are drawn at the same instants. The title says what is shown."""
    times = np.linspace(0, r.steps - 1, n + 2).astype(int)[1:-1]
    # Show the moment of largest tilt (where the barrier acts) in place of its nearest snapshot.
    tilt = np.abs(wrap_angle(r.z[:, 2] - r.z_ref[:, 2]))
    peak = int(np.argmax(tilt))
    times[int(np.argmin(np.abs(times - peak)))] = peak
    times = np.unique(times)
    runs: list[tuple[str, Rollout]] = [(label, r)]
    if nominal is not None and nominal.steps:
        runs.insert(0, ("without CBF", nominal))
    cols = 3
    rows = int(np.ceil(n / cols))
    fig, axes = new_figure(rows, cols, figsize=(4 * cols, 4 * rows + 0.6), squeeze=False)
    circle = np.linspace(0, 2 * np.pi, 200)
    mm = 1e3
    for k, (ax, idx, letter) in enumerate(zip(axes.ravel(), times, "abcdefghij", strict=False)):

        def once(text: str, first: bool = k == 0) -> str | None:
            return text if first else None  # one legend for all panels

        ax.plot(mm * radius * np.cos(circle), mm * radius * np.sin(circle), "k-", lw=0.6,
                label=once("dish"))  # fmt: skip
        ax.axhline(0.0, color="#c66", lw=3, alpha=0.4, label=once("incision"))
        ax.plot(mm * path_points[:, 0], mm * path_points[:, 1], "-", color="0.45", lw=1,
                alpha=0.6, label=once("reference path"))  # fmt: skip
        ax.plot(mm * path_points[0, 0], mm * path_points[0, 1], "o", color="k", ms=5,
                label=once("start"))  # fmt: skip
        ghost = _segment(r.z_ref[idx]) * mm
        ax.plot(ghost[:, 0], ghost[:, 1], "-", color="0.6", lw=5, alpha=0.6,
                label=once("reference pose"))  # fmt: skip
        tilts = []
        for title, run in runs:
            j = min(int(idx), run.steps - 1)
            style = RUN_STYLES[title]
            z = 3 if title == "without CBF" else 2  # dashed over solid: both show where equal
            ax.plot(mm * run.z[: j + 1, 0], mm * run.z[: j + 1, 1], color=style["color"],
                    ls=style["ls"], lw=0.9, alpha=0.8, zorder=z)  # fmt: skip
            needle = _segment(run.z[j]) * mm
            ax.plot(needle[:, 0], needle[:, 1], color=style["color"], ls=style["ls"],
                    lw=2.6, zorder=z, label=once(f"needle and path, {title}"))  # fmt: skip
            ax.plot(needle[1, 0], needle[1, 1], "o", color=style["color"], ms=4, zorder=z)
            tilts.append(np.degrees(wrap_angle(run.z[j, 2] - run.z_ref[j, 2])))
        what = ", ".join(f"{t:+.0f}" for t in tilts)
        ax.set_title(f"{letter}) t = {r.t[idx]:.1f} s, tilt {what} deg", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-radius * mm, radius * mm)
        ax.set_ylim(-radius * mm, radius * mm)
        ax.set_xlabel("x [mm]", fontsize=8)
        ax.set_ylabel("y [mm]", fontsize=8)
    for ax in axes.ravel()[len(times) :]:
        ax.axis("off")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=8)
    if len(runs) == 1:
        fig.suptitle(f"the needle {label} (dot: its tip, the theta direction)", fontsize=10)
    else:
        fig.suptitle("the needle without CBF (dashed) and with CBF (solid), at the same "
                     "instants; tilt without, with (dot: the tip)", fontsize=10)  # fmt: skip
    return fig


def plot_snapshots(
    r: Rollout,
    path_points: np.ndarray,
    out: Path,
    radius: float,
    n: int = 6,
    nominal: Rollout | None = None,
    label: str = "with CBF",
) -> None:
    """Write :func:`snapshots_figure` to ``out``."""
    save_figure(snapshots_figure(r, path_points, radius, n, nominal, label), out)


def needle_signals_figure(
    nominal: Rollout | None,
    filtered: Rollout | None,
    threshold: float,
    current_limit: float | None,
) -> Figure:
    """Both runs over time: the largest coil current |I| (log axis), each run's coil currents
    in its own panel (titled by the run, on one current axis), position and orientation errors,
    and sigma_min; ``threshold`` of the map [(m/s)/A], ``current_limit`` [A]."""
    runs = runs_of(nominal, filtered)
    fig, axes = new_figure(4 + len(runs), 1, figsize=(10, 3.0 + 2.1 * (4 + len(runs))), sharex=True)
    peak_ax, coil_axes, (pos_ax, ori_ax, sig_ax) = axes[0], axes[1 : 1 + len(runs)], axes[-3:]
    for title, r in runs:
        e = r.z_ref - r.z
        style = RUN_STYLES[title]
        peak = np.abs(r.u).max(axis=1) if r.u.size else np.zeros(r.steps)
        peak_ax.semilogy(r.t, np.maximum(peak, 1e-6), **style,
                         label=f"{title}: max {peak.max(initial=0.0):.3g} A")  # fmt: skip
        pos_ax.plot(r.t, 1e3 * np.hypot(e[:, 0], e[:, 1]), **style, label=title)
        ori_ax.plot(r.t, wrap_angle(e[:, 2]), **style, label=title)
        sig_ax.semilogy(r.t, np.maximum(r.sigma_min, 1e-12), **style, label=title)
    if current_limit is not None:
        peak_ax.axhline(current_limit, color="k", lw=0.8, ls=":",
                        label=f"limit {current_limit:g} A")  # fmt: skip
    peak_ax.set_title("largest coil current", fontsize=10)
    peak_ax.set_ylabel("max_c |I_c| [A]")
    top = max([float(np.abs(r.u).max()) for _, r in runs if r.u.size] + [1e-6])  # [A]
    for ax, (title, r) in zip(coil_axes, runs, strict=True):
        for c in range(r.u.shape[1]):
            colour = COIL_COLOURS[c % len(COIL_COLOURS)]
            ax.plot(r.t, r.u[:, c], color=colour, ls=RUN_STYLES[title]["ls"], lw=1.2,
                    label=f"coil {c}")  # fmt: skip
        if current_limit is not None:
            for s in (-1, 1):
                ax.axhline(s * current_limit, color="k", lw=0.8, ls=":",
                           label=f"limit +-{current_limit:g} A" if s > 0 else None)  # fmt: skip
        ax.set_ylim(-1.08 * top, 1.08 * top)  # one current axis for both runs
        ax.set_title(f"coil currents, {title}", fontsize=10)
        ax.set_ylabel("current [A]")
    pos_ax.set_ylabel("position error [mm]")
    ori_ax.set_ylabel("orientation error [rad]")
    sig_ax.axhline(threshold, color="k", lw=0.9, ls=":", label=f"map threshold = {threshold:g}")
    sig_ax.set_ylabel(f"sigma_min(V) [{SIGMA_UNIT}]")
    sig_ax.set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        add_legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def plot_needle_signals(
    nominal: Rollout | None,
    filtered: Rollout | None,
    out: Path,
    threshold: float,
    current_limit: float | None,
) -> None:
    """Write :func:`needle_signals_figure` to ``out``."""
    save_figure(needle_signals_figure(nominal, filtered, threshold, current_limit), out)


def singular_map_figure(
    smap: SingularMap,
    trajectory: ArrayLike | None = None,
    times: ArrayLike | None = None,
    nominal: ArrayLike | None = None,
    label: str | None = None,
) -> Figure:
    """3-D scatter of the map (x, y [mm], theta [rad]) like the paper's Fig. 4 and 6.

    Alone, the map's points are coloured by sigma_min (its colour bar). With ``trajectory``
    (T, 3) of poses, its theta wrapped into [0, pi) like the map, the map's points are one
    colour and the path is coloured by ``times`` (T,) [s] (default: the sample index), with
    its start and end marked: one colour bar either way. With ``nominal`` too (the run
    without the barrier), both paths are drawn as lines in the runs' styles (without CBF
    dashed red, ``trajectory`` with CBF solid blue) and there is no colour bar. ``label``
    names the run of a lone ``trajectory`` in the title.
    """
    fig, ax = new_figure(figsize=(8.0, 7.0), subplot_kw={"projection": "3d"})
    if nominal is not None and trajectory is not None:
        draw_singular_map(fig, ax, smap, None, None, colorbar=False)
        # the dashed nominal last, over the solid filtered path: both show where they agree
        _draw_paths(ax, [("with CBF", trajectory), ("without CBF", nominal)])
        ax.set_title(f"the paths over the singular map ({ax.get_title().split('(')[-1]}",
                     fontsize=10)  # fmt: skip
    else:
        draw_singular_map(fig, ax, smap, trajectory, times)
        if trajectory is not None and label:
            ax.set_title(ax.get_title().replace("the path", f"the path {label}"), fontsize=10)
    return fig


def _draw_paths(ax: Any, paths: list[tuple[str, ArrayLike]]) -> None:
    """Poses (T, 3) as lines in the runs' styles, theta wrapped into [0, pi) (the line broken
    where it wraps), each with its end marked; the start marked once."""
    for title, poses in paths:
        traj = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if not len(traj):
            continue
        theta = np.mod(traj[:, 2], np.pi)
        x, y, th = traj[:, 0] * 1e3, traj[:, 1] * 1e3, theta.copy()
        jumps = np.flatnonzero(np.abs(np.diff(theta)) > np.pi / 2) + 1
        x, y, th = (np.insert(v, jumps, np.nan) for v in (x, y, th))
        style = RUN_STYLES[title]
        ax.plot(x, y, th, **style, label=title)
        ax.scatter(x[-1], y[-1], th[-1], color=style["color"], s=60, marker="X",
                   depthshade=False, label=f"end, {title}")  # fmt: skip
    first = np.asarray(paths[0][1], dtype=np.float64).reshape(-1, 3)
    if len(first):
        ax.scatter(first[0, 0] * 1e3, first[0, 1] * 1e3, np.mod(first[0, 2], np.pi), color="k",
                   s=60, marker="o", depthshade=False, label="start")  # fmt: skip
    add_legend(ax, loc="upper left")


def singular_maps_figure(maps: list[tuple[str, SingularMap]]) -> Figure:
    """The maps side by side (e.g. the dipole rig's and the solenoid rig's), each titled by its
    label, on the same axes' limits."""
    fig, axes = new_figure(
        1, len(maps), figsize=(7.5 * len(maps), 7.0), squeeze=False,
        subplot_kw={"projection": "3d"},
    )  # fmt: skip
    for ax, (label, smap) in zip(axes[0], maps, strict=True):
        draw_singular_map(fig, ax, smap, None, None)
        ax.set_title(f"{label}: {ax.get_title()}", fontsize=10)
    return fig


def draw_singular_map(
    fig: Figure,
    ax: Any,
    smap: SingularMap,
    trajectory: ArrayLike | None = None,
    times: ArrayLike | None = None,
    colorbar: bool = True,
) -> None:
    """Draw :func:`singular_map_figure`'s scatter into the 3-D axes ``ax`` of ``fig``
    (``colorbar=False``: the map's points in one colour, for paths drawn over it)."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap

    points = np.asarray(smap.points, dtype=np.float64).reshape(-1, 3)
    sigma = np.asarray(smap.sigma, dtype=np.float64).reshape(-1)
    if points.shape[0] > PLOT_MAX_POINTS:
        pick = np.random.default_rng(0).choice(points.shape[0], PLOT_MAX_POINTS, replace=False)
        pick.sort()
        points, sigma = points[pick], sigma[pick]
    set_label = f"singular set: sigma_min < {smap.threshold:.3g} {SIGMA_UNIT}"
    if trajectory is None and not colorbar:
        if points.shape[0]:
            ax.scatter(points[:, 0] * 1e3, points[:, 1] * 1e3, points[:, 2], color="teal",
                       s=8.0, alpha=0.75, linewidths=0, depthshade=False,
                       label=set_label)  # fmt: skip
    elif trajectory is None:
        if points.shape[0]:
            # viridis without its pale yellow end: every point stands out on white
            cmap = ListedColormap(colormaps["viridis"](np.linspace(0.0, 0.8, 256)))
            sc = ax.scatter(points[:, 0] * 1e3, points[:, 1] * 1e3, points[:, 2], c=sigma,
                            cmap=cmap, s=8.0, alpha=0.9, linewidths=0,
                            depthshade=False)  # fmt: skip
            fig.colorbar(sc, ax=ax, shrink=0.6, pad=0.08, label=f"sigma_min [{SIGMA_UNIT}]")
    else:
        if points.shape[0]:
            ax.scatter(points[:, 0] * 1e3, points[:, 1] * 1e3, points[:, 2], color="teal",
                       s=8.0, alpha=0.75, linewidths=0, depthshade=False,
                       label=set_label)  # fmt: skip
        traj = np.asarray(trajectory, dtype=np.float64).reshape(-1, 3)
        t = np.arange(len(traj), dtype=float) if times is None else np.asarray(times, float)
        theta = np.mod(traj[:, 2], np.pi)
        # plasma without its last, pale yellow: every part of the path stands out on white
        cmap = ListedColormap(colormaps["plasma"](np.linspace(0.0, 0.85, 256)))
        ts = ax.scatter(traj[:, 0] * 1e3, traj[:, 1] * 1e3, theta, c=t, cmap=cmap, s=9.0,
                        linewidths=0, label="path (colour: time)")  # fmt: skip
        if len(traj):
            for k, marker, name in ((0, "o", "start"), (-1, "X", "end")):
                ax.scatter(traj[k, 0] * 1e3, traj[k, 1] * 1e3, theta[k], color="k", s=60,
                           marker=marker, depthshade=False, label=name)  # fmt: skip
        fig.colorbar(ts, ax=ax, shrink=0.6, pad=0.08,
                     label="time [s]" if times is not None else "sample [1]")  # fmt: skip
        add_legend(ax, loc="upper left")
    r_mm = smap.grid.workspace_radius * 1e3
    ax.set_xlim(-r_mm, r_mm)
    ax.set_ylim(-r_mm, r_mm)
    ax.set_zlim(0.0, np.pi)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("theta [rad]")
    ax.set_box_aspect(None, zoom=0.88)  # room for the z label inside the figure
    what = set_label if trajectory is None and colorbar else "the path over the singular map"
    ax.set_title(f"{what} ({points.shape[0]} map points shown)", fontsize=10)


def plot_singular_map(
    smap: SingularMap,
    path: str | os.PathLike[str],
    trajectory: ArrayLike | None = None,
    times: ArrayLike | None = None,
    nominal: ArrayLike | None = None,
    label: str | None = None,
) -> Path:
    """Write the 3-D scatter of the map as PNG (singular_map_figure: x, y [mm], theta [rad];
    the map coloured by sigma_min, or ``trajectory`` (T, 3) coloured by ``times`` [s] over
    it, or both runs' paths with ``nominal``). More than 20k map points are subsampled
    (deterministically)."""
    from mjcbf.app.plots import save_figure

    target = Path(path)
    save_figure(singular_map_figure(smap, trajectory, times, nominal, label), target)
    return target


def plot_singular_maps(maps: list[tuple[str, SingularMap]], path: str | os.PathLike[str]) -> Path:
    """The maps side by side, each titled by its label (e.g. the coil models), as PNG."""
    from mjcbf.app.plots import save_figure

    target = Path(path)
    save_figure(singular_maps_figure(maps), target)
    return target
