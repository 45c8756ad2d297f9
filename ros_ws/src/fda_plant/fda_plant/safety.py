"""Plant-side safety, independent of any middleware: who may command the actuator, and what it
gets when commands stop.

:class:`CommandSources` decides per publisher (by its DDS endpoint gid) whether a command comes
from the configured regulator; the node supplies the graph look-up. The command-loss state
machine lives in :class:`fda_plant.loop.PlantLoop` (it decides which input is applied).
"""
from __future__ import annotations

from typing import Callable, Optional

# What the plant applies once commands are lost: 0 (clipped to the actuator limits) or the
# last command the regulator sent (the last nominal one, before the loss).
SAFE_COMMANDS = ('zero', 'hold')


class CommandSources:
    """Accept commands only from one node, identified through the graph.

    Parameters
    ----------
    allowed : str
        Fully qualified name of the node whose commands are applied (e.g. '/regulator');
        empty: every publisher is accepted (no check).
    lookup : callable(gid bytes) -> str or None
        Fully qualified node name of the publisher with that endpoint gid, from the graph;
        None while the graph does not know it (discovery still running).

    A gid is looked up once it is seen and its verdict cached, except while the graph does not
    know its node yet: discovery of the node name may lag behind the first sample, so an
    unknown gid is rejected (counted in :attr:`unknown`) and asked for again on its next sample.
    """

    def __init__(self, allowed: str, lookup: Callable[[bytes], Optional[str]]) -> None:
        self.allowed = allowed
        self._lookup = lookup
        self._verdicts: dict = {}
        self.foreign = 0          # commands rejected: publisher is another node (count)
        self.unknown = 0          # commands rejected: publisher not (yet) in the graph (count)
        self.foreign_nodes: set = set()

    @property
    def rejected(self) -> int:
        return self.foreign + self.unknown

    def accept(self, gid: bytes) -> bool:
        """Whether a command published by the endpoint ``gid`` may reach the actuator."""
        if not self.allowed:
            return True
        verdict = self._verdicts.get(gid)
        if verdict is None:
            node = self._lookup(gid)
            if node is None:
                self.unknown += 1
                return False
            verdict = self._verdicts[gid] = node == self.allowed
            if not verdict:
                self.foreign_nodes.add(node)
        if not verdict:
            self.foreign += 1
        return verdict
