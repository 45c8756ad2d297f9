"""Fault detectors: decide from the comparison of y(k) with y_d(k) (the tracking error of (3.57))
or with the nominal model's ny(k) (the residual of (6.1)) whether the plant left its nominal
range: a windowed mean square (or mean absolute value) of it, the text's detectors, or Page's
two-sided CUSUM of it, the classical baseline."""
from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from fda_core.codes import MEASUREMENT_NON_FINITE, MEASUREMENT_OK
from fda_core.nominal import NominalPredictor
from fda_plant.sensors import measurement_status

from .spec import CUSUM_DETECTORS, WINDOWED_DETECTORS, DetectionSetup


@dataclass(frozen=True)
class Detection:
    """Outcome of one detector evaluation at step k."""

    step: int
    alarm: bool             # metric > threshold at this evaluation
    metric: float           # Psi of (3.57) (plant units^2), or the CUSUM's max(g+, g-) (plant
    #                         units); nan until the first evaluation
    first_alarm_step: int   # -1 while no alarm has fired
    measurement: int = MEASUREMENT_OK  # class of y(k) (fda_plant.sensors MEASUREMENT_*)
    sensor_fault_steps: int = 0        # bad measurements so far (count)
    error: float = math.nan            # y(k)'s term of the window sum (the CUSUM: the (3.57)
    #                                    or (6.1) term of the same sample); NaN: left out of it
    signal: tuple = ()                 # s(k) per output as the detector took it: y_d - y
    #                                    (tracking) or y - ny (residual), non-finite as inf;
    #                                    (): left out

    @property
    def sensor_fault(self) -> bool:
        """y(k) was unusable: a fault of the sensor; alarm and metric are held from before."""
        return self.measurement != MEASUREMENT_OK


def window_term(signal, *, absolute: bool = False) -> float:
    """A sample's term of the window sum of (3.57)/(6.1): s(k)^2 (or |s(k)|) summed over the
    outputs, inf when not finite."""
    s = np.asarray(signal, dtype=float)
    sq = float(np.abs(s).sum()) if absolute else float(np.dot(s, s))
    return sq if math.isfinite(sq) else math.inf


class _Detector:
    """What every detector shares: the comparison s(k) of y(k) with y_d(k) or ny(k), which
    samples it leaves out (sensor faults, held inputs of a tracking detector, samples before
    ``start_step``), the evaluation schedule, the forced alarm and the latched first alarm.
    Subclasses say what a sample adds (:meth:`_take`)."""

    def __init__(self, *, name: str, window: int, threshold: float, evaluate_every: int,
                 forced_alarm_step: int, output_range: tuple | None, start_step: int) -> None:
        self.name = name
        # (6.1) compares y(k) with ny(k), predicted from the input the plant applied
        self.residual = name.startswith('residual')
        self.start_step = start_step
        self.output_range = output_range
        self.sensor_fault_steps = 0
        if window < 1 or evaluate_every < 1 or not threshold > 0:
            raise ValueError('window and evaluate_every must be >= 1 and threshold > 0')
        self.window = window
        self.threshold = threshold
        self.evaluate_every = evaluate_every
        self.forced_alarm_step = forced_alarm_step
        self._count = 0
        self._last = Detection(step=-1, alarm=False, metric=float('nan'), first_alarm_step=-1)

    def update(self, step: int, y, y_desired, *, input_held: bool = False) -> Detection:
        """Take y(k) and y_d(k) (arrays of shape (n_outputs,)) and decide for step k.

        ``input_held``: y(k) came from an input the plant held over a missed real-time deadline
        (``PlantOutput.command_mode`` HELD). The tracking error (3.57) of such a sample shows
        the schedule's deviation, counted as a deadline miss, not the plant's: it is left out
        of the statistic and the last decision holds. A residual (6.1) keeps it, since ny(k) is
        predicted from the input the plant really applied."""
        if step < self.start_step:
            self._last = dataclasses.replace(self._last, step=step, error=math.nan, signal=())
            return self._forced(step)
        measurement, signal = self.comparison(y, y_desired, input_held=input_held)
        if signal is None:
            return self._hold(step, measurement)
        return self._take(step, signal)

    def comparison(self, y, y_desired, *,
                   input_held: bool = False) -> tuple[int, np.ndarray | None]:
        """(class of y(k), s(k)): s = y_d - y per output for a tracking detector, y - ny for a
        residual one, a non-finite difference as +-inf (NaN as +inf); None when the sample is
        left out (a sensor fault, no usable comparison, or a held input of a tracking
        detector)."""
        if self.output_range is not None:
            measurement = measurement_status(y, self.output_range)
            if measurement == MEASUREMENT_OK and len(y) != len(y_desired):
                measurement = MEASUREMENT_NON_FINITE  # not a sample of these outputs
            if measurement != MEASUREMENT_OK:
                return measurement, None
            if not np.all(np.isfinite(np.asarray(y_desired, dtype=float))):
                # no usable comparison (a nominal prediction still made from a bad sample)
                return MEASUREMENT_OK, None
        if input_held and not self.residual:
            return MEASUREMENT_OK, None
        y = np.asarray(y, dtype=float)
        y_desired = np.asarray(y_desired, dtype=float)
        with np.errstate(invalid='ignore'):   # inf - inf: not finite, as any other
            s = y - y_desired if self.residual else y_desired - y
        return MEASUREMENT_OK, np.where(np.isnan(s), math.inf, s)

    def _take(self, step: int, signal: np.ndarray) -> Detection:  # pragma: no cover
        raise NotImplementedError

    def _due(self) -> bool:
        """The sample just taken (the ``_count``-th) is an evaluation: the ``window``-th, then
        every ``evaluate_every``-th."""
        return self._count >= self.window and \
            (self._count - self.window) % self.evaluate_every == 0

    def _decide(self, step: int, metric: float | None, *, error: float,
                signal: np.ndarray) -> Detection:
        """Step k whose sample was taken: a new decision on ``metric``, or (None) the last
        decision held."""
        last = self._last
        common = dict(step=step, sensor_fault_steps=self.sensor_fault_steps, error=error,
                      signal=tuple(signal.tolist()))
        if metric is not None:
            alarm = metric > self.threshold
            first = last.first_alarm_step
            if alarm and first < 0:
                first = step
            self._last = Detection(alarm=alarm, metric=metric, first_alarm_step=first, **common)
        else:
            self._last = Detection(alarm=last.alarm, metric=last.metric,
                                   first_alarm_step=last.first_alarm_step, **common)
        return self._forced(step)

    def _forced(self, step: int) -> Detection:
        if step == self.forced_alarm_step:
            last = self._last
            first = last.first_alarm_step
            self._last = dataclasses.replace(last, alarm=True,
                                             first_alarm_step=step if first < 0 else first)
        return self._last

    def _hold(self, step: int, measurement: int) -> Detection:
        """Step k without a usable sample: the last decision holds; the statistic keeps only
        good samples."""
        if measurement != MEASUREMENT_OK:
            self.sensor_fault_steps += 1
        self._last = dataclasses.replace(self._last, step=step, measurement=measurement,
                                         sensor_fault_steps=self.sensor_fault_steps,
                                         error=math.nan, signal=())
        return self._forced(step)


class TrackingMseDetector(_Detector):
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
        super().__init__(name=name, window=window, threshold=threshold,
                         evaluate_every=evaluate_every, forced_alarm_step=forced_alarm_step,
                         output_range=output_range, start_step=start_step)
        self.absolute = absolute  # chapter V: |e| instead of e^2
        self._sq = deque(maxlen=window)

    def window_term(self, y, y_desired, *, input_held: bool = False) -> tuple[int, float]:
        """(class of y(k), its term of the window sum): the squared (or absolute) error summed
        over the outputs, inf when not finite; NaN when the sample is left out of the window
        (a sensor fault, no usable comparison, or a held input of a tracking detector)."""
        measurement, signal = self.comparison(y, y_desired, input_held=input_held)
        if signal is None:
            return measurement, math.nan
        return measurement, window_term(signal, absolute=self.absolute)

    def _take(self, step: int, signal: np.ndarray) -> Detection:
        """Step k whose term entered the window: evaluate when due, else hold."""
        error = window_term(signal, absolute=self.absolute)
        # Recomputing the window sum from the deque keeps it exact (no drift of a running sum).
        self._sq.append(error)
        self._count += 1
        metric = sum(self._sq) / self.window if self._due() else None
        return self._decide(step, metric, error=error, signal=signal)


def cusum_step(g_plus, g_minus, signal, drift):
    """One step of Page's two-sided recursion, elementwise:
    g+ = max(0, g+ + s - nu), g- = max(0, g- - s - nu) (added in this order). A statistic
    once infinite stays infinite (inf - inf is taken as inf)."""
    with np.errstate(invalid='ignore'):
        up = g_plus + signal - drift
        down = g_minus - signal - drift
    return (np.where(np.isnan(up), math.inf, np.maximum(up, 0.0)),
            np.where(np.isnan(down), math.inf, np.maximum(down, 0.0)))


def cusum_metric(g_plus, g_minus):
    """The decision statistic: the largest of g+ and g- over the outputs (last axis)."""
    return np.max(np.maximum(g_plus, g_minus), axis=-1)


class CusumDetector(_Detector):
    """Page's two-sided CUSUM (Page 1954; Basseville & Nikiforov 1993, section 2.2) of the
    tracking error s = y_d - y of (3.57) or the residual s = y - ny of (6.1).

    Per output i: g+_i(k) = max(0, g+_i(k-1) + s_i(k) - nu), g-_i(k) = max(0, g-_i(k-1) -
    s_i(k) - nu), both from 0; metric = max_i max(g+_i, g-_i), alarm when metric > h: a mean
    shift of s by more than nu in either direction, on any output, accumulates until it
    crosses h (for a shift delta >> the noise, after about h / (delta - nu) samples).
    The statistic is not reset by an alarm: the alarm holds while the shift lasts, and ends
    once the statistic has drained below h again (by at least nu per quiet sample). Every
    taken sample updates the statistic; it is compared with h on the same schedule as the
    windowed detectors (the ``window``-th taken sample, then every ``evaluate_every``-th),
    the decision holding in between. Left-out samples (sensor faults, held inputs of a
    tracking detector, before ``start_step``) do not update it.

    Parameters
    ----------
    threshold : float
        h (plant units, > 0).
    drift : float
        nu (plant units, >= 0).
    window : int
        Only the schedule: the first decision once this many samples were taken.
    evaluate_every, forced_alarm_step, output_range, start_step :
        As for :class:`TrackingMseDetector`.
    """

    def __init__(self, *, threshold: float, drift: float, window: int = 1,
                 evaluate_every: int = 1, forced_alarm_step: int = -1,
                 name: str = 'tracking_cusum', output_range: tuple | None = None,
                 start_step: int = 0) -> None:
        super().__init__(name=name, window=window, threshold=threshold,
                         evaluate_every=evaluate_every, forced_alarm_step=forced_alarm_step,
                         output_range=output_range, start_step=start_step)
        if not (math.isfinite(drift) and drift >= 0):
            raise ValueError('drift must be finite and >= 0')
        self.drift = float(drift)
        self.g_plus = self.g_minus = None   # (n_outputs,) from the first sample taken

    def _take(self, step: int, signal: np.ndarray) -> Detection:
        if self.g_plus is None:
            self.g_plus = self.g_minus = np.zeros(signal.shape)
        self.g_plus, self.g_minus = cusum_step(self.g_plus, self.g_minus, signal, self.drift)
        self._count += 1
        metric = float(cusum_metric(self.g_plus, self.g_minus)) if self._due() else None
        return self._decide(step, metric, error=window_term(signal), signal=signal)


def scenario_detector(setup: DetectionSetup):
    """The detector of ``setup`` (its ``detector`` block and ``plant.output_range``)."""
    spec = setup.detector
    return make_detector(kind=spec.type, window=spec.window, threshold=spec.threshold,
                         evaluate_every=spec.every, forced_alarm_step=spec.forced_alarm_step,
                         output_range=setup.plant.output_range, start_step=spec.start_step,
                         drift=spec.drift)


def nominal_predictor(setup: DetectionSetup) -> NominalPredictor:
    """ny(k) of (6.1) for ``setup``: the nominal model N^y the regulator uses too."""
    return NominalPredictor(setup.nominal, model=setup.plant.make_model(),
                            y_initial=setup.plant.y_initial, dt=setup.plant.dt,
                            path=setup.run.path)


def make_detector(*, kind: str, window: int, threshold: float, evaluate_every: int,
                  forced_alarm_step: int = -1, output_range: tuple | None = None,
                  start_step: int = 0, drift: float = 0.0):
    """Detector named ``kind`` (see fda_diagnosis.spec.DETECTORS); ``output_range`` (plant
    units): the sensor's range, beyond which a sample is a sensor fault; ``start_step``: the
    first step evaluated; ``drift``: the CUSUM's nu (plant units; the CUSUM kinds only)."""
    if kind in WINDOWED_DETECTORS:
        # (6.1) is the same windowed mean square, of ny(k) - y(k) instead of y_d(k) - y(k): the
        # caller passes the nominal model's prediction ny(k) in place of y_d(k). Chapter V
        # replaces the square of (3.57) by the absolute value (the _abs kinds).
        return TrackingMseDetector(window=window, threshold=threshold,
                                   evaluate_every=evaluate_every,
                                   forced_alarm_step=forced_alarm_step, name=kind,
                                   absolute=kind.endswith('_abs'), output_range=output_range,
                                   start_step=start_step)
    if kind in CUSUM_DETECTORS:
        return CusumDetector(threshold=threshold, drift=drift, window=window,
                             evaluate_every=evaluate_every, forced_alarm_step=forced_alarm_step,
                             name=kind, output_range=output_range, start_step=start_step)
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


def cusum_evaluations(signal, drifts, *, window: int,
                      every: int) -> tuple[np.ndarray, np.ndarray]:
    """The steps at which :class:`CusumDetector` decides, and its metric there for every drift
    of ``drifts`` (len(drifts), n_eval), over a recorded series of its comparisons s(k)
    (``Detection.signal`` of every step, (n,) or (n, n_outputs); a row with a NaN was left
    out). Page's recursion is sequential: a loop over the taken samples, vectorized over the
    drifts, by the scalar detector's own :func:`cusum_step` (bit for bit). The schedule is the
    windowed detectors' (:func:`detector_evaluations`): the ``window``-th taken sample, then
    every ``every``-th."""
    signal = np.asarray(signal, dtype=float)
    if signal.ndim == 1:
        signal = signal[:, None]
    drifts = np.asarray(drifts, dtype=float).reshape(-1, 1)
    entered = np.flatnonzero(~np.isnan(signal).any(axis=1))
    ends = np.arange(window - 1, entered.size, every, dtype=np.int64)
    metric = np.empty((drifts.shape[0], ends.size))
    if ends.size == 0:
        return ends, metric
    due = np.zeros(int(ends[-1]) + 1, dtype=bool)
    due[ends] = True
    g_plus = g_minus = np.zeros((drifts.shape[0], signal.shape[1]))
    j = 0
    for s, decide in zip(signal[entered[:due.size]], due):
        g_plus, g_minus = cusum_step(g_plus, g_minus, s, drifts)
        if decide:
            metric[:, j] = cusum_metric(g_plus, g_minus)
            j += 1
    return entered[ends], metric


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
