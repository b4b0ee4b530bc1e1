"""Where many independent simulations run: this machine's cores, or a Dask cluster.

Every many-condition job (a sweep's runs, a sensitivity study's samples) is a list of
picklable jobs and a module-level function of one job. :func:`choose_executor` returns what runs
them: local processes (the default), or a Dask ``distributed`` scheduler when an address
is given (``--scheduler`` or ``MICROWALK_SCHEDULER``). Either yields the results in job
order as they become available, so a progress bar advances and an interrupted study keeps
every result before the first unfinished one. The simulations are deterministic, so both
give the same numbers.

On a cluster the jobs travel in chunks (several per worker), so that each worker process
loads numba's compiled kernels once and spends its time simulating; the workers need this
package installed (``pip install microwalk_ros[cluster]``) and read numba's cache as any
process does.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterator, Sequence

SCHEDULER_ENV = "MICROWALK_SCHEDULER"


class ExecutorError(RuntimeError):
    """A scheduler that cannot be reached or used, said in one line."""


class LocalExecutor:
    """This machine's cores: forked worker processes (one job each at a time), or in-process for one."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, workers or os.cpu_count() or 1)

    def describe(self) -> str:
        return f"{self.workers} local process{'es' if self.workers > 1 else ''}"

    def imap(self, fn: Callable, jobs: Sequence) -> Iterator:
        if self.workers > 1 and len(jobs) > 1:
            # forked: workers start at once, from any __main__ (a script on stdin, a notebook)
            with mp.get_context("fork").Pool(min(self.workers, len(jobs))) as pool:
                yield from pool.imap(fn, jobs, chunksize=1)
        else:
            for job in jobs:
                yield fn(job)

    def close(self) -> None:
        pass


def _run_chunk(fn: Callable, chunk: list) -> list:
    return [fn(job) for job in chunk]


class DaskExecutor:
    """A Dask distributed scheduler at ``address`` (``tcp://host:8786``), or a ``Client`` given."""

    def __init__(
        self, address: str | None = None, client=None, chunks_per_worker: int = 4, timeout_s: float = 20.0
    ) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise ExecutorError(
                "a Dask scheduler needs dask.distributed: pip install 'microwalk_ros[cluster]'"
            ) from None
        self._own = client is None
        try:
            self.client = client or Client(address, timeout=f"{timeout_s}s")
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        self.chunks_per_worker = chunks_per_worker

    def n_workers(self) -> int:
        return max(1, len(self.client.scheduler_info().get("workers", {})))

    def describe(self) -> str:
        return f"the Dask cluster at {self.client.scheduler.address} ({self.n_workers()} workers)"

    def imap(self, fn: Callable, jobs: Sequence) -> Iterator:
        from distributed import as_completed

        jobs = list(jobs)
        if not jobs:
            return
        size = max(1, -(-len(jobs) // (self.chunks_per_worker * self.n_workers())))
        chunks = [jobs[i : i + size] for i in range(0, len(jobs), size)]
        futures = self.client.map(_run_chunk, [fn] * len(chunks), chunks, pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        done: dict[int, list] = {}
        next_chunk = 0
        try:
            for future in as_completed(futures):
                done[index[future.key]] = future.result()
                while next_chunk in done:  # in job order
                    yield from done.pop(next_chunk)
                    next_chunk += 1
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        if self._own:
            self.client.close()


def choose_executor(workers: int | None = None, scheduler: str | None = None) -> LocalExecutor | DaskExecutor:
    """Local processes, or the Dask scheduler at ``scheduler`` (default: ``$MICROWALK_SCHEDULER``)."""
    address = scheduler or os.environ.get(SCHEDULER_ENV) or None
    return DaskExecutor(address) if address else LocalExecutor(workers)
