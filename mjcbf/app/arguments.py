"""Command-line arguments several commands share (their names are a public interface)."""

from __future__ import annotations

from typing import Any


def add_set_argument(parser: Any, example: str = "barrier.eps=0.02") -> None:
    """``--set KEY=VALUE`` (repeatable) into ``args.overrides``: scenario keys overridden as
    ``load_scenario(path, overrides)`` reads them."""
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"override a scenario key, e.g. --set {example} (repeatable)",
    )
