"""A pool of spawned worker processes, one core each: the leaderboard's sections and the stored
frontiers' runs fly in it."""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

#: Threads per worker process: the workers are the parallelism (one core each).
WORKER_THREADS = {"OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


#: How often a worker checks that the process that started it is still there [s].
PARENT_POLL_S = 0.5


def _exit_with_parent(parent_pid: int) -> None:
    """A worker's initializer: end the worker once its parent is gone. A parent killed outright
    (SIGTERM, SIGKILL) runs no shutdown, and its workers would fly on, orphans, at full load."""
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


@contextmanager
def spawned_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A ``ProcessPoolExecutor`` of ``workers`` spawned processes (no fork of a process with
    threads), each started with :data:`WORKER_THREADS` and ending when this process ends, however
    it ends; this process's environment is as it was once the pool is shut down."""
    import multiprocessing

    saved = {k: os.environ.get(k) for k in WORKER_THREADS}
    os.environ.update(WORKER_THREADS)  # the spawned workers read them at start
    try:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            max_workers=workers,
            mp_context=context,
            initializer=_exit_with_parent,
            initargs=(os.getpid(),),
        ) as pool:
            yield pool
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


__all__ = ["WORKER_THREADS", "spawned_pool"]
