"""Fault detectors: decide from a windowed mean square error whether the plant left its nominal
range: the tracking error y_d - y of (3.57), or the residual ny - y of (6.1)."""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Detection:
    """Outcome of one detector evaluation at step k."""

    step: int
    alarm: bool             # metric > threshold at this evaluation
    metric: float           # Psi of (3.57) (plant units^2); nan until the window is full
    first_alarm_step: int   # -1 while no alarm has fired


class TrackingMseDetector:
    """Windowed mean-square tracking error (3.57).

    Psi(k) = 1/omega sum_{i=0}^{omega-1} (y_d(k-i) - y(k-i))^2 summed over outputs; alarm when
    Psi > lambda. Chapter IV reads (3.57) as a sliding window evaluated every step
    (``evaluate_every=1``); chapter VI's (6.1) evaluates every omega steps
    (``evaluate_every=window``). Between evaluations the last decision is held.

    Parameters
    ----------
    window : int
        omega (samples).
    threshold : float
        lambda (plant units^2).
    evaluate_every : int
        evaluation period (samples); the first evaluation is at the first full window.
    forced_alarm_step : int
        A false alarm injected at this step whatever the metric (section 4.1.4); -1: none.
    """

    name = 'tracking_mse'

    def __init__(self, *, window: int, threshold: float, evaluate_every: int = 1,
                 forced_alarm_step: int = -1, name: str = 'tracking_mse',
                 absolute: bool = False) -> None:
        self.name = name
        self.absolute = absolute  # chapter V: |e| instead of e^2
        if window < 1 or evaluate_every < 1 or not threshold > 0:
            raise ValueError('window and evaluate_every must be >= 1 and threshold > 0')
        self.window = window
        self.threshold = threshold
        self.evaluate_every = evaluate_every
        self.forced_alarm_step = forced_alarm_step
        self._sq = deque(maxlen=window)
        self._sum = 0.0
        self._count = 0
        self._last = Detection(step=-1, alarm=False, metric=float('nan'), first_alarm_step=-1)

    def update(self, step: int, y, y_desired) -> Detection:
        """Take y(k) and y_d(k) (arrays of shape (n_outputs,)) and decide for step k."""
        err = np.asarray(y_desired, dtype=float) - np.asarray(y, dtype=float)
        sq = float(np.abs(err).sum()) if self.absolute else float(np.dot(err, err))
        if not np.isfinite(sq):
            sq = float('inf')
        # Recomputing the window sum from the deque keeps it exact (no drift of a running sum).
        self._sq.append(sq)
        self._count += 1
        last = self._last
        full = len(self._sq) == self.window
        due = full and (self._count - self.window) % self.evaluate_every == 0
        if due:
            metric = sum(self._sq) / self.window
            alarm = metric > self.threshold
            first = last.first_alarm_step
            if alarm and first < 0:
                first = step
            self._last = Detection(step=step, alarm=alarm, metric=metric, first_alarm_step=first)
        else:
            self._last = Detection(step=step, alarm=last.alarm, metric=last.metric,
                                   first_alarm_step=last.first_alarm_step)
        if step == self.forced_alarm_step:
            first = self._last.first_alarm_step
            self._last = Detection(step=step, alarm=True, metric=self._last.metric,
                                   first_alarm_step=step if first < 0 else first)
        return self._last


def make_detector(*, kind: str, window: int, threshold: float, evaluate_every: int,
                  forced_alarm_step: int = -1):
    """Detector named ``kind`` (see fda_plant.scenario.DETECTORS)."""
    if kind in ('tracking_mse', 'residual_mse', 'tracking_abs', 'residual_abs'):
        # (6.1) is the same windowed mean square, of ny(k) - y(k) instead of y_d(k) - y(k): the
        # caller passes the nominal model's prediction ny(k) in place of y_d(k). Chapter V
        # replaces the square of (3.57) by the absolute value (the _abs kinds).
        return TrackingMseDetector(window=window, threshold=threshold,
                                   evaluate_every=evaluate_every,
                                   forced_alarm_step=forced_alarm_step, name=kind,
                                   absolute=kind.endswith('_abs'))
    raise ValueError(f'unknown detector {kind!r}')
