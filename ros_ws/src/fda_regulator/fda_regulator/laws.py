"""Case-1 control laws of section 3.2.1: the sliding surface, the first control law (3.30) and
the alternative corrective (sliding-mode) law (3.51)-(3.56), for one output channel."""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

D_ESTIMATES = ('finite_difference', 'analytic')


def sat(x: float) -> float:
    """Saturation of (3.51): x clipped to [-1, 1]."""
    return 1.0 if x > 1.0 else -1.0 if x < -1.0 else x


@dataclass(frozen=True)
class CorrectiveParams:
    """Design parameters of the corrective law (4.1.1: eta0 = 0.5, delta = 1e-3, l = 10)."""

    eta0: float          # initial upper bound of the remaining uncertainty (plant units/s)
    epsilon: float       # boundary-layer margin of (3.52)/(3.53) (plant units/s)
    delta: float         # threshold of the learning criterion Omega (3.56) (plant units^2)
    window: int          # l, samples per window of (3.56) and of the sup in (3.54)
    d_estimate: str      # 'finite_difference' (3.55) or 'analytic' (a + 1/dt)
    d_low: float         # guard range of D(k)
    d_high: float


class CorrectiveLaw:
    """State of the corrective law for one output: D(k), eta, T_c, the Omega windows.

    Call :meth:`observe` once per step after the alarm with S(k), the tracking error and the
    identification error, then :meth:`corrective_input` for u2(k).
    """

    def __init__(self, params: CorrectiveParams, *, a: float, dt: float) -> None:
        self.p = params
        self.d_analytic = a + 1.0 / dt  # dS/d(y_tilde) of (3.1) with y_tilde(k-1) fixed
        self.eta = params.eta0
        self.d = self.d_analytic
        self.convergence_step = -1      # T_c
        self.omega = float('nan')
        self._last = None               # (S, y_tilde) of the previous step
        self._sq_errors = deque(maxlen=2 * params.window)
        self._d_errors = deque(maxlen=params.window)  # |D(k) Delta f_hat(k)| over L
        self._count = 0

    @property
    def boundary_layer(self) -> float:
        return self.eta + self.p.epsilon  # phi of (3.52)

    @property
    def gain(self) -> float:
        return self.eta + 2.0 * self.p.epsilon  # K of (3.53)

    def observe(self, step: int, *, surface: float, tracking_error: float,
                identification_error: float) -> None:
        """Update D(k) (3.55), the windows of (3.56) and, every l steps, Omega, T_c and eta."""
        if self.p.d_estimate == 'finite_difference' and self._last is not None:
            ds = surface - self._last[0]
            de = tracking_error - self._last[1]
            # (3.55) is 0/0 when the error does not change: keep the previous D then, and clip
            # it to the guard range since a near-zero denominator makes it swing wildly.
            if abs(de) > 1e-12:
                self.d = min(max(ds / de, self.p.d_low), self.p.d_high)
        self._last = (surface, tracking_error)
        self._sq_errors.append(identification_error * identification_error)
        self._d_errors.append(abs(self.d * identification_error))
        self._count += 1
        l_window = self.p.window
        if self._count >= 2 * l_window and self._count % l_window == 0:
            errors = list(self._sq_errors)
            self.omega = abs(sum(errors[l_window:]) - sum(errors[:l_window]))  # (3.56)
            if self.omega <= self.p.delta:
                if self.convergence_step < 0:
                    self.convergence_step = step  # T_c is set once, the first time
                self.eta = max(self._d_errors)  # (3.54): sup over L = [k - l, k]

    def corrective_input(self, *, surface: float, estimate: float, gain_g: float) -> float:
        """u2(k) of (3.51)."""
        u2 = self.gain / (self.d * gain_g) * sat(surface / self.boundary_layer)
        if self.convergence_step >= 0:  # U(k - T_c): compensation delayed until T_c
            u2 -= estimate / gain_g
        return u2
