"""Fault detectors: decide from a windowed mean square error whether the plant left its nominal
range: the tracking error y_d - y of (3.57), or the residual ny - y of (6.1)."""
from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from fda_core.codes import MEASUREMENT_NON_FINITE, MEASUREMENT_OK
from fda_core.nominal import NominalPredictor
from fda_plant.sensors import measurement_status

from .spec import DetectionSetup


@dataclass(frozen=True)
class Detection:
    """Outcome of one detector evaluation at step k."""

    step: int
    alarm: bool             # metric > threshold at this evaluation
    metric: float           # Psi of (3.57) (plant units^2); nan until the window is full
    first_alarm_step: int   # -1 while no alarm has fired
    measurement: int = MEASUREMENT_OK  # class of y(k) (fda_plant.sensors MEASUREMENT_*)
    sensor_fault_steps: int = 0        # bad measurements so far (count)
    error: float = math.nan            # y(k)'s term of the window sum; NaN: left out of it

    @property
    def sensor_fault(self) -> bool:
        """y(k) was unusable: a fault of the sensor; alarm and metric are held from before."""
        return self.measurement != MEASUREMENT_OK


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
    output_range : (float, float), optional
        The sensor's range of y (plant units). Given, a y(k) that is NaN, infinite or outside
        it is a sensor fault: it is left out of the window and the last decision is held, so
        a broken sensor is never read as a plant failure. None: every sample counts, and a
        non-finite one raises the alarm.
    start_step : int
        Samples before this step are not evaluated (the window fills from it): a start-up
        transient from rest is not a failure (chapter V's motor; the identified threshold
        leaves out the first second too).
    """

    name = 'tracking_mse'

    def __init__(self, *, window: int, threshold: float, evaluate_every: int = 1,
                 forced_alarm_step: int = -1, name: str = 'tracking_mse',
                 absolute: bool = False, output_range: tuple | None = None,
                 start_step: int = 0) -> None:
        self.name = name
        # (6.1) compares y(k) with ny(k), predicted from the input the plant applied
        self.residual = name.startswith('residual')
        self.start_step = start_step
        self.absolute = absolute  # chapter V: |e| instead of e^2
        self.output_range = output_range
        self.sensor_fault_steps = 0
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

    def update(self, step: int, y, y_desired, *, input_held: bool = False) -> Detection:
        """Take y(k) and y_d(k) (arrays of shape (n_outputs,)) and decide for step k.

        ``input_held``: y(k) came from an input the plant held over a missed real-time deadline
        (``PlantOutput.command_mode`` HELD). The tracking error (3.57) of such a sample shows
        the schedule's deviation, counted as a deadline miss, not the plant's: it is left out
        of the window and the last decision holds. A residual (6.1) keeps it, since ny(k) is
        predicted from the input the plant really applied."""
        if step < self.start_step:
            self._last = dataclasses.replace(self._last, step=step, error=math.nan)
            return self._forced(step)
        measurement, error = self.window_term(y, y_desired, input_held=input_held)
        if math.isnan(error):
            return self._hold(step, measurement)
        return self._take(step, error)

    def window_term(self, y, y_desired, *, input_held: bool = False) -> tuple[int, float]:
        """(class of y(k), its term of the window sum): the squared (or absolute) error summed
        over the outputs, inf when not finite; NaN when the sample is left out of the window
        (a sensor fault, no usable comparison, or a held input of a tracking detector)."""
        if self.output_range is not None:
            measurement = measurement_status(y, self.output_range)
            if measurement == MEASUREMENT_OK and len(y) != len(y_desired):
                measurement = MEASUREMENT_NON_FINITE  # not a sample of these outputs
            if measurement != MEASUREMENT_OK:
                return measurement, math.nan
            if not np.all(np.isfinite(np.asarray(y_desired, dtype=float))):
                # no usable comparison (a nominal prediction still made from a bad sample)
                return MEASUREMENT_OK, math.nan
        if input_held and not self.residual:
            return MEASUREMENT_OK, math.nan
        err = np.asarray(y_desired, dtype=float) - np.asarray(y, dtype=float)
        sq = float(np.abs(err).sum()) if self.absolute else float(np.dot(err, err))
        return MEASUREMENT_OK, sq if math.isfinite(sq) else math.inf

    def _take(self, step: int, error: float) -> Detection:
        """Step k whose term entered the window: evaluate when due, else hold."""
        # Recomputing the window sum from the deque keeps it exact (no drift of a running sum).
        self._sq.append(error)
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
            self._last = Detection(step=step, alarm=alarm, metric=metric, first_alarm_step=first,
                                   sensor_fault_steps=self.sensor_fault_steps, error=error)
        else:
            self._last = Detection(step=step, alarm=last.alarm, metric=last.metric,
                                   first_alarm_step=last.first_alarm_step,
                                   sensor_fault_steps=self.sensor_fault_steps, error=error)
        return self._forced(step)

    def _forced(self, step: int) -> Detection:
        if step == self.forced_alarm_step:
            last = self._last
            first = last.first_alarm_step
            self._last = dataclasses.replace(last, alarm=True,
                                             first_alarm_step=step if first < 0 else first)
        return self._last

    def _hold(self, step: int, measurement: int) -> Detection:
        """Step k without a usable sample: the last decision holds; the window keeps only
        good samples."""
        if measurement != MEASUREMENT_OK:
            self.sensor_fault_steps += 1
        self._last = dataclasses.replace(self._last, step=step, measurement=measurement,
                                         sensor_fault_steps=self.sensor_fault_steps,
                                         error=math.nan)
        return self._forced(step)


def scenario_detector(setup: DetectionSetup):
    """The detector of ``setup`` (its ``detector`` block and ``plant.output_range``)."""
    spec = setup.detector
    return make_detector(kind=spec.type, window=spec.window, threshold=spec.threshold,
                         evaluate_every=spec.every, forced_alarm_step=spec.forced_alarm_step,
                         output_range=setup.plant.output_range, start_step=spec.start_step)


def nominal_predictor(setup: DetectionSetup) -> NominalPredictor:
    """ny(k) of (6.1) for ``setup``: the nominal model N^y the regulator uses too."""
    return NominalPredictor(setup.nominal, model=setup.plant.make_model(),
                            y_initial=setup.plant.y_initial, dt=setup.plant.dt,
                            path=setup.run.path)


def make_detector(*, kind: str, window: int, threshold: float, evaluate_every: int,
                  forced_alarm_step: int = -1, output_range: tuple | None = None,
                  start_step: int = 0):
    """Detector named ``kind`` (see fda_diagnosis.spec.DETECTORS); ``output_range`` (plant
    units): the sensor's range, beyond which a sample is a sensor fault; ``start_step``: the
    first step evaluated."""
    if kind in ('tracking_mse', 'residual_mse', 'tracking_abs', 'residual_abs'):
        # (6.1) is the same windowed mean square, of ny(k) - y(k) instead of y_d(k) - y(k): the
        # caller passes the nominal model's prediction ny(k) in place of y_d(k). Chapter V
        # replaces the square of (3.57) by the absolute value (the _abs kinds).
        return TrackingMseDetector(window=window, threshold=threshold,
                                   evaluate_every=evaluate_every,
                                   forced_alarm_step=forced_alarm_step, name=kind,
                                   absolute=kind.endswith('_abs'), output_range=output_range,
                                   start_step=start_step)
    raise ValueError(f'unknown detector {kind!r}')


# -- the same detector over a recorded series, for many settings at once ----------------------

def sequential_sum(values: np.ndarray, ends: np.ndarray, window: int) -> np.ndarray:
    """sum(values[e - window + 1 : e + 1]) for every e in ``ends``, added in order from the
    oldest term, as the detector's ``sum(deque)`` does (bit for bit)."""
    acc = values[ends - window + 1].copy()
    for j in range(1, window):
        acc += values[ends - window + 1 + j]
    return acc


if sum([1e16, 1.0, -1e16]) != 0.0:   # pragma: no cover - Python >= 3.12 compensates sum()
    def sequential_sum(values, ends, window):  # noqa: F811
        return np.array([sum(values[e - window + 1:e + 1].tolist()) for e in ends])


def detector_evaluations(terms, *, window: int, every: int) -> tuple[np.ndarray, np.ndarray]:
    """The steps at which :class:`TrackingMseDetector` evaluates, and its metric there, over a
    recorded series of window terms (``Detection.error`` of every step: NaN where the sample
    was left out). The window fills from the terms that entered it, and the first evaluation
    is at the first full window, then every ``every`` terms."""
    terms = np.asarray(terms, dtype=float)
    entered = np.flatnonzero(~np.isnan(terms))
    ends = np.arange(window - 1, entered.size, every, dtype=np.int64)
    if ends.size == 0:
        return ends, np.zeros(0)
    return entered[ends], sequential_sum(terms[entered], ends, window) / window


def held_alarms(steps, metric, thresholds, at, *,
                forced_alarm_step: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """The detector's alarm (len(thresholds), len(at)) and metric (len(at),) at the steps
    ``at``, from its evaluations (``steps``, ``metric``: :func:`detector_evaluations`): the
    last evaluation's decision holds; an injected alarm at ``forced_alarm_step`` holds until
    the next evaluation after it. Metric NaN and no alarm before the first evaluation."""
    at = np.asarray(at, dtype=np.int64)
    thresholds = np.asarray(thresholds, dtype=float)
    last = np.searchsorted(steps, at, side='right') - 1
    evaluated = last >= 0
    held = np.full(at.size, np.nan)
    since = np.full(at.size, -1, dtype=np.int64)
    held[evaluated] = metric[last[evaluated]]
    since[evaluated] = steps[last[evaluated]]
    alarm = held[None, :] > thresholds[:, None]
    if forced_alarm_step >= 0:
        alarm |= ((forced_alarm_step <= at) & (forced_alarm_step >= since))[None, :]
    return alarm, held


def first_alarm_steps(steps, metric, thresholds, *, forced_alarm_step: int = -1,
                      n: int) -> np.ndarray:
    """``first_alarm_step`` after steps 0 ... n - 1 for every threshold (-1: none)."""
    above = np.asarray(metric)[None, :] > np.asarray(thresholds, dtype=float)[:, None]
    first = np.full(above.shape[0], -1, dtype=np.int64)
    if above.size:
        hit = above.any(axis=1)
        first[hit] = np.asarray(steps)[np.argmax(above[hit], axis=1)]
    if 0 <= forced_alarm_step < n:
        first = np.where((first < 0) | (first > forced_alarm_step), forced_alarm_step, first)
    return first
