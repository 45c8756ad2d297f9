"""The inputs of each step k, joined across topics: every message carries its step index k, and
a node acts on step k once the parts it needs of k are in. The same join also tells a re-sent
copy of a step already taken (which gets the answer again) from a new one. No rclpy: the nodes
feed it from their callbacks, and the tests drive it directly."""
from __future__ import annotations

from typing import Any, Iterable, Sequence

NEW, RESENT, STALE = 'new', 'resent', 'stale'   # what offer() found


class StepJoin:
    """Parts of steps not taken yet, by part name and step.

    Parameters
    ----------
    parts : sequence of str
        The parts a step can have (e.g. 'output', 'status', 'diagnosis').
    """

    def __init__(self, parts: Sequence[str]) -> None:
        self.next_step = 0   # the first step not taken yet
        self._parts: dict[str, dict[int, Any]] = {name: {} for name in parts}
        self._newest: dict[str, tuple[int, Any]] = {}   # part -> (step, value) newest offered

    def offer(self, part: str, k: int, value: Any) -> str:
        """Take ``value``, the ``part`` of step ``k``. Returns NEW (kept until its step is
        taken), RESENT (a copy of the newest step taken: answer it again) or STALE (an older
        step: nothing to do)."""
        if k > self._newest.get(part, (-1, None))[0]:
            self._newest[part] = (k, value)
        if k < self.next_step:
            return RESENT if k == self.next_step - 1 else STALE
        self._parts[part][k] = value
        return NEW

    def has(self, part: str, k: int) -> bool:
        return k in self._parts[part]

    def value(self, part: str, k: int) -> Any:
        """The ``part`` of step ``k`` (KeyError if not in)."""
        return self._parts[part][k]

    def pending(self, part: str) -> list[int]:
        """The steps, in order, whose ``part`` is in and not taken."""
        return sorted(self._parts[part])

    def complete(self, parts: Iterable[str]) -> list[int]:
        """The steps, in order, that have every one of ``parts``."""
        parts = list(parts)
        first, *rest = parts
        return [k for k in sorted(self._parts[first])
                if all(k in self._parts[p] for p in rest)]

    def newest(self, part: str, default: Any = None) -> tuple[int, Any]:
        """(step, value) of the newest ``part`` offered, taken or not; (-1, default) if none."""
        return self._newest.get(part, (-1, default))

    def take(self, k: int) -> dict[str, Any]:
        """The parts of step ``k`` (a part not in is left out), and step k done: every part of
        it and of the steps before it is dropped, and the next step is k + 1."""
        taken = {name: values[k] for name, values in self._parts.items() if k in values}
        self.drop_before(k + 1)
        return taken

    def drop_before(self, k: int) -> dict[str, dict[int, Any]]:
        """Drop the parts of the steps before ``k`` and make k the next step; returns what was
        dropped, by part and step."""
        dropped = {}
        for name, values in self._parts.items():
            dropped[name] = {s: v for s, v in values.items() if s < k}
            self._parts[name] = {s: v for s, v in values.items() if s >= k}
        self.next_step = max(self.next_step, k)
        return dropped
