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


def snapshots_figure(r: Rollout, path_points: np.ndarray, radius: float, n: int = 6) -> Figure:
    """Like the paper's Fig. 5: snapshots of the needle (dark) over its reference ghost (grey);
    ``radius`` [m] of the dish, ``path_points`` (P, 2+) [m]."""
    times = np.linspace(0, r.steps - 1, n + 2).astype(int)[1:-1]
    # Show the moment of largest tilt (where the barrier acts) in place of its nearest snapshot.
    tilt = np.abs(wrap_angle(r.z[:, 2] - r.z_ref[:, 2]))
    peak = int(np.argmax(tilt))
    times[int(np.argmin(np.abs(times - peak)))] = peak
    times = np.unique(times)
    cols = 3
    rows = int(np.ceil(n / cols))
    fig, axes = new_figure(rows, cols, figsize=(4 * cols, 4 * rows + 0.6), squeeze=False)
    circle = np.linspace(0, 2 * np.pi, 200)
    mm = 1e3
    for k, (ax, idx, letter) in enumerate(zip(axes.ravel(), times, "abcdefghij", strict=False)):

        def label(text: str, first: bool = k == 0) -> str | None:
            return text if first else None  # one legend for all panels

        ax.plot(mm * radius * np.cos(circle), mm * radius * np.sin(circle), "k-", lw=0.6,
                label=label("dish"))  # fmt: skip
        ax.axhline(0.0, color="#c66", lw=3, alpha=0.4, label=label("incision"))
        ax.plot(mm * path_points[:, 0], mm * path_points[:, 1], "-", color="tab:blue", lw=1,
                alpha=0.6, label=label("reference path"))  # fmt: skip
        ax.plot(mm * r.z[: idx + 1, 0], mm * r.z[: idx + 1, 1], "-", color="tab:orange", lw=1,
                label=label("travelled"))  # fmt: skip
        ax.plot(mm * path_points[0, 0], mm * path_points[0, 1], "o", color="k", ms=5,
                label=label("start"))  # fmt: skip
        ghost, needle = _segment(r.z_ref[idx]) * mm, _segment(r.z[idx]) * mm
        ax.plot(ghost[:, 0], ghost[:, 1], "-", color="0.6", lw=5, alpha=0.6,
                label=label("reference pose"))  # fmt: skip
        ax.plot(needle[:, 0], needle[:, 1], "-", color="0.15", lw=3, label=label("needle"))
        ax.plot(needle[1, 0], needle[1, 1], "o", color="#c22", ms=4,
                label=label("needle tip (theta direction)"))  # fmt: skip
        err = np.degrees(wrap_angle(r.z[idx, 2] - r.z_ref[idx, 2]))
        ax.set_title(f"{letter}) t = {r.t[idx]:.1f} s, tilt {err:+.0f} deg", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-radius * mm, radius * mm)
        ax.set_ylim(-radius * mm, radius * mm)
        ax.set_xlabel("x [mm]", fontsize=8)
        ax.set_ylabel("y [mm]", fontsize=8)
    for ax in axes.ravel()[len(times) :]:
        ax.axis("off")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=8)
    return fig


def plot_snapshots(
    r: Rollout, path_points: np.ndarray, out: Path, radius: float, n: int = 6
) -> None:
    """Write :func:`snapshots_figure` to ``out``."""
    save_figure(snapshots_figure(r, path_points, radius, n), out)


def needle_signals_figure(
    nominal: Rollout | None,
    filtered: Rollout | None,
    threshold: float,
    current_limit: float | None,
) -> Figure:
    """Coil currents (of the filtered run, else the nominal one), position and orientation
    errors, and sigma_min over time, both runs; ``threshold`` of the map [(m/s)/A]."""
    runs = runs_of(nominal, filtered)
    fig, axes = new_figure(4, 1, figsize=(10, 10), sharex=True)
    for title, r in runs:
        e = r.z_ref - r.z
        style = RUN_STYLES[title]
        axes[1].plot(r.t, 1e3 * np.hypot(e[:, 0], e[:, 1]), **style, label=title)
        axes[2].plot(r.t, wrap_angle(e[:, 2]), **style, label=title)
        axes[3].semilogy(r.t, np.maximum(r.sigma_min, 1e-12), **style, label=title)
    shown_title, shown = runs[-1]
    for c in range(shown.u.shape[1]):
        colour = COIL_COLOURS[c % len(COIL_COLOURS)]
        axes[0].plot(shown.t, shown.u[:, c], color=colour, lw=1.2, label=f"coil {c}")
    if current_limit is not None:
        for s in (-1, 1):
            axes[0].axhline(s * current_limit, color="k", lw=0.8, ls=":",
                            label=f"limit +-{current_limit:g} A" if s > 0 else None)  # fmt: skip
    axes[0].set_title(f"coil currents, {shown_title}", fontsize=10)
    axes[0].set_ylabel("current [A]")
    axes[1].set_ylabel("position error [mm]")
    axes[2].set_ylabel("orientation error [rad]")
    axes[3].axhline(threshold, color="k", lw=0.9, ls=":", label=f"map threshold = {threshold:g}")
    axes[3].set_ylabel(f"sigma_min(V) [{SIGMA_UNIT}]")
    axes[3].set_xlabel("time [s]")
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
    smap: SingularMap, trajectory: ArrayLike | None = None, times: ArrayLike | None = None
) -> Figure:
    """3-D scatter of the map (x, y [mm], theta [rad]) like the paper's Fig. 4 and 6.

    Alone, the map's points are coloured by sigma_min (its colour bar). With ``trajectory``
    (T, 3) of poses, its theta wrapped into [0, pi) like the map, the map's points are one
    colour and the path is coloured by ``times`` (T,) [s] (default: the sample index), with
    its start and end marked: one colour bar either way.
    """
    fig, ax = new_figure(figsize=(8.0, 7.0), subplot_kw={"projection": "3d"})
    draw_singular_map(fig, ax, smap, trajectory, times)
    return fig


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
) -> None:
    """Draw :func:`singular_map_figure`'s scatter into the 3-D axes ``ax`` of ``fig``."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap

    points = np.asarray(smap.points, dtype=np.float64).reshape(-1, 3)
    sigma = np.asarray(smap.sigma, dtype=np.float64).reshape(-1)
    if points.shape[0] > PLOT_MAX_POINTS:
        pick = np.random.default_rng(0).choice(points.shape[0], PLOT_MAX_POINTS, replace=False)
        pick.sort()
        points, sigma = points[pick], sigma[pick]
    set_label = f"singular set: sigma_min < {smap.threshold:.3g} {SIGMA_UNIT}"
    if trajectory is None:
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
    what = set_label if trajectory is None else "the path over the singular map"
    ax.set_title(f"{what} ({points.shape[0]} map points shown)", fontsize=10)


def plot_singular_map(
    smap: SingularMap,
    path: str | os.PathLike[str],
    trajectory: ArrayLike | None = None,
    times: ArrayLike | None = None,
) -> Path:
    """Write the 3-D scatter of the map as PNG (singular_map_figure: x, y [mm], theta [rad];
    the map coloured by sigma_min, or ``trajectory`` (T, 3) coloured by
    ``times`` [s] over it). More than 20k map points are subsampled (deterministically)."""
    from mjcbf.app.plots import save_figure

    target = Path(path)
    save_figure(singular_map_figure(smap, trajectory, times), target)
    return target


def plot_singular_maps(maps: list[tuple[str, SingularMap]], path: str | os.PathLike[str]) -> Path:
    """The maps side by side, each titled by its label (e.g. the coil models), as PNG."""
    from mjcbf.app.plots import save_figure

    target = Path(path)
    save_figure(singular_maps_figure(maps), target)
    return target
