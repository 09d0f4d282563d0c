"""Run ``mjcbf sweep`` whose worker stops for good after N runs (tests only).

    python tests/sweep_hooks.py N -- sweep ARGS...

With one worker, exactly N runs are stored and the (N+1)-th never returns, so a test can kill
the sweep at a known point instead of racing it.
"""

from __future__ import annotations

import signal
import sys
from functools import partial

_done = 0  # runs finished in this worker process


def execute_then_stop(task: dict, stop_after: int) -> dict:
    global _done
    if _done >= stop_after:
        signal.pause()  # until the test kills the sweep
    from mjcbf.app.sweep.execute import execute_run

    _done += 1
    return execute_run(task)


def main() -> int:
    n, sep, *argv = sys.argv[1:]
    assert sep == "--", "usage: sweep_hooks.py N -- sweep ARGS..."
    import mjcbf.app.sweep.command as command

    command.execute_run = partial(execute_then_stop, stop_after=int(n))  # type: ignore[assignment]
    from mjcbf.app.cli import main as cli

    return cli(argv)


if __name__ == "__main__":
    sys.exit(main())
