"""Nominal controllers: one-step inversion of the nominal model for the controlled outputs."""
from __future__ import annotations

from collections import deque

import numpy as np
from fda_plant.models import history_rows

from .laws import first_law_target

NOMINAL_LAWS = ('deadbeat', 'sliding')


class NominalController:
    """u(k) from G_c(Y_k) u = target - F_c(Y_k) over the controlled outputs c.

    ``deadbeat``: target = y_d(k+1), which for (4.1) is (4.3),
    u1(k) = m/dt (-(y(k) - dt/m (c y(k)^3 + k1 y(k-1))) + y_d(k+1)).
    ``sliding``: target = Ybar(k) (a + 1/dt)^-1, i.e. (3.30) without the estimator, the nominal
    controllers (4.9) of the three tanks.

    Parameters
    ----------
    model : nominal model of :mod:`fda_plant.models` (F, G, controlled_outputs, output_lags)
    y_initial : array_like
        y(0), y(-1), ... as the plant starts (y(0) itself arrives with the first sample).
    law : {'deadbeat', 'sliding'}
    a, dt : float
        Sliding-surface slope (1/s) and sampling period (s) of the 'sliding' target.
    """

    def __init__(self, model, y_initial=(), *, law: str = 'deadbeat', a: float = 10.0,
                 dt: float = 0.01) -> None:
        if law not in NOMINAL_LAWS:
            raise ValueError(f'unknown nominal law {law!r}; one of {NOMINAL_LAWS}')
        self.model = model
        self.law = law
        self.a = a
        self.dt = dt
        self.controlled = list(model.controlled_outputs)
        lags = model.output_lags
        self._y = deque([np.zeros(model.n_outputs) for _ in range(lags)], maxlen=lags)
        # y_initial[0] is y(0), which arrives as the first measurement; keep y(-1) ... here.
        for i, row in enumerate(history_rows(y_initial, model.n_outputs)[1:lags + 1]):
            self._y[i] = row.copy()

    def observe(self, y) -> None:
        """Take the measurement y(k), shape (n_outputs,)."""
        self._y.appendleft(np.asarray(y, dtype=float).reshape(self.model.n_outputs))

    @property
    def y(self) -> np.ndarray:
        """The last observed y(k), shape (n_outputs,)."""
        return self._y[0]

    def free_and_gain(self) -> tuple[np.ndarray, np.ndarray]:
        """F(Y_k), shape (n_outputs,), and G(Y_k), shape (n_outputs, n_inputs), at the last
        observed y(k)."""
        y_hist = [row[0] for row in self._y] if self.model.n_outputs == 1 else list(self._y)
        return self.model.free_response(y_hist), self.model.input_gain(y_hist)

    def targets(self, y_desired_next, y_desired, *, law: str | None = None) -> np.ndarray:
        """The y(k+1) the law (this controller's, or ``law``) aims at, for the controlled
        outputs. Shape (n_controlled,)."""
        c = self.controlled
        yd_next = np.asarray(y_desired_next, dtype=float).reshape(-1)
        if (law or self.law) == 'deadbeat':
            return yd_next[c]
        yd = np.asarray(y_desired, dtype=float).reshape(-1)
        return np.array([first_law_target(y_desired_next=yd_next[i], y_desired=yd[i],
                                          y=self._y[0][i], a=self.a, dt=self.dt) for i in c])

    def solve(self, rhs, gain) -> np.ndarray:
        """u with G_c u = rhs (rhs over the controlled outputs). Shape (n_inputs,)."""
        g = gain[self.controlled]
        if g.shape == (1, 1):
            return np.asarray(rhs, dtype=float) / g[0, 0]  # np.linalg.solve costs ~40 us here
        if g.shape[0] == g.shape[1]:
            return np.linalg.solve(g, rhs)
        return np.linalg.lstsq(g, rhs, rcond=None)[0]

    def command(self, y_desired_next, y_desired=None, *, free_gain=None) -> np.ndarray:
        """u(k); call after :meth:`observe` of y(k). ``free_gain``: F and G of this step if the
        caller has them already. Shape (n_inputs,)."""
        free, gain = free_gain if free_gain is not None else self.free_and_gain()
        target = self.targets(y_desired_next, y_desired)
        return self.solve(target - free[self.controlled], gain)
