"""The sweep's progress line: '[name] [#####.....] 57/200  3.4 runs/s  ETA 0:42'."""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


class Progress:
    """'[name] [#####.....] 57/200  3.4 runs/s  ETA 0:42' on stderr (in place on a terminal)."""

    def __init__(self, name: str, total: int, done: int, stream: TextIO | None = None) -> None:
        self.name, self.total, self.start_done = name, total, done
        self.done = done
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last_write = -math.inf
        self.t_first: float | None = None
        self.last_decile = -1
        self.width = 0

    def line(self) -> str:
        n = 30
        filled = int(n * self.done / self.total) if self.total else n
        now = time.perf_counter()
        elapsed = now - self.t0
        ran = self.done - self.start_done
        # Throughput from the first finished run on: start-up (workers, Ray) is not the rate.
        if ran >= 2 and self.t_first is not None and now > self.t_first:
            rate = (ran - 1) / (now - self.t_first)
        else:
            rate = ran / elapsed if elapsed > 0 and ran else 0.0
        left = self.total - self.done
        eta = _clock(left / rate) if rate > 0 else ("0:00" if not left else "--:--")
        skipped = f" ({self.start_done} kept)" if self.start_done else ""
        return (
            f"[{self.name}] [{'#' * filled}{'.' * (n - filled)}] {self.done}/{self.total}"
            f"{skipped}  {rate:.2f} runs/s  elapsed {_clock(elapsed)}  ETA {eta}"
        )

    def update(self, done: int, force: bool = False) -> None:
        now = time.perf_counter()
        if done > self.start_done and self.t_first is None:
            self.t_first = now
        self.done = done
        if self.tty:
            if force or now - self.last_write >= 0.1 or done == self.total:
                text = self.line()
                pad = max(0, self.width - len(text))
                self.stream.write("\r" + text + " " * pad)
                self.width = len(text)
                self.stream.flush()
                self.last_write = now
        else:  # a log: one line per 10 %
            decile = int(10 * done / self.total) if self.total else 10
            if force or decile != self.last_decile:
                self.last_decile = decile
                self.stream.write(self.line() + "\n")
                self.stream.flush()

    def message(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r" + " " * self.width + "\r")
        self.stream.write(text + "\n")
        self.update(self.done, force=True)

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
