"""Plant-side safety, independent of any middleware: who may command the actuator, and what it
gets when commands stop.

:class:`CommandSources` decides per publisher (by its DDS endpoint gid) whether a command comes
from the configured regulator; the node supplies the graph look-up. The command-loss state
machine lives in :class:`fda_plant.loop.PlantLoop` (it decides which input is applied).
"""
from __future__ import annotations

from collections import deque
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
    know its node yet: discovery of the node name may lag behind the first sample. Such a
    command is neither applied nor refused by :meth:`verdict` (None): the caller holds it in
    :class:`PendingCommands` until the graph knows the publisher.
    """

    def __init__(self, allowed: str, lookup: Callable[[bytes], Optional[str]]) -> None:
        self.allowed = allowed
        self._lookup = lookup
        self._verdicts: dict = {}
        self.foreign = 0          # commands rejected: publisher is another node (count)
        self.unknown = 0          # commands dropped: publisher never known to the graph (count)
        self.foreign_nodes: set = set()

    @property
    def rejected(self) -> int:
        """Commands of other nodes refused (the unverified ones are counted apart)."""
        return self.foreign

    def verdict(self, gid: bytes) -> Optional[bool]:
        """Whether a command published by the endpoint ``gid`` may reach the actuator; None
        while the graph does not know the publisher's node (ask again later). A refusal is
        counted in :attr:`foreign`."""
        if not self.allowed:
            return True
        verdict = self._verdicts.get(gid)
        if verdict is None:
            node = self._lookup(gid)
            if node is None:
                return None
            verdict = self._verdicts[gid] = node == self.allowed
            if not verdict:
                self.foreign_nodes.add(node)
        if not verdict:
            self.foreign += 1
        return verdict

    def accept(self, gid: bytes) -> bool:
        """:meth:`verdict` with an unknown publisher refused at once (counted in
        :attr:`unknown`): for callers that cannot hold a command."""
        verdict = self.verdict(gid)
        if verdict is None:
            self.unknown += 1
        return bool(verdict)


class PendingCommands:
    """Commands whose publisher the graph does not know yet, held until it does.

    Discovery announces a node's name after its first samples may have arrived; a command of
    the configured regulator must not be refused for that. :meth:`resolve` asks the graph again
    and returns the commands that turned out to be the regulator's, in arrival order; ones of
    other nodes are refused (:attr:`CommandSources.foreign`), and ones still unknown after
    ``timeout`` seconds are dropped and counted apart (:attr:`CommandSources.unknown`).

    Parameters
    ----------
    sources : CommandSources
    timeout : float
        How long a command may wait for its publisher to be known (s).
    size : int
        Commands held at most; the oldest is dropped (and counted unknown) beyond that.
    """

    def __init__(self, sources: CommandSources, *, timeout: float = 2.0, size: int = 64) -> None:
        self.sources = sources
        self.timeout = float(timeout)
        self._held: deque = deque()
        self._size = int(size)

    def __len__(self) -> int:
        return len(self._held)

    def admit(self, command, gid: bytes | None, now: float) -> bool | None:
        """Whether ``command`` of publisher ``gid`` (None: a direct call, not from DDS) may
        reach the actuator: True, False (another node's: refused and counted), or None (its
        publisher still being discovered: held here, see :meth:`resolve`)."""
        verdict = True if gid is None else self.sources.verdict(gid)
        if verdict is None:
            self.hold(command, gid, now)
        return verdict

    def hold(self, command, gid: bytes, now: float) -> None:
        """Keep ``command`` of the unknown publisher ``gid``, received at ``now`` (s)."""
        if len(self._held) >= self._size:
            self._held.popleft()
            self.sources.unknown += 1
        self._held.append((command, gid, now))

    def resolve(self, now: float) -> list:
        """The held commands the graph now knows to be the allowed node's, oldest first."""
        accepted, waiting = [], deque()
        for command, gid, received in self._held:
            verdict = self.sources.verdict(gid)
            if verdict:
                accepted.append(command)
            elif verdict is None:
                if now - received > self.timeout:
                    self.sources.unknown += 1
                else:
                    waiting.append((command, gid, received))
        self._held = waiting
        return accepted
