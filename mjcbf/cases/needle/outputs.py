"""The needle's outputs' former home: its figures are in mjcbf.cases.needle.figures, its video
in mjcbf.cases.needle.video (names kept here for scripts that imported them from this module)."""

from __future__ import annotations

from mjcbf.cases.needle.figures import NEEDLE_HALF_LENGTH, plot_needle_signals, plot_snapshots
from mjcbf.cases.needle.video import render_needle_video

__all__ = ["NEEDLE_HALF_LENGTH", "plot_needle_signals", "plot_snapshots", "render_needle_video"]
