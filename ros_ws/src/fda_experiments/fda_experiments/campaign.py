"""Campaigns: the independent runs of a sweep, on this machine's processes or on a Dask cluster.

tune's grid, the reproduction, the comparison and the robustness campaign submit their runs
through :class:`Campaign` (or :func:`run_tasks`), which runs them where ``cluster`` says:

- ``None`` (the default): a ``concurrent.futures.ProcessPoolExecutor`` of ``jobs`` processes
  on this machine, or this process alone when ``jobs`` is 1. No cluster is started.
- ``'local'``: a ``dask.distributed`` LocalCluster of ``jobs`` worker processes with one thread
  each, bound to 127.0.0.1, without a dashboard, started for the campaign and closed after it.
  Its workers get this process's environment, as a pool's workers do (Dask would otherwise cap
  the BLAS threads of its workers).
- ``'tcp://HOST:PORT'``: the scheduler of a running cluster (``dask scheduler`` and ``dask
  worker``, see README), reached by ``distributed.Client``. Its workers need the project's
  environment (the same ``scripts/setup.sh`` and commit) and must see the files a task reads.

A task is the tuple of arguments of one call of the campaign's function, a function of a
module (not of ``__main__``: a worker imports it by its module's name). The same function runs
on the same arguments wherever it runs, so the results do not depend on the path; they come
back with their task's index as they complete (:meth:`Campaign.run`), or in task order
(:func:`run_tasks`). An exception in a task is raised again here, with its type and message,
once the tasks not started yet are cancelled. The tasks done out of the total are shown on
stderr by :class:`fda_core.progress.Progress` (a bar on a terminal, a plain line every few
seconds elsewhere).
"""
from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import logging
import multiprocessing
import os
import sys
from typing import Any, Callable, Iterator, Sequence

from fda_core.errors import FdaError
from fda_core.progress import Progress

LOCAL = 'local'
# Seconds to wait for a running cluster's scheduler, and for its first worker.
CONNECT_TIMEOUT_S = 30.0


class CampaignError(FdaError):
    """A bad ``--cluster`` address, or a cluster that cannot be reached or has no worker."""


def cluster_address(text: str) -> str:
    """``text`` checked as a ``--cluster`` value: ``'local'`` or ``PROTOCOL://HOST:PORT``.

    Raises
    ------
    CampaignError
        For anything else.
    """
    if text == LOCAL:
        return text
    protocol, sep, rest = text.partition('://')
    host, colon, port = rest.rpartition(':')
    if not (sep and protocol and host and colon and port.isdigit()):
        raise CampaignError(f"--cluster: expected 'local' or a scheduler address "
                            f"tcp://HOST:PORT, got {text!r}")
    return text


def add_cluster_argument(parser: argparse.ArgumentParser) -> None:
    """The ``--cluster ADDRESS`` option of a command that runs a campaign."""

    def checked(text: str) -> str:
        try:
            return cluster_address(text)
        except CampaignError as err:   # argparse names the option itself
            raise argparse.ArgumentTypeError(str(err).removeprefix('--cluster: ')) from err

    parser.add_argument(
        '--cluster', default=None, metavar='ADDRESS', type=checked,
        help="run the tasks on a Dask cluster: 'local' (a local cluster on 127.0.0.1, "
             'started and closed by this command) or the scheduler address tcp://HOST:PORT '
             'of a running one (default: --jobs processes of this machine, no cluster)')


def echo(text: str) -> None:
    """Print ``text`` as one line on stdout without breaking a progress bar on the terminal."""
    from tqdm import tqdm
    tqdm.write(text, file=sys.stdout)
    sys.stdout.flush()


@contextlib.contextmanager
def _environment_kept() -> Iterator[None]:
    """``os.environ`` restored afterwards (a Dask nanny sets its workers' variables, thread
    caps among them, in the process that spawns them)."""
    saved = dict(os.environ)
    try:
        yield
    finally:
        for name in set(os.environ) - set(saved):
            del os.environ[name]
        os.environ.update(saved)


class Campaign:
    """Where a campaign's tasks run: this machine's processes, a local or a running cluster.

    Parameters
    ----------
    jobs : int
        Processes of this machine (``cluster=None``), or workers of the local cluster; with a
        running cluster its workers are what they are.
    cluster : str, optional
        ``None``, ``'local'`` or a scheduler address ``tcp://HOST:PORT`` (module docstring).
    start_method : str, optional
        The multiprocessing start method of the pool (``'fork'``; default: the platform's).
    initializer : callable, optional
        Called once in every process that runs tasks (this one when ``jobs`` is 1).
    quiet : bool
        No progress shown.

    Use it as a context manager: a cluster is started or reached on entry, closed on exit.
    """

    def __init__(self, *, jobs: int, cluster: str | None = None,
                 start_method: str | None = None,
                 initializer: Callable[[], None] | None = None, quiet: bool = False) -> None:
        if jobs < 1:
            raise CampaignError(f'--jobs: must be >= 1, got {jobs}')
        self.jobs = int(jobs)
        self.cluster = None if cluster is None else cluster_address(cluster)
        self.start_method = start_method
        self.initializer = initializer
        self.quiet = quiet
        self._stack = contextlib.ExitStack()
        self._pool = None
        self._client = None
        self._initialized = False

    def __enter__(self) -> Campaign:
        try:
            if self.cluster == LOCAL:
                self._client = self._local_client()
            elif self.cluster is not None:
                self._client = self._remote_client()
            if self._client is not None and self.initializer is not None:
                from .campaign_plugin import InitializerPlugin
                self._client.register_plugin(InitializerPlugin(self.initializer))
        except BaseException:
            self._stack.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    @property
    def address(self) -> str | None:
        """The scheduler's address (``None`` without a cluster)."""
        return None if self._client is None else self._client.scheduler.address

    @property
    def workers(self) -> int:
        """Tasks that run at once: ``jobs``, or the threads of a running cluster's workers."""
        if self._client is None or self.cluster == LOCAL:
            return self.jobs
        return max(1, sum(self._client.nthreads().values()))

    def _local_client(self):
        import dask
        from distributed import Client, LocalCluster
        with _environment_kept(), \
                dask.config.set({'distributed.nanny.pre-spawn-environ': {}}):
            # the scheduler's HTTP routes (health, metrics; no dashboard) on a free loopback
            # port rather than 8787
            cluster = self._stack.enter_context(LocalCluster(
                n_workers=self.jobs, threads_per_worker=1, processes=True, host='127.0.0.1',
                dashboard_address=None, scheduler_kwargs={'dashboard_address': '127.0.0.1:0'},
                silence_logs=logging.CRITICAL))
        return self._stack.enter_context(Client(cluster, set_as_default=False))

    def _remote_client(self):
        from distributed import Client
        try:
            client = self._stack.enter_context(Client(
                self.cluster, timeout=CONNECT_TIMEOUT_S, set_as_default=False))
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as err:
            raise CampaignError(f'--cluster {self.cluster}: no scheduler with a worker '
                                f'answered within {CONNECT_TIMEOUT_S:.0f} s ({err})') from err
        return client

    def run(self, function: Callable[..., Any], tasks: Sequence[tuple], *, desc: str,
            unit: str = 'task', sizes: Sequence[int] | None = None,
            every: float = 5.0) -> Iterator[tuple[int, Any]]:
        """``function(*task)`` of every task: ``(index, result)`` as each completes.

        Parameters
        ----------
        function : callable
            A function of a module, the same for every task.
        tasks : sequence of tuple
            The arguments of each call.
        desc, unit : str
            What the progress shows: ``[desc] done/total units``.
        sizes : sequence of int, optional
            Units of each task (default 1 each).
        every : float
            Seconds between two plain progress lines (s).

        Yields
        ------
        tuple
            The task's index into ``tasks`` and what ``function`` returned.
        """
        tasks = [tuple(task) for task in tasks]
        sizes = [1] * len(tasks) if sizes is None else [int(s) for s in sizes]
        progress = Progress(sum(sizes), desc=desc, unit=unit, every=every,
                            style='off' if self.quiet else None)
        finished = False
        try:
            for index, result in self._results(function, tasks):
                progress.update(sizes[index])
                yield index, result
            finished = True
        finally:
            if not finished:      # a failed or abandoned sweep: no closing "done" line
                progress.style = 'off'
            progress.close()

    def _results(self, function, tasks: list) -> Iterator[tuple[int, Any]]:
        if self._client is not None:
            return self._dask_results(function, tasks)
        if self.jobs <= 1 or len(tasks) <= 1:
            return self._inline_results(function, tasks)
        return self._pool_results(function, tasks)

    def _inline_results(self, function, tasks: list) -> Iterator[tuple[int, Any]]:
        if self.initializer is not None and not self._initialized:
            self.initializer()
            self._initialized = True
        for index, task in enumerate(tasks):
            yield index, function(*task)

    def _pool_results(self, function, tasks: list) -> Iterator[tuple[int, Any]]:
        if self._pool is None:
            context = (multiprocessing.get_context(self.start_method)
                       if self.start_method else None)
            self._pool = self._stack.enter_context(concurrent.futures.ProcessPoolExecutor(
                max_workers=self.jobs, mp_context=context, initializer=self.initializer))
        futures = {self._pool.submit(function, *task): i for i, task in enumerate(tasks)}
        try:
            for future in concurrent.futures.as_completed(futures):
                yield futures[future], future.result()
        finally:
            for future in futures:   # after an error or an early stop: what has not started
                future.cancel()

    def _dask_results(self, function, tasks: list) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed
        futures = [self._client.submit(function, *task, pure=False) for task in tasks]
        index = {future.key: i for i, future in enumerate(futures)}
        finished = False
        try:
            for future in as_completed(futures, loop=self._client.loop):
                yield index[future.key], future.result()
            finished = True
        finally:
            if not finished:
                self._client.cancel(futures)


def run_tasks(function: Callable[..., Any], tasks: Sequence[tuple], *, jobs: int,
              cluster: str | None = None, desc: str, unit: str = 'task',
              sizes: Sequence[int] | None = None, start_method: str | None = None,
              initializer: Callable[[], None] | None = None, quiet: bool = False) -> list:
    """``function(*task)`` of every task in one :class:`Campaign`: the results in task order.

    Parameters are those of :class:`Campaign` and :meth:`Campaign.run`.
    """
    results: list = [None] * len(tasks)
    with Campaign(jobs=jobs, cluster=cluster, start_method=start_method,
                  initializer=initializer, quiet=quiet) as campaign:
        for index, result in campaign.run(function, tasks, desc=desc, unit=unit, sizes=sizes):
            results[index] = result
    return results
