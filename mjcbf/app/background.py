"""One function run in a forked process while this one goes on: the nominal comparison run is
simulated beside the filtered one (each keeps one core busy; a run with the barrier took the
sum of both before).

Where processes cannot be forked, or only one processor is ours, the function runs in this
process when its result is asked for: the same answer, one after the other.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from typing import Any, Generic, TypeVar

from mjcbf.storage.io import checkpoint

T = TypeVar("T")

#: [s] how often the waiting parent looks for a Ctrl-C that came while it waited
POLL_S = 0.2


def can_fork() -> bool:
    """Whether a second process would run beside this one: fork exists and two processors
    are ours (``MJCBF_BACKGROUND=0`` says no)."""
    import multiprocessing

    if os.environ.get("MJCBF_BACKGROUND", "").strip() == "0":
        return False
    if "fork" not in multiprocessing.get_all_start_methods():
        return False
    try:
        return len(os.sched_getaffinity(0)) >= 2
    except AttributeError:  # no affinity on this platform
        return (os.cpu_count() or 1) >= 2


class Background(Generic[T]):
    """``fn()`` started now in a forked child; :meth:`result` returns its value (sent back
    pickled) or raises its exception. The child keeps this process's signal handlers, so
    :meth:`interrupt` (SIGINT) stops it as Ctrl-C would stop ``fn`` here; :meth:`cancel`
    kills it.

    Args:
        fn: What to compute; it must write nothing (a killed child leaves no file behind),
            and its value and exceptions must pickle. What ``fn`` changes in the child's
            memory is lost.
    """

    def __init__(self, fn: Callable[[], T]) -> None:
        self._fn: Callable[[], T] | None = fn
        self._proc: Any = None
        self._conn: Any = None
        if can_fork():
            import multiprocessing

            ctx = multiprocessing.get_context("fork")
            self._conn, child_end = ctx.Pipe(duplex=False)
            self._proc = ctx.Process(target=_child, args=(fn, child_end), daemon=True)
            self._proc.start()
            child_end.close()
            self._fn = None

    def result(self) -> T:
        """The value of ``fn()`` (waits for the child; runs it here where none was forked).

        Raises:
            Whatever ``fn`` raised; KeyboardInterrupt on Ctrl-C while waiting (the child
            goes on: :meth:`interrupt` or :meth:`cancel` it); RuntimeError when the child
            died without an answer.
        """
        if self._fn is not None:
            fn, self._fn = self._fn, None
            return fn()
        if self._proc is None:
            raise RuntimeError("the background result was already taken or cancelled")
        while not self._conn.poll(POLL_S):
            checkpoint()  # a Ctrl-C that came while we waited
            if not self._proc.is_alive() and not self._conn.poll(0):
                code = self._proc.exitcode
                self.cancel()
                raise RuntimeError(f"the background process died (exit code {code})")
        try:
            status, value = self._conn.recv()
        except EOFError:
            self.cancel()
            raise RuntimeError("the background process ended without an answer") from None
        self.cancel()
        if status == "error":
            raise value
        return value

    def interrupt(self) -> None:
        """Send the child SIGINT: ``fn`` sees a Ctrl-C (its answer is still to be taken)."""
        if self._proc is not None and self._proc.is_alive():
            os.kill(self._proc.pid, signal.SIGINT)

    def cancel(self) -> None:
        """Kill the child if it still runs (its answer is not wanted any more)."""
        if self._proc is not None:
            if self._proc.is_alive():
                self._proc.kill()
            self._proc.join()
            self._conn.close()
            self._proc = None
        self._fn = None


def _child(fn: Callable[[], Any], conn: Any) -> None:
    """The forked child: ``fn()``'s value or exception to ``conn``, then exit at once (no
    atexit handlers, no buffers of the parent flushed twice)."""
    try:
        try:
            conn.send(("ok", fn()))
        except BaseException as exc:  # reported to the parent, which raises it
            try:
                conn.send(("error", exc))
            except Exception:  # an exception that does not pickle: its words
                conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))
        conn.close()
    finally:
        os._exit(0)
