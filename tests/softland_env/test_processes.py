"""The spawned worker pool (softland_env.processes): its workers get one thread each, the caller's
environment is restored, and a worker ends when the process that started it is killed outright."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from softland_env.processes import WORKER_THREADS, spawned_pool


def _threads() -> dict[str, str | None]:
    return {k: os.environ.get(k) for k in WORKER_THREADS}


def test_workers_run_on_one_thread_and_the_environment_is_restored():
    before = {k: os.environ.get(k) for k in WORKER_THREADS}
    with spawned_pool(1) as pool:
        assert pool.submit(_threads).result() == WORKER_THREADS
    assert {k: os.environ.get(k) for k in WORKER_THREADS} == before


def _alive(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    if status.is_file():  # a zombie left for a parent that never reaps is dead too
        try:
            return "\nState:\tZ" not in status.read_text()
        except FileNotFoundError:
            return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_worker_ends_when_its_parent_is_killed(tmp_path):
    """SIGKILL to the process holding the pool runs no shutdown: the worker must notice."""
    (tmp_path / "sleeper.py").write_text(
        textwrap.dedent(
            """
            import os, time

            def sleep_long(path):
                with open(path, "w") as f:
                    f.write(str(os.getpid()))
                time.sleep(120)
            """
        )
    )
    pid_file = tmp_path / "worker.pid"
    script = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        from sleeper import sleep_long
        from softland_env.processes import spawned_pool

        if __name__ == "__main__":
            with spawned_pool(1) as pool:
                pool.submit(sleep_long, {str(pid_file)!r}).result()
        """
    )
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 60
        while not (pid_file.is_file() and pid_file.read_text()):
            assert time.monotonic() < deadline, "the worker never started"
            assert parent.poll() is None, "the parent ended early"
            time.sleep(0.1)
        worker = int(pid_file.read_text())
        assert _alive(worker)
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    deadline = time.monotonic() + 10
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(worker), "the worker outlived its parent"
