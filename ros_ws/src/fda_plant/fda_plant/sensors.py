"""Sensor faults: measurements y(k) that are NaN, infinite or outside the sensor's range.

A bad measurement is a fault of the sensor, not of the plant: the detector must not read it as
a plant failure, and the regulator must neither act on it nor train its estimator on it. This
module holds what every node agrees on: the measurement classes (the ``MEASUREMENT_*``
constants of ``fda_msgs/FaultStatus``), the check of a sample, and the injected sensor faults
of a scenario (``sensor_faults:``) that make such samples reproducible.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fda_core.codes import MEASUREMENT_NON_FINITE, MEASUREMENT_OK, MEASUREMENT_OUT_OF_RANGE

KINDS = ('nan', 'inf', '-inf', 'value')
_VALUES = {'nan': math.nan, 'inf': math.inf, '-inf': -math.inf}


@dataclass(frozen=True)
class SensorFault:
    """The measured y_channel(k) replaced by ``value`` for step <= k < step + duration.

    Attributes
    ----------
    step : int
        First sample k of the fault.
    duration : int
        Samples it lasts.
    kind : str
        'nan', 'inf', '-inf', or 'value' (a finite ``value``, e.g. far outside the range).
    value : float
        What the sensor reports (plant units).
    channel : int
        Output index; -1: every output.
    """

    step: int
    duration: int
    kind: str
    value: float
    channel: int = -1

    @classmethod
    def make(cls, *, step: int, duration: int, kind: str, value: float | None = None,
             channel: int = -1) -> 'SensorFault':
        return cls(step=step, duration=duration, kind=kind,
                   value=_VALUES[kind] if kind != 'value' else float(value), channel=channel)

    def active(self, k: int) -> bool:
        return self.step <= k < self.step + self.duration


def apply_sensor_faults(y: np.ndarray, k: int, faults) -> np.ndarray:
    """The measurement y(k) as the faulty sensor reports it (a copy when any fault acts)."""
    for fault in faults:
        if fault.active(k):
            y = np.array(y, dtype=float)
            if fault.channel < 0:
                y[:] = fault.value
            else:
                y[fault.channel] = fault.value
    return y


def measurement_status(y, output_range=(-math.inf, math.inf), *,
                       n_outputs: int | None = None) -> int:
    """Class of the measurement y(k): :data:`MEASUREMENT_OK`, :data:`MEASUREMENT_NON_FINITE`
    (NaN, +-inf, or not a sample of ``n_outputs`` numbers at all) or
    :data:`MEASUREMENT_OUT_OF_RANGE` (outside ``output_range`` = (low, high), plant units)."""
    try:
        values = [float(v) for v in y]
    except (TypeError, ValueError, OverflowError):
        return MEASUREMENT_NON_FINITE
    if n_outputs is not None and len(values) != n_outputs:
        return MEASUREMENT_NON_FINITE
    if not values or not all(map(math.isfinite, values)):
        return MEASUREMENT_NON_FINITE
    low, high = output_range
    if not all(low <= v <= high for v in values):
        return MEASUREMENT_OUT_OF_RANGE
    return MEASUREMENT_OK
