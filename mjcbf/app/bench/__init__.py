"""``mjcbf bench``: timings of the filter's pieces, the QP solvers on recorded QPs, whole runs
and rendering. One module per concern: ``timing``, ``qp_replay``, ``pieces``, ``runs``,
``report``, ``command``."""

from mjcbf.app.bench.command import add_parser, benchmark, default_scenarios, run_bench

__all__ = ["add_parser", "benchmark", "default_scenarios", "run_bench"]
