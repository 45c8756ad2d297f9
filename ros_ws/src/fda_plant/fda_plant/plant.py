"""Discrete-time plant under failures (4.5) with measurement noise and actuator limits."""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from fda_core.errors import ExpressionError
from fda_core.expr import Expression
from fda_core.models import history_rows
from .profiles import FailureProfile
from .sensors import apply_sensor_faults


@dataclass(frozen=True)
class Failure:
    """One failure mode i of (4.5): beta_i(k - T_i) f_i(...) added to output ``channel``."""

    name: str
    profile: FailureProfile
    dynamics: Expression
    channel: int = 0


class SimulatedPlant:
    """A nominal model plus failures, advancing one sample per :meth:`step`.

    The state is the true output history; :meth:`measure` adds Gaussian measurement noise,
    seeded, so a run is reproducible from its seed.

    Parameters
    ----------
    model : nominal model (see :mod:`fda_core.models`)
    failures : failure modes of (4.5)
    y_initial : array_like, shape (history, n_outputs)
        y(0), y(-1), ... (plant units); missing rows are zero.
    noise_std : float
        Standard deviation of the measurement noise (plant units); 0 disables it.
    noise_bursts : sequence of (int, int, float)
        (from, to, amplitude): uniform noise in [-amplitude, amplitude] added to the measured
        y(from) ... y(to) (section 6.3's unexpected disturbances), drawn from the same seed.
    u_limits : (float, float)
        Actuator limits applied to every command (plant units).
    seed : int
        Seed of the noise generator.
    state_limit : float
        A diverging simulation is held at |y| <= state_limit (plant units) so it stays finite;
        :attr:`state_clipped` counts the steps where that happened.
    uncertainty : array_like, shape (n_outputs,) or empty
        Bounds eta_bar_i of a uniform modeling uncertainty added to each state derivative, so
        dt * eta_i on y(k+1) (plant units/s), as in (4.8); drawn from the seeded generator.
    """

    def __init__(self, *, model, failures: Sequence[Failure] = (), y_initial=(),
                 noise_std: float = 0.0, noise_bursts=(), u_limits=(-np.inf, np.inf),
                 seed: int = 0,
                 state_limit: float = 1e6, uncertainty=(), sensor_faults=()) -> None:
        self.model = model
        self.failures = tuple(failures)
        self.noise_std = float(noise_std)
        self.noise_bursts = tuple((int(a), int(b), float(c)) for a, b, c in noise_bursts)
        self.u_limits = (float(u_limits[0]), float(u_limits[1]))
        self.state_limit = float(state_limit)
        self.uncertainty = np.asarray(uncertainty, dtype=float)
        self.sensor_faults = tuple(sensor_faults)
        self.state_clipped = 0
        ny, nu = model.n_outputs, model.n_inputs
        y_lags = max([model.output_lags - 1] + [f.dynamics.max_lag['y'] for f in failures])
        u_lags = max([getattr(model, 'input_lags', 0)]
                     + [f.dynamics.max_lag['u'] for f in failures])
        self._y = deque([np.zeros(ny) for _ in range(y_lags + 1)], maxlen=y_lags + 1)
        self._u = deque([np.zeros(nu) for _ in range(u_lags + 1)], maxlen=u_lags + 1)
        for i, row in enumerate(history_rows(y_initial, ny)[:len(self._y)]):
            self._y[i] = row.copy()
        self._rng = np.random.default_rng(seed)
        self.k = 0
        self.last_failure_output = np.zeros(ny)
        self.last_active_failures: tuple = ()

    @property
    def y(self) -> np.ndarray:
        """True output y(k), shape (n_outputs,)."""
        return self._y[0].copy()

    def measure(self) -> np.ndarray:
        """Measured output y(k) + v(k), v ~ N(0, noise_std^2); shape (n_outputs,)."""
        y = self._y[0]
        if self.noise_std != 0.0:
            y = y + self._rng.normal(0.0, self.noise_std, y.shape)
        for start, end, amplitude in self.noise_bursts:
            if start <= self.k <= end:
                y = y + self._rng.uniform(-amplitude, amplitude, y.shape)
        return apply_sensor_faults(y, self.k, self.sensor_faults).copy()

    def clip(self, u) -> np.ndarray:
        """Actuator limits; a non-finite command is replaced by 0 before limiting."""
        u = np.asarray(u, dtype=float).reshape(self.model.n_inputs)
        u = np.where(np.isfinite(u), u, 0.0)
        return np.clip(u, *self.u_limits)

    def step(self, u) -> np.ndarray:
        """Apply u(k), advance to k+1 by (4.5) and return the true y(k+1)."""
        u = self.clip(u)
        self._u.appendleft(u)
        if hasattr(self.model, 'next_output'):  # not linear in control: (4.12)-(4.14)
            try:
                y_next = self.model.next_output(self.k, self._sample)
            except ExpressionError:  # left the equations' domain: diverged, held below
                y_next = np.full(self.model.n_outputs, np.nan)
        else:
            y_hist = [row[0] for row in self._y] if self.model.n_outputs == 1 \
                else list(self._y)
            y_next = self.model.free_response(y_hist) + self.model.input_gain(y_hist) @ u
        fy = np.zeros_like(y_next)
        active = []
        if self.failures:
            sample = self._sample
            for failure in self.failures:
                beta = failure.profile(self.k)
                if beta != 0.0:
                    fy[failure.channel] += beta * self._failure_output(failure, sample)
                    active.append(failure.name)
        self.last_active_failures = tuple(active)
        y_next = y_next + fy
        if self.uncertainty.size:
            dt = getattr(self.model, 'dt', 1.0)
            y_next = y_next + dt * self._rng.uniform(-self.uncertainty, self.uncertainty)
        low, high = self.model.state_bounds
        if low > -np.inf or high < np.inf:
            y_next = np.clip(y_next, low, high)  # physical range, e.g. tank levels [0, 0.69] m
        if not np.all(np.abs(y_next) <= self.state_limit):  # also catches nan
            # The simulated plant has left any physical range: hold it at the limit.
            y_next = np.clip(np.nan_to_num(y_next, nan=self.state_limit), -self.state_limit,
                             self.state_limit)
            self.state_clipped += 1
        self.last_failure_output = fy
        self._y.appendleft(y_next)
        self.k += 1
        return y_next.copy()

    def _failure_output(self, failure: Failure, sample) -> float:
        try:
            return failure.dynamics(self.k, sample)
        except ExpressionError:
            # Out of the expression's domain (e.g. log of a negative level): the plant diverged.
            return float('nan')

    def _sample(self, kind: str, channel: int, lag: int) -> float:
        history = self._y if kind == 'y' else self._u
        if lag >= len(history):
            raise ExpressionError(f'{kind}(k-{lag}) is beyond the kept history')
        return float(history[lag][channel])
