"""Figures that compare: both runs drawn in the runs' styles (without CBF dashed red, with CBF
solid blue, named in the legend) or one run named in the title, and one current colour scale
for both panels of a needle video. Synthetic rollouts: no simulation, no map, no rendering."""

from __future__ import annotations

import numpy as np
from test_figures import check_figure

from mjcbf.app import plots
from mjcbf.app.presenters.needle.figures import needle_signals_figure, snapshots_figure
from mjcbf.app.presenters.needle.video import shared_current_scale
from mjcbf.sim.rollout import Rollout
from mjcbf.systems.units import SignalUnits


def _needle_run(peak: float, seed: int) -> Rollout:
    """A needle-shaped rollout (x, y, theta; four coils) whose currents reach ``peak`` [A]."""
    r = Rollout.allocate(200, 3, 4, 3, ["obstacle 1"], 3, 0.01)
    s = np.linspace(0, 1, 200)
    r.z[:] = np.column_stack([0.01 * s - 0.005, 0.003 * np.sin(6 * s), np.pi / 2 + 0.1 * s])
    r.z_ref[:] = r.z + 1e-4
    r.x[:] = r.z
    r.u[:] = np.random.default_rng(seed).uniform(-0.3, 0.3, (200, 4))
    r.u[100, 1] = peak
    r.sigma_min[:] = 2e-3
    r.h[:] = 0.01
    return r


def _styles(ax) -> dict[str, tuple[str, str]]:
    return {ln.get_label(): (ln.get_color(), ln.get_linestyle()) for ln in ax.lines}


def test_needle_signals_draw_both_runs_currents() -> None:
    nominal, filtered = _needle_run(9.6, 0), _needle_run(0.59, 1)
    fig = needle_signals_figure(nominal, filtered, 1e-3, 4.0)
    check_figure(fig)
    peak, coils_nominal, coils_filtered = fig.axes[:3]
    styles = _styles(peak)  # the headline contrast: both runs' largest current, in the legend
    assert styles["without CBF: max 9.6 A"] == ("tab:red", "--")
    assert styles["with CBF: max 0.59 A"] == ("tab:blue", "-")
    assert coils_nominal.get_title() == "coil currents, without CBF"
    assert coils_filtered.get_title() == "coil currents, with CBF"
    assert coils_nominal.get_ylim() == coils_filtered.get_ylim()  # one current axis
    coils = [ln for ln in coils_nominal.lines if ln.get_label().startswith("coil")]
    assert {ln.get_linestyle() for ln in coils} == {"--"}


def test_needle_snapshots_draw_both_runs_or_name_the_one() -> None:
    nominal, filtered = _needle_run(9.6, 0), _needle_run(0.59, 1)
    path = np.array([[-0.005, 0.0], [0.005, 0.0]])
    both = snapshots_figure(filtered, path, 0.0175, nominal=nominal)
    check_figure(both)
    labels = [t.get_text() for t in both.legends[0].get_texts()]
    assert {"needle and path, without CBF", "needle and path, with CBF"} <= set(labels)
    for ax in both.axes:
        colours = {(ln.get_color(), ln.get_linestyle()) for ln in ax.lines if ax.axison}
        assert not ax.axison or {("tab:red", "--"), ("tab:blue", "-")} <= colours
    alone = snapshots_figure(nominal, path, 0.0175, label="without CBF")
    assert "without CBF" in alone._suptitle.get_text()


def test_needle_video_panels_share_one_current_scale() -> None:
    nominal, filtered = _needle_run(9.6, 0), _needle_run(0.59, 1)
    assert shared_current_scale([nominal, filtered]) == 9.6  # not 0.59 for the filtered panel
    assert shared_current_scale([filtered]) == 0.59


def test_joints_figure_names_and_styles_each_run() -> None:
    runs = []
    for seed in (0, 1):
        r = Rollout.allocate(50, 2, 2, 2, ["lambda_1"], 2, 0.01)
        r.x[:] = np.random.default_rng(seed).normal(size=(50, 2))
        r.u[:] = r.x
        runs.append(r)
    units = SignalUnits(("rad",) * 2, ("rad/s",) * 2, ("m",) * 2, "m/rad")
    fig = plots.joints_figure(runs[0], runs[1], ["shoulder", "elbow"], units)
    check_figure(fig)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == ["without CBF (dashed)", "with CBF (solid)"]
    assert {ln.get_linestyle() for ln in fig.axes[0].lines} == {"--"}
    assert {ln.get_linestyle() for ln in fig.axes[1].lines} == {"-"}
