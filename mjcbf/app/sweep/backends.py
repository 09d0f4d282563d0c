"""Backends that map ``execute_run`` over a sweep's tasks, yielding records as they finish:
a local process pool (spawned interpreters) or a Ray cluster."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from typing import Any

from mjcbf.exceptions import ScenarioError

# Workers run one simulation each: no BLAS thread pools competing for the cores.
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _worker_init(driver_pid: int) -> None:
    """A pool worker: Ctrl-C is the driver's; exit if the driver dies."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle

    def watch() -> None:  # a driver killed outright (kill -9) must not leave workers behind
        while os.getppid() == driver_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


class ProcessBackend:
    name = "process"

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def map(self, fn: Callable[[dict], dict], tasks: list[dict]) -> Iterator[dict]:
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        pool = ProcessPoolExecutor(
            max_workers=min(self.workers, len(tasks)),
            mp_context=mp.get_context("spawn"),  # fresh interpreters, like Ray's workers
            initializer=_worker_init,
            initargs=(os.getpid(),),
        )
        saved = {k: os.environ.get(k) for k in THREAD_ENV}
        os.environ.update(THREAD_ENV)  # inherited by the workers, started by the first submit
        try:
            pending = {pool.submit(fn, task) for task in tasks}
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        ok = False
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()  # BrokenProcessPool if a worker died
            ok = True
        finally:
            if not ok:  # interrupted or broken: stop the runs in flight now
                for future in pending:
                    future.cancel()
                procs = getattr(pool, "_processes", None) or {}  # no public way in 3.11
                for proc in list(procs.values()):
                    proc.terminate()
            pool.shutdown(wait=True, cancel_futures=True)


class RayBackend:
    name = "ray"

    def __init__(self, workers: int, address: str | None, explicit_workers: bool = True) -> None:
        try:
            import ray
        except ImportError:
            raise ScenarioError(
                "--backend: ray is not installed (pip install 'mjcbf[ray]')"
            ) from None
        self.ray, self.workers, self.address = ray, workers, address
        self.explicit_workers = explicit_workers

    def map(self, fn: Callable[[dict], dict], tasks: list[dict]) -> Iterator[dict]:
        import logging

        ray = self.ray
        started = not ray.is_initialized()
        if started:
            env = dict(THREAD_ENV)
            options: dict[str, Any] = {}
            if self.address is None:  # a local instance: sized for this machine
                options = {"num_cpus": self.workers, "object_store_memory": 200 * 1024**2}
                for k in ("MJCBF_CACHE_DIR", "MUJOCO_GL", "XDG_CACHE_HOME"):
                    if k in os.environ:
                        env[k] = os.environ[k]
            ray.init(
                address=self.address,
                include_dashboard=False,
                log_to_driver=False,
                logging_level=logging.ERROR,
                runtime_env={"env_vars": env},
                **options,
            )
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        slots = self.workers
        if self.address is not None and not self.explicit_workers:
            slots = int(ray.cluster_resources().get("CPU", slots))  # the cluster's cores
        window = max(4, 4 * slots)  # runs in flight
        queue = list(tasks)
        pending: list = []
        try:
            while queue or pending:
                while queue and len(pending) < window:
                    pending.append(remote.remote(queue.pop(0)))
                ready, pending = ray.wait(pending, num_returns=1)
                yield ray.get(ready[0])
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
            if started:
                ray.shutdown()
