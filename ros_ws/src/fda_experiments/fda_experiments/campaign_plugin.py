"""The Dask worker plugin of a campaign's initializer (:mod:`fda_experiments.campaign`).

A module of its own: importing ``distributed`` takes over a second, so only a campaign on a
cluster imports it.
"""
from __future__ import annotations

from typing import Callable

from distributed.diagnostics.plugin import WorkerPlugin


class InitializerPlugin(WorkerPlugin):
    """Calls ``initializer()`` once in every worker process of a cluster, as the
    ``initializer`` of a ProcessPoolExecutor does in each of its processes (a worker that
    joins later gets it too).

    Parameters
    ----------
    initializer : callable
        A function of a module, without arguments.
    """

    def __init__(self, initializer: Callable[[], None]) -> None:
        self.initializer = initializer
        self.name = f'fda-initializer-{initializer.__module__}.{initializer.__qualname__}'

    def setup(self, worker) -> None:
        self.initializer()
