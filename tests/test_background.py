"""mjcbf.app.background: a function run in a forked process, its answer or its exception."""

from __future__ import annotations

import os
import time

import pytest

from mjcbf.app.background import Background, can_fork


def _slow_pid() -> int:
    time.sleep(0.05)
    return os.getpid()


def _fails() -> None:
    raise ValueError("no such key")


def test_the_answer_comes_back_from_another_process_or_from_here(monkeypatch) -> None:
    job = Background(_slow_pid)
    pid = job.result()
    assert pid != os.getpid() if can_fork() else pid == os.getpid()
    monkeypatch.setenv("MJCBF_BACKGROUND", "0")  # one after the other: here, when asked
    assert not can_fork()
    assert Background(_slow_pid).result() == os.getpid()


def test_its_exception_is_raised_here_and_a_cancelled_job_gives_nothing() -> None:
    with pytest.raises(ValueError, match="no such key"):
        Background(_fails).result()
    job = Background(lambda: time.sleep(30))
    job.cancel()  # killed at once, not waited for
    with pytest.raises(RuntimeError):
        job.result()
