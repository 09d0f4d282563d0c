"""Summary figures of a sweep, from its table alone."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from mjcbf.app.plots import new_figure, save_figure
from mjcbf.app.sweep.plan import Sweep


def write_plots(sweep: Sweep, columns: list[str], rows: list[dict], out_dir: Path) -> list[Path]:
    """spike_ratio.png, min_barrier.png (against the swept values) and task_error.png."""

    def col(name: str) -> np.ndarray:
        return np.array(
            [
                r.get(name) if isinstance(r.get(name), int | float) else np.nan
                for r in rows
            ],
            dtype=float,
        )  # fmt: skip

    def save(fig: Any, name: str) -> None:
        path = out_dir / name
        fig.tight_layout()
        save_figure(fig, path, dpi=110)
        files.append(path)

    files: list[Path] = []
    if sweep.cbf:
        s = col("spike_ratio")
        s = s[np.isfinite(s) & (s > 0)]
        if s.size:
            fig, ax = new_figure(figsize=(6, 4))
            if s.max() > s.min() * (1 + 1e-6):  # log bins need distinct ends
                ax.hist(s, bins=np.geomspace(s.min(), s.max(), 30), color="tab:blue")
                ax.set_xscale("log")
            else:  # one value (to 1e-6): one bar around it
                ax.hist(s, bins=1, range=(0.5 * s.min(), 1.5 * s.min()), color="tab:blue")
            ax.set_xlabel("spike ratio: peak |u| without / with the barrier")
            ax.set_ylabel("runs")
            ax.set_title(f"{sweep.name}: spike ratio ({s.size} runs)")
            save(fig, "spike_ratio.png")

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
        fig, axes = new_figure(nrow, ncol, figsize=(4.6 * ncol, 3.6 * nrow), squeeze=False)
        for ax, c in zip(axes.flat, against, strict=False):
            x = col(c)
            if sweep.cbf:
                ax.scatter(x, col("min_barrier"), s=9, label="with barrier", color="tab:blue")
            ax.scatter(x, col("nominal_min_barrier"), s=9, label="nominal", color="tab:red")
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_xlabel(c)
            ax.set_ylabel("min barrier h over the run")
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=8)
        fig.suptitle(f"{sweep.name}: barrier margin against the swept values")
        save(fig, "min_barrier.png")

    errs = [(c, c.removeprefix("nominal_")) for c in ("rms_task_error", "final_task_error")]
    fig, axes = new_figure(1, 2, figsize=(10, 4))
    for ax, (c, label) in zip(axes, errs, strict=True):
        series = [("with barrier", col(c)), ("nominal", col(f"nominal_{c}"))]
        series = [(n, v[np.isfinite(v)]) for n, v in series if np.isfinite(v).any()]
        if sweep.cbf is False:
            series = [s for s in series if s[0] == "nominal"]
        if series:
            ax.hist([v for _, v in series], bins=30, label=[n for n, _ in series])
            ax.legend(fontsize=8)
        ax.set_xlabel(f"{label} [task units]")
        ax.set_ylabel("runs")
    fig.suptitle(f"{sweep.name}: tracking error distribution")
    save(fig, "task_error.png")
    return files
