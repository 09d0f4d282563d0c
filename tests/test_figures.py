"""Every figure type mjcbf writes, read through matplotlib's objects (never pixels): axis labels
carry a unit in brackets, legends list exactly the labelled artists that were drawn, count axes
have integer ticks, every text lies inside the figure, no two texts overlap (tick labels, axis
labels, titles, names, legends: their extents as matplotlib draws them), no legend covers
another panel or a drawn point of its own, and one colour bar per figure."""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from mjcbf.app import plots
from mjcbf.app.compare import compare_scenario, comparison_figure
from mjcbf.app.presenters.needle.figures import (
    needle_signals_figure,
    singular_map_figure,
    snapshots_figure,
)
from mjcbf.app.runner import simulate_scenario
from mjcbf.app.sweep import execute_run, load_sweep
from mjcbf.app.sweep.plots import scenario_units, sweep_figures
from mjcbf.app.sweep.results import build_table
from mjcbf.cases.needle.maps import map_threshold, scenario_singular_map
from mjcbf.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
UNIT = re.compile(r"\[[^\[\]]+\]")


# --- the checks -------------------------------------------------------------------------------
def _draw(fig: Any) -> Any:
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def _has_data(artist: Any) -> bool:
    """Whether a labelled artist shows anything (a line or points with a finite value)."""
    from matplotlib.collections import Collection
    from matplotlib.container import BarContainer
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    if isinstance(artist, Line2D):
        x, y = (np.asarray(v, dtype=float) for v in artist.get_data())
        return bool((np.isfinite(x) & np.isfinite(y)).any())
    if isinstance(artist, BarContainer):
        return any(_has_data(p) for p in artist.patches)
    if isinstance(artist, Rectangle):  # a bar, or the first bar of a histogram's data set
        return bool(np.isfinite(artist.get_height()) and artist.get_height() > 0)
    if isinstance(artist, Collection):
        offsets = getattr(artist, "_offsets3d", None)
        points = np.column_stack(offsets) if offsets is not None else artist.get_offsets()
        return bool(np.isfinite(np.asarray(points, dtype=float)).all(axis=1).any())
    raise AssertionError(f"unexpected labelled artist {artist!r}")


def _labelled(axes: Iterable[Any]) -> list[str]:
    """Labels of the drawn artists that ask for a legend entry (a histogram's data set: its
    bars together, labelled on the first)."""
    out = []
    for ax in axes:
        grouped = {id(p) for c in ax.containers for p in getattr(c, "patches", [])}
        loose = [p for p in ax.patches if id(p) not in grouped]
        for a in [*ax.lines, *ax.collections, *ax.containers, *loose]:
            label = a.get_label()
            if (not label or label.startswith("_")) and getattr(a, "patches", None):
                label = a.patches[0].get_label()
            if label and not label.startswith("_") and _has_data(a):
                out.append(label)
    return out


def _extents(fig: Any, renderer: Any) -> list[tuple[Any, Any]]:
    """(artist, window extent) of each panel with everything drawn around it (title, axis
    labels, the tick labels in view, its legend), the texts inside it, the figure's title and
    its legends."""
    out = [(t, t.get_window_extent(renderer)) for t in (fig._suptitle,) if t is not None]
    for ax in fig.axes:
        if _is_panel(ax):
            out.append((ax, ax.get_tightbbox(renderer)))
            out += [(t, t.get_window_extent(renderer)) for t in ax.texts if t.get_text()]
    return out + [(lg, lg.get_window_extent(renderer)) for lg in fig.legends]


def _is_panel(ax: Any) -> bool:
    """A visible panel: 2-D axes that are on, or 3-D axes (which keep ``axison`` False)."""
    return bool(ax.get_visible() and (ax.axison or hasattr(ax, "zaxis")))


def _axes_of(ax: Any) -> list[Any]:
    return [ax.xaxis, ax.yaxis] + ([ax.zaxis] if hasattr(ax, "zaxis") else [])


def _categorical(axis: Any) -> bool:
    """Tick labels set as names (joints on a bar chart), not numbers."""
    from matplotlib.ticker import FixedFormatter, FuncFormatter

    return isinstance(axis.get_major_formatter(), FixedFormatter | FuncFormatter)


def check_figure(fig: Any) -> None:
    """The properties every mjcbf figure keeps (see mjcbf.app.plots)."""
    renderer = _draw(fig)
    frame = fig.bbox
    panels = [ax for ax in fig.axes if _is_panel(ax)]
    assert panels, "a figure without panels"
    for ax in panels:
        for axis in _axes_of(ax):
            if _categorical(axis):
                continue  # joint names on a bar chart: no unit to give
            shown = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
            if not shown:
                continue  # a shared axis labelled on its outer panel
            label = axis.label.get_text()
            assert label, f"axis without a label in {ax.get_title()!r}"
            assert UNIT.search(label), f"no unit in brackets: {label!r}"
        legend = ax.get_legend()
        if legend is not None:
            texts = [t.get_text() for t in legend.get_texts()]
            assert len(texts) == len(set(texts)), texts
            assert sorted(texts) == sorted(_labelled([ax])), (ax.get_title(), texts)
            _no_overlap(legend, [a for a in panels if a is not ax], renderer)
    for legend in fig.legends:
        texts = [t.get_text() for t in legend.get_texts()]
        assert len(texts) == len(set(texts)), texts
        assert set(texts) <= set(_labelled(panels)), texts
        _no_overlap(legend, panels, renderer)
    for artist, box in _extents(fig, renderer):
        assert (
            box.x0 >= frame.x0 - 1
            and box.y0 >= frame.y0 - 1
            and box.x1 <= frame.x1 + 1
            and box.y1 <= frame.y1 + 1
        ), f"{artist!r} outside the figure: {box} not in {frame}"
    _no_text_overlap(fig, renderer)
    for ax in panels:
        if ax.get_legend() is not None:
            _legend_off_data(ax, ax.get_legend(), renderer)
    bars = [ax for ax in fig.axes if hasattr(ax, "_colorbar")]
    assert len(bars) <= 1, "more than one colour bar"
    for ax in bars:
        cb = ax._colorbar
        axis = ax.yaxis if cb.orientation == "vertical" else ax.xaxis
        assert UNIT.search(axis.label.get_text()), axis.label.get_text()


def _texts(fig: Any, renderer: Any) -> list[tuple[str, Any]]:
    """(what, window extent) of every visible text of the figure: each legend as one box."""
    out: list[tuple[str, Any]] = []

    def add(t: Any, what: str) -> None:
        if t is not None and t.get_visible() and t.get_text().strip():
            box = t.get_window_extent(renderer)
            if box.width > 0 and box.height > 0:
                out.append((f"{what} {t.get_text()!r}", box))

    add(fig._suptitle, "suptitle")
    for t in fig.texts:
        if t is not fig._suptitle:
            add(t, "figure text")
    for ax in fig.axes:
        if not _is_panel(ax):
            continue
        name = ax.get_title() or ax.get_ylabel()
        for t in (ax.title, ax._left_title, ax._right_title):
            add(t, f"title of {name!r}")
        for axis in _axes_of(ax):
            if hasattr(ax, "zaxis"):  # 3-D: tick labels follow the projection; labels only
                add(axis.label, f"axis label of {name!r}")
                continue
            add(axis.label, f"axis label of {name!r}")
            add(axis.get_offset_text(), f"offset text of {name!r}")
            scale = axis.get_transform()  # to the scale's coordinates (log10 on a log axis)
            view = np.reshape(axis.get_view_interval(), (-1, 1))
            lo, hi = sorted(np.ravel(scale.transform(view)))
            tol = 1e-9 * (hi - lo)
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                at = float(np.ravel(scale.transform([[tick.get_loc()]]))[0])
                if lo - tol <= at <= hi + tol:
                    add(tick.label1, f"tick of {name!r}")
                    add(tick.label2, f"tick of {name!r}")
        for t in ax.texts:
            add(t, f"text in {name!r}")
        legend = ax.get_legend()
        if legend is not None and legend.get_visible():
            out.append((f"legend of {name!r}", legend.get_window_extent(renderer)))
    for legend in fig.legends:
        out.append(("figure legend", legend.get_window_extent(renderer)))
    return out


def _no_text_overlap(fig: Any, renderer: Any) -> None:
    """No two texts of the figure cover each other (by more than a pixel each way)."""
    texts = _texts(fig, renderer)
    for k, (a, box) in enumerate(texts):
        for b, other in texts[k + 1 :]:
            dx = min(box.x1, other.x1) - max(box.x0, other.x0)
            dy = min(box.y1, other.y1) - max(box.y0, other.y0)
            assert dx <= 1 or dy <= 1, f"{a} overlaps {b}: {box} and {other}"


def _legend_off_data(ax: Any, legend: Any, renderer: Any) -> None:
    """No drawn point of the axes' lines lies under its legend (2-D axes)."""
    if hasattr(ax, "zaxis"):
        return
    box = legend.get_window_extent(renderer)
    clip = ax.get_window_extent(renderer)
    for line in ax.lines:
        if not line.get_visible() or line.get_label() in ("", None):
            continue
        xy = np.column_stack([np.asarray(v, dtype=float) for v in line.get_data()])
        if line.get_transform() is not ax.transData:
            continue  # axhline and the like: they span the axes by design
        xy = xy[np.isfinite(xy).all(axis=1)]
        if not len(xy):
            continue
        px = ax.transData.transform(xy)
        seen = (px[:, 0] >= clip.x0) & (px[:, 0] <= clip.x1) & (px[:, 1] >= clip.y0)
        seen &= px[:, 1] <= clip.y1
        under = seen & (px[:, 0] > box.x0) & (px[:, 0] < box.x1) & (px[:, 1] > box.y0)
        under &= px[:, 1] < box.y1
        assert not under.any(), f"legend of {ax.get_title()!r} covers {line.get_label()!r}"


def _no_overlap(legend: Any, others: list[Any], renderer: Any) -> None:
    box = legend.get_window_extent(renderer)
    for ax in others:
        if hasattr(ax, "_colorbar"):
            continue
        other = ax.get_window_extent(renderer)
        assert not box.overlaps(other), f"legend {box} covers a panel {other}"


def _count_ticks_are_integers(ax: Any) -> None:
    lo, hi = ax.get_ylim()
    ticks = [t for t in ax.get_yticks() if lo <= t <= hi]
    assert ticks and all(float(t).is_integer() for t in ticks), ticks


def _legend_texts(ax: Any) -> list[str]:
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


# --- short runs -----------------------------------------------------------------------------
def _runs(name: str, overrides: list[str]) -> dict:
    scn = load_scenario(SCENARIOS / f"{name}.yaml", overrides)
    filtered, _, setup = simulate_scenario(scn, cbf=True)
    nominal, _, _ = simulate_scenario(scn, cbf=False)
    return {"scn": scn, "setup": setup, "filtered": filtered, "nominal": nominal}


@pytest.fixture(scope="module")
def two_link() -> dict:
    return _runs("two_link_singularity", ["simulation.duration=6.0"])


@pytest.fixture(scope="module")
def three_link() -> dict:
    return _runs("three_link_singularity", ["simulation.duration=6.0"])


@pytest.fixture(scope="module")
def panda() -> dict:
    return _runs("panda_singularities", ["simulation.duration=1.0"])


@pytest.fixture(scope="module")
def needle() -> dict:
    return _runs("needle_suture", ["simulation.duration=12.0"])


def _default_figures(run: dict) -> dict[str, Any]:
    """joints.png, barriers.png and task_path.png as write_default_plots builds them."""
    scn, setup = run["scn"], run["setup"]
    system = setup.system
    units = system.units()
    targets = np.array([w.target for w in scn.controller.waypoints])
    return {
        "joints": plots.joints_figure(run["nominal"], run["filtered"], system.state_names(), units),
        "barriers": plots.barriers_figure(
            run["nominal"],
            run["filtered"],
            setup.barriers,
            units,
            ("sqrt(eps)", float(np.sqrt(scn.barrier.eps))),
        ),
        "task_path": plots.task_path_figure(
            run["nominal"],
            run["filtered"],
            targets,
            system.task_names(),
            units,
            system.task_split()[0],
        ),
    }


# --- mjcbf run: the arms ----------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("which", ["two_link", "three_link", "panda"])
def test_arm_run_figures(which: str, request) -> None:
    run = request.getfixturevalue(which)
    figures = _default_figures(run)
    for fig in figures.values():
        check_figure(fig)

    joints = figures["joints"].axes
    assert joints[0].get_ylabel() == "joint angle [rad]"
    assert any(ax.get_ylabel() == "joint velocity u [rad/s]" for ax in joints)
    names = run["setup"].system.state_names()
    assert _legend_texts(joints[1]) == names  # one legend, one entry per joint

    task_path = figures["task_path"]
    path = task_path.axes[0]
    assert (path.get_xlabel(), path.get_ylabel()) == ("x [m]", "y [m]")
    legend = path.get_legend() or task_path.legends[0]
    texts = {t.get_text() for t in legend.get_texts()}
    assert texts == {"without CBF", "with CBF", "start", "targets"}
    views = [(ax.get_xlabel(), ax.get_ylabel()) for ax in task_path.axes]
    if which == "panda":  # a spatial task: its vertical motion in two more views
        assert views == [("x [m]", "y [m]"), ("x [m]", "z [m]"), ("y [m]", "z [m]")]
    else:
        assert views == [("x [m]", "y [m]")]
    for ax in task_path.axes:  # both runs in every view, in the runs' styles
        styles = {ln.get_label(): (ln.get_color(), ln.get_linestyle()) for ln in ax.lines}
        assert styles["without CBF"] == ("tab:red", "--")
        assert styles["with CBF"] == ("tab:blue", "-")

    sigma, *groups = figures["barriers"].axes
    assert sigma.get_ylabel().startswith("sigma_min(phi) [m/rad")
    assert sigma.get_yscale() == "log"
    eigen = groups[0]
    # lambda_1 keeps its own readable scale however large lambda_2.. are: a log axis, and
    # every eigenvalue named on it
    assert eigen.get_yscale() == "log"
    n_eig = run["setup"].barriers[0].n_rows  # two_link: the paper's analytic lambda_1 alone
    assert [t.get_text() for t in eigen.texts] == [f"lambda_{i + 1}" for i in range(n_eig)]
    assert eigen.get_ylabel().startswith("lambda_i [(m/rad)^2")
    # colours mean the run in every panel
    for ax in (sigma, *groups):
        colours = {ln.get_label(): ln.get_color() for ln in ax.lines}
        assert colours.get("without CBF") == "tab:red" and colours.get("with CBF") == "tab:blue"
    if which == "panda":  # the joint-range rows: their own panel, in rad
        assert len(groups) == 2 and groups[1].get_ylabel() == "min_k h_k [rad]"


@pytest.mark.slow
def test_three_link_eigenvalues_apart(three_link) -> None:
    """The issue's three-link barriers.png: lambda_1 (~1e-2) squashed under lambda_2 (~8)."""
    fig = _default_figures(three_link)["barriers"]
    eigen = fig.axes[1]
    lo, hi = eigen.get_ylim()
    lam = three_link["filtered"].h + three_link["scn"].barrier.eps
    assert lo <= lam[:, 0].min() and lam[:, 1].max() <= hi
    # on the log axis both take a fair share of the height: at least a decade apart is visible
    assert np.log10(hi / lo) >= 1.0


# --- mjcbf run: the needle --------------------------------------------------------------------
@pytest.mark.slow
def test_needle_run_figures(needle) -> None:
    scn, setup = needle["scn"], needle["setup"]
    nominal, filtered = needle["nominal"], needle["filtered"]
    units = setup.system.units()
    barriers = plots.barriers_figure(
        nominal, filtered, setup.barriers, units, ("map threshold", map_threshold(scn))
    )
    check_figure(barriers)
    sigma, distance = barriers.axes
    assert sigma.get_ylabel() == "sigma_min(phi) [(m/s)/A]"
    # the issue: 8 legend entries (4 obstacle rows x 2 runs) for one drawn curve per run
    assert _legend_texts(distance) == ["without CBF", "with CBF"]
    assert distance.get_ylabel() == "min_k h_k [1]"

    signals = needle_signals_figure(nominal, filtered, map_threshold(scn), 4.0)
    check_figure(signals)
    assert signals.axes[-1].get_ylabel() == "sigma_min(V) [(m/s)/A]"
    run_colours = {"tab:red", "tab:blue"}
    for ax in signals.axes[1:3]:  # each run's coil currents, titled by the run
        coils = [ln for ln in ax.lines if ln.get_label().startswith("coil")]
        assert len(coils) == 4 and not {ln.get_color() for ln in coils} & run_colours
    assert [ax.get_title() for ax in signals.axes[1:3]] == [
        "coil currents, without CBF",
        "coil currents, with CBF",
    ]

    points = scn.controller.reference.build().sample()
    snapshots = snapshots_figure(filtered, points, scn.system.workspace_radius, nominal=nominal)
    check_figure(snapshots)
    texts = [t.get_text() for t in snapshots.legends[0].get_texts()]
    assert {"start", "needle and path, without CBF", "needle and path, with CBF"} <= set(texts)

    both = singular_map_figure(scenario_singular_map(scn), filtered.x, nominal=nominal.x)
    check_figure(both)
    ax3 = both.axes[0]
    paths = {ln.get_label(): (ln.get_color(), ln.get_linestyle()) for ln in ax3.lines}
    assert paths == {"without CBF": ("tab:red", "--"), "with CBF": ("tab:blue", "-")}

    smap = scenario_singular_map(scn)
    trajectory = singular_map_figure(smap, filtered.x, filtered.t)
    check_figure(trajectory)
    ax = next(a for a in trajectory.axes if hasattr(a, "zaxis"))
    assert ax.zaxis.label.get_text() == "theta [rad]"
    bars = [a for a in trajectory.axes if hasattr(a, "_colorbar")]
    assert len(bars) == 1 and bars[0].get_ylabel() == "time [s]"
    singular_set, path = ax.collections[0], ax.collections[1]
    assert singular_set.get_array() is None  # one solid colour: no colour map to clash with
    ramp = path.get_cmap()(np.linspace(0.0, 1.0, 64))[:, :3]
    solid = singular_set.get_facecolor()[0, :3]
    assert np.linalg.norm(ramp - solid, axis=1).min() > 0.25  # the path never takes its colour
    assert (ramp @ [0.299, 0.587, 0.114]).max() < 0.85  # nor a colour too pale to see on white
    assert {"start", "end"} <= set(_legend_texts(ax))
    assert len(singular_set.get_facecolor()) == 1 and singular_set.get_alpha() >= 0.7

    alone = singular_map_figure(smap)  # mjcbf map: coloured by sigma_min, its one colour bar
    check_figure(alone)
    bars = [a for a in alone.axes if hasattr(a, "_colorbar")]
    assert len(bars) == 1 and bars[0].get_ylabel() == "sigma_min [(m/s)/A]"


# --- mjcbf compare ----------------------------------------------------------------------------
@pytest.mark.slow
def test_comparison_figure() -> None:
    scn = load_scenario(SCENARIOS / "ur_singularities.yaml", ["simulation.duration=4.5"])
    result = compare_scenario(scn)
    fig = comparison_figure(result)
    check_figure(fig)
    sigma, position, orientation, bars = fig.axes
    assert sigma.get_ylabel() == "sigma_min(phi) [m/rad, rad/rad]"
    assert (position.get_ylabel(), orientation.get_ylabel()) == (
        "position error norm [m]",
        "orientation error norm [rad]",
    )
    assert bars.get_ylabel() == "max |u_j| [rad/s]"
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    # on this square 6x6 task the null-space motion is the pseudo-inverse: the legend says so,
    # and pinv is drawn wide and pale beneath it
    assert "null-space manipulability gradient (= pinv)" in texts
    pinv, nullspace = sigma.lines[0], sigma.lines[3]
    np.testing.assert_allclose(nullspace.get_ydata(), pinv.get_ydata(), rtol=1e-9, atol=1e-12)
    assert pinv.get_linewidth() > 2 * nullspace.get_linewidth() and pinv.get_alpha() < 0.5
    bar_colours = {tuple(p.get_facecolor()) for p in bars.patches}
    assert len(bar_colours) == len(result["methods"])  # each method its legend colour


# --- mjcbf sweep ------------------------------------------------------------------------------
@pytest.mark.slow
def test_sweep_figures(tmp_path) -> None:
    spec = yaml.safe_load((ROOT / "sweeps" / "two_link_random.yaml").read_text())
    spec["base"] = str(SCENARIOS / "two_link_singularity.yaml")
    spec["random"]["samples"] = 5
    spec["set"] = {"simulation.duration": 6.0}
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    sweep = load_sweep(path)
    records = {
        r.id: execute_run(
            {
                "id": r.id,
                "index": r.index,
                "base": str(sweep.base),
                "overrides": r.overrides,
                "cbf": sweep.cbf,
            }  # fmt: skip
        )
        for r in sweep.runs
    }
    columns, rows = build_table(sweep, records)
    units = scenario_units(load_scenario(sweep.base, sweep.runs[0].overrides))
    figures = sweep_figures(sweep, columns, rows, units)
    assert list(figures) == ["spike_ratio.png", "min_barrier.png", "task_error.png"]
    for fig in figures.values():
        check_figure(fig)
    spike = figures["spike_ratio.png"].axes[0]
    _count_ticks_are_integers(spike)
    for ax in figures["task_error.png"].axes:
        _count_ticks_are_integers(ax)
        assert ax.get_xlabel().endswith("_task_error [m]")  # not '[task units]'
    labels = [ax.get_xlabel() for ax in figures["min_barrier.png"].axes if ax.axison]
    assert labels == ["q1 [rad]", "q2 [rad]", "r [m]", "phi [rad]"]
    assert figures["min_barrier.png"].axes[0].get_ylabel().endswith("[(m/rad)^2]")


def test_sweep_units_must_name_swept_values(tmp_path) -> None:
    from mjcbf.exceptions import ScenarioError

    spec = yaml.safe_load((ROOT / "sweeps" / "two_link_random.yaml").read_text())
    spec["base"] = str(SCENARIOS / "two_link_singularity.yaml")
    spec["units"] = {"q3": "rad"}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    with pytest.raises(ScenarioError, match=r"units\.q3: is not a swept value"):
        load_sweep(path)
