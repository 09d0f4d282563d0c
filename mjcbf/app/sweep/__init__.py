"""Sweeps: one base scenario, many runs (grids and seeded random samples of scenario keys),
on a local process pool or a Ray cluster. One module per concern: ``plan`` (the sweep file),
``expressions`` (derived values), ``execute`` (one run), ``backends``, ``results`` (table and
summary), ``plots``, ``progress``, ``command`` (``mjcbf sweep``)."""

from mjcbf.app.sweep.command import add_parser, run_sweep
from mjcbf.app.sweep.execute import execute_run
from mjcbf.app.sweep.plan import RunSpec, Sweep, load_sweep

__all__ = ["RunSpec", "Sweep", "add_parser", "execute_run", "load_sweep", "run_sweep"]
