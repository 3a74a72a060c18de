"""Where a sweep's trials run: a local process pool (the default) or the tasks of an existing Ray cluster.
Both yield each trial's row as it finishes; the rows are the same, whichever ran them."""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import socket
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from upright.errors import UprightError
from upright.sweep.trial import Trial, run_trial

# One BLAS thread per trial: a sweep's parallelism is its processes, and threads would fight over the cores.
SINGLE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
}


def _ignore_interrupts() -> None:
    """A worker leaves Ctrl-C to the sweep, which keeps the finished rows and cancels the rest."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_on_pool(scenario: str, data: dict[str, Any], trials: Sequence[Trial], workers: int) -> Iterator[dict[str, Any]]:
    """Run ``trials`` on ``workers`` fresh processes (spawned, one trial each at a time); yield rows as they
    finish. Closing the iterator early (Ctrl-C) cancels the trials not started."""
    os.environ.update(SINGLE_THREAD_ENV)  # inherited by the spawned workers before they import numpy
    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_interrupts
    )
    try:
        pending: set[Future[dict[str, Any]]] = {pool.submit(run_trial, scenario, data, t) for t in trials}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                try:
                    yield future.result()
                except BrokenProcessPool:
                    raise UprightError(
                        "a worker process died (out of memory, or a crash in a native library); the finished "
                        "trials are kept and --resume runs the rest"
                    ) from None
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def connect_ray(address: str) -> None:
    """Connect to the Ray cluster at ``address`` (``host:port``, or ``auto``: the one this machine belongs to),
    or say in one line why not. A ``host:port`` nobody listens on is refused within 5 s (``ray.init`` itself
    would retry for minutes)."""
    try:
        import ray
    except ImportError:
        raise UprightError("--ray needs Ray: pip install 'upright[ray]'") from None
    host, _, port = address.rpartition(":")
    if address != "auto":
        if not host or not port.isdigit():
            raise UprightError(f"--ray {address}: expected HOST:PORT of the cluster's head, or auto")
        try:
            socket.create_connection((host, int(port)), timeout=5.0).close()
        except OSError as exc:
            raise UprightError(f"--ray {address}: no Ray head answers there ({exc.strerror or exc})") from None
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        ray.init(
            address=address,
            runtime_env={"env_vars": dict(SINGLE_THREAD_ENV)},
            log_to_driver=False,
            logging_level=logging.ERROR,
        )
    except (ConnectionError, ValueError, RuntimeError) as exc:
        raise UprightError(f"--ray {address}: cannot connect to a Ray cluster ({str(exc).splitlines()[0]})") from None


def run_on_ray(scenario: str, data: dict[str, Any], trials: Sequence[Trial]) -> Iterator[dict[str, Any]]:
    """Run ``trials`` as Ray tasks (one CPU each) on the cluster `connect_ray` joined; yield rows as they
    finish. Every node needs `upright` installed (``pip install upright[ray]``)."""
    import ray

    remote = ray.remote(num_cpus=1, max_retries=1)(run_trial)
    shared = ray.put(data)
    pending = [remote.remote(scenario, shared, t) for t in trials]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        ray.shutdown()
