"""A lossy, delaying link for fault injection, independent of any middleware.

:class:`RelaySchedule` decides, seeded, the fate of each message passing a relay: dropped with
probability ``drop``, else delayed by a whole number of periods drawn uniformly from
0 .. ``max_delay``. :class:`DelayLine` holds the delayed ones until they are due. The relay node
(:mod:`fda_bringup.relay_node`) sits between two fda topics by remapping.
"""
from __future__ import annotations

import dataclasses
import heapq
import itertools
import json
import os
import pathlib
from dataclasses import dataclass

import numpy as np


@dataclass
class RelayCounts:
    received: int = 0     # messages that came in (count)
    dropped: int = 0      # ... never forwarded (count)
    delayed: int = 0      # ... forwarded after 1 or more periods (count)
    forwarded: int = 0    # ... sent on so far (count)


class RelaySchedule:
    """The seeded fate of each message: ``None`` (dropped) or its delay in periods.

    Parameters
    ----------
    drop : float
        Probability in [0, 1] that a message is dropped.
    max_delay : int
        Largest delay (periods); each forwarded message waits 0 .. max_delay periods, uniform.
    seed : int
        Seed of the generator: the same seed gives the same fates in the same order.
    """

    def __init__(self, *, drop: float = 0.0, max_delay: int = 0, seed: int = 0) -> None:
        if not 0.0 <= drop <= 1.0:
            raise ValueError(f'drop must be in [0, 1], got {drop!r}')
        if max_delay < 0:
            raise ValueError(f'max_delay must be >= 0, got {max_delay!r}')
        self.drop = float(drop)
        self.max_delay = int(max_delay)
        self._rng = np.random.default_rng(seed)
        self.counts = RelayCounts()

    def fate(self) -> int | None:
        """The next message's fate: None to drop it, else its delay (periods)."""
        self.counts.received += 1
        # Two draws per message whatever happens, so a fate depends only on its index.
        dropped = self._rng.random() < self.drop
        delay = int(self._rng.integers(0, self.max_delay + 1))
        if dropped:
            self.counts.dropped += 1
            return None
        if delay:
            self.counts.delayed += 1
        return delay


class DelayLine:
    """Messages waiting until their due time (s); ties leave in arrival order."""

    def __init__(self) -> None:
        self._heap: list = []
        self._order = itertools.count()

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, due: float, item) -> None:
        heapq.heappush(self._heap, (due, next(self._order), item))

    def pop_due(self, now: float) -> list:
        """Every item due at ``now`` or before, earliest first."""
        out = []
        while self._heap and self._heap[0][0] <= now:
            out.append(heapq.heappop(self._heap)[2])
        return out


def write_counts(path, counts: RelayCounts, *, waiting: int) -> None:
    """``counts`` and the messages still ``waiting`` in the delay line as JSON at ``path``,
    written whole or not at all (a temporary file renamed over it)."""
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(json.dumps({**dataclasses.asdict(counts), 'waiting': waiting}))
    os.replace(tmp, path)
