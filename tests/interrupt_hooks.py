"""Run ``mjcbf`` with a signal sent at a named point of the run (tests only).

    python tests/interrupt_hooks.py WHERE HOW -- ARGS...

WHERE: ``startup`` (while mujoco is imported), ``step:N`` (before the filtered run's control
step N), ``nominal:N`` (the nominal run, simulated in a forked process beside the filtered
one, holds before its step N until mjcbf, done with the filtered run and waiting for it, gets
the signal and passes it on), ``save`` (while the filtered run's rollout.npz is
written; the nominal run's is the first), ``plots``
(before the barrier figure), ``frame:N`` (before video frame N is rendered), ``metrics`` (while
the filtered run's metrics.json is written). HOW: ``SIGINT``, ``SIGTERM``, or ``SIGINT-group``
(to the whole process group, as a terminal's Ctrl-C does: ffmpeg gets it too). Deterministic:
the signal lands where it is named, not after a sleep.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable
from functools import wraps
from typing import Any


def _fire(how: str) -> Callable[[], None]:
    sig = signal.SIGTERM if how == "SIGTERM" else signal.SIGINT
    target = os.getpid()  # mjcbf's process, also where a hook runs in a forked video renderer

    def fire() -> None:
        if how.endswith("-group"):
            os.killpg(os.getpgid(0), sig)
        else:
            os.kill(target, sig)

    return fire


def _wrap(owner: Any, name: str, before: Callable[..., None]) -> None:
    original = getattr(owner, name)

    @wraps(original)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        before(*args, **kwargs)
        return original(*args, **kwargs)

    setattr(owner, name, wrapper)


def install(where: str, fire: Callable[[], None]) -> None:
    kind, _, arg = where.partition(":")
    count = [0]
    main_pid = os.getpid()

    def nth(n: int) -> Callable[..., None]:
        def before(*args: Any, **kwargs: Any) -> None:
            count[0] += 1
            if count[0] == n:
                fire()

        return before

    if kind == "startup":
        import mjcbf.app.gl as gl

        _wrap(gl, "import_mujoco", lambda: fire())
    elif kind == "step":
        import mjcbf.sim.loop as loop

        def filtered_nth(n: int) -> Callable[..., None]:
            count_here = nth(n)

            def before(*args: Any, **kwargs: Any) -> None:
                if os.getpid() == main_pid:  # not the nominal run's process
                    count_here()

            return before

        _wrap(loop, "_step", filtered_nth(int(arg) + 1))
    elif kind == "nominal":
        import time

        import mjcbf.app.background as background
        import mjcbf.sim.loop as loop

        def hold(*args: Any, **kwargs: Any) -> None:
            if os.getpid() != main_pid:  # the nominal run's process
                count[0] += 1
                if count[0] == int(arg) + 1:
                    while True:  # until the Ctrl-C passed on by mjcbf
                        time.sleep(0.01)

        _wrap(loop, "_step", hold)
        _wrap(background.Background, "result", nth(1))  # mjcbf waits: the signal comes
    elif kind == "save":
        from mjcbf.sim.rollout import Rollout

        _wrap(Rollout, "save", nth(2))
    elif kind == "plots":
        import mjcbf.app.plots as plots

        _wrap(plots, "plot_barriers", nth(1))
    elif kind == "frame":
        from mjcbf.app.gl import OffscreenRenderer

        # read: once a frame, after its panels are drawn (render() reads through it too)
        _wrap(OffscreenRenderer, "read", nth(int(arg) + 1))
    elif kind == "metrics":
        import mjcbf.app.runner as runner

        def before(path: Any, data: dict) -> None:  # the filtered run's first, not the nominal's
            if data.get("cbf") and str(path).endswith("metrics.json") and not count[0]:
                count[0] += 1
                fire()

        _wrap(runner, "write_json", before)
    else:
        raise SystemExit(f"unknown hook {where!r}")


def main() -> int:
    where, how, sep, *argv = sys.argv[1:]
    assert sep == "--", "usage: interrupt_hooks.py WHERE HOW -- ARGS..."
    install(where, _fire(how))
    from mjcbf.app.cli import main as cli

    return cli(argv)


if __name__ == "__main__":
    sys.exit(main())
