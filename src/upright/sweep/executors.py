"""Where a sweep's trials run: a local process pool (the default) or the tasks of an existing Ray cluster.
Both yield each trial's row as it finishes; the rows are the same, whichever ran them."""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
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


def run_on_pool(scenario: str, trials: Sequence[Trial], workers: int) -> Iterator[dict[str, Any]]:
    """Run ``trials`` on ``workers`` fresh processes (spawned, one trial each at a time); yield rows as they
    finish. Closing the iterator early (Ctrl-C) cancels the trials not started."""
    os.environ.update(SINGLE_THREAD_ENV)  # inherited by the spawned workers before they import numpy
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        pending: set[Future[dict[str, Any]]] = {pool.submit(run_trial, scenario, t) for t in trials}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def run_on_ray(scenario: str, trials: Sequence[Trial], address: str) -> Iterator[dict[str, Any]]:
    """Run ``trials`` as Ray tasks (one CPU each) on the cluster at ``address`` (``auto``: the one this machine
    belongs to); yield rows as they finish. Every node needs `upright` installed (``pip install upright[ray]``)."""
    try:
        import ray
    except ImportError:
        raise UprightError("--ray needs Ray: pip install 'upright[ray]'") from None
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
    remote = ray.remote(num_cpus=1, max_retries=1)(run_trial)
    try:
        pending = [remote.remote(scenario, t) for t in trials]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        for ref in locals().get("pending", []):
            ray.cancel(ref, force=True)
        ray.shutdown()
