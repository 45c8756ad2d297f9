"""The plant's stepping discipline, lock-step or real-time, independent of any middleware."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fda_core.codes import MODE_COMMANDED, MODE_HELD, MODE_NO_COMMAND, MODE_SAFE
from .plant import SimulatedPlant
from .safety import SAFE_COMMANDS

# How the input u(k-1) of a sample was chosen (PlantOutput.command_mode): nothing applied yet
# (the initial sample); the regulator's command for step k-1; in real time, the last applied
# input held because the command came late; the safe command, after commands were lost for
# more than ``loss_periods`` periods.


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
    command_mode: int = MODE_NO_COMMAND  # NO_COMMAND, COMMANDED, HELD or SAFE
    safe_steps: int = 0         # steps the safe command was applied so far


class PlantLoop:
    """Advance a plant one sample per command (lock-step) or per tick (real-time).

    Lock-step: :meth:`on_command` for the current step k advances to k+1 at once; commands for
    other steps are counted as ``stale_commands`` and ignored. Real-time: :meth:`on_command`
    only stores the command; :meth:`on_tick` advances, using the command for step k if it
    arrived and otherwise holding the last applied one and counting a deadline miss. The node
    starts the ticks only once the command for step 0 is in (:attr:`has_pending`), so a graph
    still connecting at start-up is not counted as missed deadlines.

    Command loss: once commands have come (the first one applied), more than ``loss_periods``
    consecutive periods without one put the plant on the safe command (``safe``: 'zero' or
    'hold' the last command applied from the regulator), one step per period, until a command
    for the current step arrives again. Real time: a period is a tick; the first
    ``loss_periods`` misses hold the last command as before, the next tick applies the safe one.
    Lock-step has no time of its own: the node calls :meth:`on_silent_period` each time it has
    waited one lock-step period (its re-send timeout) for the command of step k; after
    ``loss_periods`` of them each further one advances the plant one step on the safe command.
    A run whose commands all come is unchanged. ``loss_periods`` 0 disables it.
    """

    def __init__(self, plant: SimulatedPlant, *, steps: int, realtime: bool,
                 period: float = 0.0, loss_periods: int = 0, safe: str = 'zero') -> None:
        if safe not in SAFE_COMMANDS:
            raise ValueError(f'safe command {safe!r} is not one of {", ".join(SAFE_COMMANDS)}')
        self.loss_periods = int(loss_periods)
        self.safe = safe
        self.safe_steps = 0          # steps advanced on the safe command (count)
        self.losses = 0              # times commands were lost (count)
        self.resumes = 0             # times commands came back after a loss (count)
        self.silent_periods = 0      # consecutive periods without a command, now
        self.in_safe = False         # the last step applied the safe command
        self._commanded = False      # a command from the regulator has been applied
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
        self._last_commanded = self._held
        self._last = self._sample(np.zeros(plant.model.n_inputs), -1, MODE_NO_COMMAND)

    @property
    def step(self) -> int:
        return self.plant.k

    @property
    def done(self) -> bool:
        return self.plant.k >= self.steps

    @property
    def commanded(self) -> bool:
        """A command from the regulator has been applied (the graph has started)."""
        return self._commanded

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
        if self._silent():
            return self._advance(self.safe_command(), -1, MODE_SAFE)
        return self._advance(self._held, -1, MODE_HELD)

    def on_silent_period(self) -> Sample | None:
        """Lock-step: one more period passed without the command for the current step.
        Returns the sample of a step advanced on the safe command, else None."""
        if self.realtime or self.done:
            return None
        if self._silent():
            return self._advance(self.safe_command(), -1, MODE_SAFE)
        return None

    def safe_command(self) -> np.ndarray:
        """The input applied while commands are lost (after actuator limits)."""
        if self.safe == 'hold':
            return self._last_commanded
        return self.plant.clip(np.zeros(self.plant.model.n_inputs))

    def _silent(self) -> bool:
        # Before the first command the graph is still starting: never the safe command.
        if not self._commanded or self.loss_periods <= 0:
            return False
        self.silent_periods += 1
        return self.silent_periods > self.loss_periods

    def _advance(self, u, command_step: int, mode: int = MODE_COMMANDED) -> Sample:
        applied = self.plant.clip(u)
        self._held = applied
        if mode == MODE_COMMANDED:
            self._commanded = True
            self._last_commanded = applied
            self.silent_periods = 0
            if self.in_safe:
                self.resumes += 1
            self.in_safe = False
        elif mode == MODE_SAFE:
            if not self.in_safe:
                self.losses += 1
            self.in_safe = True
            self.safe_steps += 1
        self.plant.step(applied)
        self._last = self._sample(applied, command_step, mode)
        return self._last

    def _sample(self, applied, command_step: int, mode: int) -> Sample:
        return Sample(step=self.plant.k, y=self.plant.measure(), u_applied=np.asarray(applied),
                      command_step=command_step, deadline_misses=self.deadline_misses,
                      late_ticks=self.late_ticks,
                      final=self.plant.k >= self.steps,
                      failure_output=self.plant.last_failure_output.copy(), y_true=self.plant.y,
                      active_failures=self.plant.last_active_failures,
                      command_mode=mode, safe_steps=self.safe_steps)
