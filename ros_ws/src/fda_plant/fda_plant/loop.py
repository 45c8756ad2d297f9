"""The plant's stepping discipline, lock-step or real-time, independent of any middleware."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .plant import SimulatedPlant


@dataclass(frozen=True)
class Sample:
    """One published plant sample y(k)."""

    step: int
    y: np.ndarray             # measured y(k), shape (n_outputs,)
    u_applied: np.ndarray     # u(k-1) after limits, shape (n_inputs,)
    command_step: int         # step of the command applied over [k-1, k); -1 if none / held
    deadline_misses: int      # count so far (real-time mode)
    late_ticks: int           # real-time ticks that came more than half a period late, so far
    final: bool               # k == steps
    failure_output: np.ndarray  # true f(k) added to y(k), ground truth for scoring
    y_true: np.ndarray          # noise-free y(k)
    active_failures: tuple      # names of the failures acting on y(k)


class PlantLoop:
    """Advance a plant one sample per command (lock-step) or per tick (real-time).

    Lock-step: :meth:`on_command` for the current step k advances to k+1 at once; commands for
    other steps are counted as ``stale_commands`` and ignored. Real-time: :meth:`on_command`
    only stores the command; :meth:`on_tick` advances, using the command for step k if it
    arrived and otherwise holding the last applied one and counting a deadline miss. The node
    starts the ticks only once the command for step 0 is in (:attr:`has_pending`), so a graph
    still connecting at start-up is not counted as missed deadlines.
    """

    def __init__(self, plant: SimulatedPlant, *, steps: int, realtime: bool,
                 period: float = 0.0) -> None:
        self.plant = plant
        self.steps = steps
        self.realtime = realtime
        self.period = period
        self.deadline_misses = 0
        self.late_ticks = 0
        self._last_tick: float | None = None
        self.stale_commands = 0
        self.malformed_commands = 0
        self._pending: tuple[int, np.ndarray] | None = None
        self._held = plant.clip(np.zeros(plant.model.n_inputs))
        self._last = self._sample(np.zeros(plant.model.n_inputs), -1)

    @property
    def step(self) -> int:
        return self.plant.k

    @property
    def done(self) -> bool:
        return self.plant.k >= self.steps

    @property
    def has_pending(self) -> bool:
        """Real-time: a command for the current step is waiting for the next tick."""
        return self._pending is not None and self._pending[0] == self.plant.k

    @property
    def last_sample(self) -> Sample:
        """The latest sample (y(0) before the first step), e.g. to publish it again."""
        return self._last

    def on_command(self, step: int, u) -> Sample | None:
        """A command for ``step`` arrived; in lock-step return the new sample if it advanced.
        A command that is not one number per input is refused and counted
        (``malformed_commands``); a non-finite or out-of-limit one is limited by the plant."""
        if self.done or step != self.plant.k:
            self.stale_commands += 1
            return None
        if np.shape(u) != (self.plant.model.n_inputs,):
            self.malformed_commands += 1
            return None
        if self.realtime and self._pending is not None and self._pending[0] == step:
            return None  # a re-sent duplicate
        if self.realtime:
            self._pending = (step, np.asarray(u, dtype=float))
            return None
        return self._advance(u, step)

    def on_tick(self, now: float | None = None) -> Sample | None:
        """Real-time tick at time ``now`` (s): advance one sample, holding the last command if
        none came in time. A tick more than half a period after the previous one's slot is
        counted in ``late_ticks`` (the plant's own sampling was late; the timer skips slots)."""
        if self.done:
            return None
        if now is not None:
            if self._last_tick is not None and now - self._last_tick > 1.5 * self.period:
                self.late_ticks += 1
            self._last_tick = now
        if self._pending is not None and self._pending[0] == self.plant.k:
            step, u = self._pending
            self._pending = None
            return self._advance(u, step)
        self.deadline_misses += 1
        return self._advance(self._held, -1)

    def _advance(self, u, command_step: int) -> Sample:
        applied = self.plant.clip(u)
        self._held = applied
        self.plant.step(applied)
        self._last = self._sample(applied, command_step)
        return self._last

    def _sample(self, applied, command_step: int) -> Sample:
        return Sample(step=self.plant.k, y=self.plant.measure(), u_applied=np.asarray(applied),
                      command_step=command_step, deadline_misses=self.deadline_misses,
                      late_ticks=self.late_ticks,
                      final=self.plant.k >= self.steps,
                      failure_output=self.plant.last_failure_output.copy(), y_true=self.plant.y,
                      active_failures=self.plant.last_active_failures)
