"""Bounded excitation signals for identifying a bridged plant (issue 19, point 2).

Two standard inputs of system identification (L. Ljung, *System Identification: Theory for
the User*, 2nd ed., 1999, §13.3):

- **PRBS**: a pseudo-random binary sequence from a maximum-length linear feedback shift
  register of ``order`` bits (period 2^order − 1 clock periods), held for ``hold`` samples per
  bit: its power lies below about 1/(2·hold) of the sampling rate. Values ``mean ± amplitude``.
- **Multisine**: a sum of sines at harmonics of a base frequency spread over the band
  [``f_min``, ``f_max``] (Hz), with Schroeder's phases (M. R. Schroeder, "Synthesis of
  low-peak-factor signals and binary sequences with low autocorrelation", IEEE Trans. Inf.
  Theory 16, 1970) for a low crest factor, scaled so that its peak is exactly ``amplitude``.

Either is clipped to the input's limits: a signal asked for outside them is refused rather than
cut (it would not be the signal asked for). No rclpy here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

KINDS = ('prbs', 'multisine')
# Taps of maximum-length Fibonacci LFSRs (x^n + x^m + 1 and the like), by order.
PRBS_TAPS = {3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 9: (9, 5), 10: (10, 7),
             11: (11, 9)}


@dataclass(frozen=True)
class ExcitationSpec:
    """What excites one input channel.

    Parameters
    ----------
    kind : str
        ``'prbs'`` or ``'multisine'``.
    mean, amplitude : float
        The signal moves within mean ± amplitude (input units); amplitude > 0.
    limits : tuple of float
        The input's (min, max): mean ± amplitude must lie within them.
    period : float
        Sampling period (s).
    hold : int
        PRBS: samples per bit (≥ 1).
    order : int
        PRBS: register length (a key of :data:`PRBS_TAPS`).
    f_min, f_max : float
        Multisine: band (Hz), 0 < f_min ≤ f_max ≤ the Nyquist frequency 1/(2·period).
    seed : int
        PRBS: the register's start state (any non-zero state gives the same sequence shifted).
    """

    kind: str = 'prbs'
    mean: float = 0.0
    amplitude: float = 1.0
    limits: tuple = (-1.0, 1.0)
    period: float = 0.01
    hold: int = 5
    order: int = 9
    f_min: float = 0.1
    f_max: float = 5.0
    seed: int = 1

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f'kind: expected one of {", ".join(KINDS)}, got {self.kind!r}')
        lo, hi = self.limits
        if not (math.isfinite(self.amplitude) and self.amplitude > 0):
            raise ValueError(f'amplitude: must be > 0, got {self.amplitude!r}')
        if not lo <= self.mean - self.amplitude or not self.mean + self.amplitude <= hi:
            raise ValueError(f'amplitude: mean ± amplitude = [{self.mean - self.amplitude:g}, '
                             f'{self.mean + self.amplitude:g}] leaves the limits [{lo:g}, {hi:g}]')
        if self.hold < 1:
            raise ValueError(f'hold: must be >= 1, got {self.hold!r}')
        if self.order not in PRBS_TAPS:
            raise ValueError(f'order: one of {sorted(PRBS_TAPS)}, got {self.order!r}')
        nyquist = 0.5 / self.period
        if self.kind == 'multisine' and not 0 < self.f_min <= self.f_max <= nyquist:
            raise ValueError(f'f_max: need 0 < f_min <= f_max <= {nyquist:g} Hz (Nyquist), got '
                             f'[{self.f_min:g}, {self.f_max:g}]')


def prbs_bits(order: int, count: int, *, seed: int = 1) -> np.ndarray:
    """``count`` bits (0/1) of the maximum-length LFSR of ``order`` bits, start state ``seed``
    (taken modulo 2^order; 0 becomes 1, the all-zero state being the one never reached)."""
    taps = PRBS_TAPS[order]
    state = seed % (1 << order) or 1
    bits = np.empty(count, dtype=np.int8)
    for i in range(count):
        bits[i] = state & 1
        feedback = 0
        for tap in taps:
            feedback ^= (state >> (order - tap)) & 1
        state = (state >> 1) | (feedback << (order - 1))
    return bits


def multisine(steps: int, *, period: float, f_min: float, f_max: float) -> np.ndarray:
    """A unit-peak multisine of ``steps`` samples: every harmonic of 1/(steps·period) in
    [f_min, f_max] Hz, Schroeder phases φ_i = −π i (i + 1) / n, scaled to a peak of 1."""
    base = 1.0 / (steps * period)
    harmonics = np.arange(max(1, math.ceil(f_min / base)), math.floor(f_max / base) + 1)
    if harmonics.size == 0:
        harmonics = np.array([max(1, round(f_min / base))])
    n = harmonics.size
    phases = -np.pi * np.arange(n) * (np.arange(n) + 1) / n
    t = np.arange(steps) * period
    signal = np.sin(2 * np.pi * base * np.outer(t, harmonics) + phases).sum(axis=1)
    return signal / np.max(np.abs(signal))


def excitation(spec: ExcitationSpec, steps: int) -> np.ndarray:
    """The input of ``spec`` over ``steps`` samples, shape (steps,), within mean ± amplitude."""
    if spec.kind == 'prbs':
        bits = prbs_bits(spec.order, math.ceil(steps / spec.hold), seed=spec.seed)
        unit = np.repeat(2.0 * bits - 1.0, spec.hold)[:steps]
    else:
        unit = multisine(steps, period=spec.period, f_min=spec.f_min, f_max=spec.f_max)
    return spec.mean + spec.amplitude * unit
