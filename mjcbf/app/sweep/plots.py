"""Summary figures of a sweep, from its table (and the units of its base scenario)."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjcbf.app.plots import RUN_STYLES, add_legend, axis_label, new_figure, save_figure
from mjcbf.app.sweep.plan import Sweep
from mjcbf.systems.units import joined

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from mjcbf.scenario.model import Scenario

#: the runs' colours of mjcbf.app.plots, by the sweep's names for them
WITH, NOMINAL = RUN_STYLES["with CBF"]["color"], RUN_STYLES["without CBF"]["color"]


@dataclass(frozen=True)
class SweepUnits:
    """Units of a sweep's columns (None: not known)."""

    task: str | None = None  # of rms_task_error, final_task_error ('m, rad': one norm of both)
    barrier: str | None = None  # of min_barrier


def scenario_units(scn: Scenario) -> SweepUnits:
    """The task's and the barriers' units, from a system and barriers built for ``scn``."""
    from mjcbf.scenario.build import build

    setup = build(scn, cbf=False, log=io.StringIO())  # the messages were printed by the runs
    units = setup.system.units()
    if units is None:
        return SweepUnits()
    barrier = [b.display(units).unit for b in setup.barriers]
    return SweepUnits(
        task=joined(units.task),
        barrier=joined(u for u in barrier if u) if all(barrier) and barrier else None,
    )


def _integer_counts(ax: Axes) -> None:
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))


def _plain_log_ticks(axis: Any) -> None:
    """Log-axis ticks at 1, 2 and 5 per decade written as plain numbers, minor ticks unlabelled:
    matplotlib labels minor ticks where the range spans less than a decade, and their labels
    run into each other."""
    from matplotlib.ticker import LogLocator, NullFormatter, StrMethodFormatter

    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(StrMethodFormatter("{x:g}"))
    axis.set_minor_formatter(NullFormatter())


def sweep_figures(
    sweep: Sweep, columns: list[str], rows: list[dict], units: SweepUnits | None = None
) -> dict[str, Figure]:
    """spike_ratio.png (with the barrier), min_barrier.png (against the swept values) and
    task_error.png, by file name."""
    units = units or SweepUnits()

    def col(name: str) -> np.ndarray:
        return np.array(
            [
                r.get(name) if isinstance(r.get(name), int | float) else np.nan
                for r in rows
            ],
            dtype=float,
        )  # fmt: skip

    figures: dict[str, Figure] = {}
    if sweep.cbf:
        s = col("spike_ratio")
        s = s[np.isfinite(s) & (s > 0)]
        if s.size:
            fig, ax = new_figure(figsize=(6.5, 4))
            if s.max() > s.min() * (1 + 1e-6):  # log bins need distinct ends
                ax.hist(s, bins=np.geomspace(s.min(), s.max(), 30), color=WITH)
                ax.set_xscale("log")
                _plain_log_ticks(ax.xaxis)
            else:  # one value (to 1e-6): one bar around it
                ax.hist(s, bins=1, range=(0.5 * s.min(), 1.5 * s.min()), color=WITH)
            ax.set_xlabel("spike ratio [1]: peak |u| without / with the barrier")
            ax.set_ylabel("runs [count]")
            _integer_counts(ax)
            ax.set_title(f"{sweep.name}: spike ratio ({s.size} runs)", fontsize=10)
            figures["spike_ratio.png"] = fig

    against = (
        sweep.plot_against
        or [
            c
            for c in sweep.value_columns
            if np.isfinite(col(c)).all() and np.unique(col(c)).size > 1
        ][:6]
    )
    if against:
        n = len(against)
        ncol = min(3, n)
        nrow = math.ceil(n / ncol)
        fig, axes = new_figure(nrow, ncol, figsize=(4.6 * ncol, 3.6 * nrow + 0.5), squeeze=False)
        for ax, c in zip(axes.flat, against, strict=False):
            x = col(c)
            if sweep.cbf:
                ax.scatter(x, col("min_barrier"), s=9, label="with barrier", color=WITH)
            ax.scatter(x, col("nominal_min_barrier"), s=9, label="nominal", color=NOMINAL)
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_xlabel(axis_label(c, sweep.units.get(c)))
            ax.set_ylabel(axis_label("min barrier h over the run", units.barrier))
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        add_legend(axes.flat[0])
        fig.suptitle(f"{sweep.name}: barrier margin against the swept values")
        figures["min_barrier.png"] = fig

    errs = [(c, c.removeprefix("nominal_")) for c in ("rms_task_error", "final_task_error")]
    fig, axes = new_figure(1, 2, figsize=(10, 4))
    mixed = units.task is not None and "," in units.task
    for ax, (c, label) in zip(axes, errs, strict=True):
        series = [("with barrier", col(c), WITH), ("nominal", col(f"nominal_{c}"), NOMINAL)]
        series = [(n, v[np.isfinite(v)], k) for n, v, k in series if np.isfinite(v).any()]
        if sweep.cbf is False:
            series = [s for s in series if s[0] == "nominal"]
        if series:
            ax.hist(
                [v for _, v, _ in series],
                bins=30,
                label=[n for n, _, _ in series],
                color=[k for _, _, k in series],
            )
            add_legend(ax)
        ax.set_xlabel(axis_label(label + (" (one norm)" if mixed else ""), units.task))
        ax.set_ylabel("runs [count]")
        _integer_counts(ax)
    fig.suptitle(f"{sweep.name}: tracking error distribution")
    figures["task_error.png"] = fig
    return figures


def write_plots(
    sweep: Sweep,
    columns: list[str],
    rows: list[dict],
    out_dir: Path,
    units: SweepUnits | None = None,
) -> list[Path]:
    """Write :func:`sweep_figures` into ``out_dir``; returns the paths."""
    files = []
    for name, fig in sweep_figures(sweep, columns, rows, units).items():
        save_figure(fig, out_dir / name, dpi=110)
        files.append(out_dir / name)
    return files
