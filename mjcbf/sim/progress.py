"""Progress lines for long work (maps, videos, sweeps) on stderr."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO


def text_progress(label: str, stream: TextIO | None = None) -> Callable[[float], None]:
    """A one-line progress indicator on stderr: '[label]  42%  1.2 s elapsed, ~1.6 s left'.

    On a terminal one line is updated in place; in a log a line is written every 10 %.
    """
    out = stream or sys.stderr
    last = [-1]
    tty = bool(getattr(out, "isatty", lambda: False)())
    t0 = time.perf_counter()

    def report(fraction: float) -> None:
        pct = int(fraction * 100)
        step = 1 if tty else 10
        if pct // step != last[0] // step or (pct >= 100 and last[0] < 100):
            last[0] = pct
            elapsed = time.perf_counter() - t0
            eta = elapsed * (1 - fraction) / fraction if fraction > 0 else 0.0
            text = f"[{label}] {pct:3d}%  {elapsed:5.1f} s elapsed, ~{eta:4.1f} s left"
            if tty:
                out.write(f"\r{text}" + ("\n" if pct >= 100 else ""))
            else:
                out.write(text + "\n")
            out.flush()

    return report
