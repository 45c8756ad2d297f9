"""Nominal controller: one-step inversion of the nominal model, (4.3) for the NARMA plant."""
from __future__ import annotations

from collections import deque

import numpy as np
from fda_plant.models import history_rows


class NominalController:
    """u(k) = G(Y_k)^-1 (y_d(k+1) - F(Y_k)), so the nominal plant reaches y_d(k+1) in one step.

    For (4.1) this is (4.3): u1(k) = m/dt (-(y(k) - dt/m (c y(k)^3 + k1 y(k-1))) + y_d(k+1)).

    Parameters
    ----------
    model : nominal model of :mod:`fda_plant.models` (F, G, n_outputs, output_lags)
    y_initial : array_like, shape (history, n_outputs)
        y(-1), y(-2), ... as the plant starts (the controller sees y(0) with the first sample).
    """

    def __init__(self, model, y_initial=()) -> None:
        self.model = model
        lags = model.output_lags
        self._y = deque([np.zeros(model.n_outputs) for _ in range(lags)], maxlen=lags)
        # y_initial[0] is y(0), which arrives as the first measurement; keep y(-1) ... here.
        for i, row in enumerate(history_rows(y_initial, model.n_outputs)[1:lags + 1]):
            self._y[i] = row.copy()

    def observe(self, y) -> None:
        """Take the measurement y(k), shape (n_outputs,)."""
        self._y.appendleft(np.asarray(y, dtype=float).reshape(self.model.n_outputs))

    def free_and_gain(self) -> tuple[np.ndarray, np.ndarray]:
        """F(Y_k), shape (n_outputs,), and G(Y_k), shape (n_outputs, n_inputs), at the last
        observed y(k)."""
        y_hist = [row[0] for row in self._y] if self.model.n_outputs == 1 else list(self._y)
        return self.model.free_response(y_hist), self.model.input_gain(y_hist)

    def command(self, y_desired_next) -> np.ndarray:
        """u(k) aiming at y_d(k+1); call after :meth:`observe` of y(k). Shape (n_inputs,)."""
        free, gain = self.free_and_gain()
        target = np.asarray(y_desired_next, dtype=float).reshape(self.model.n_outputs)
        if gain.shape == (1, 1):
            return (target - free) / gain[0, 0]  # SISO: np.linalg.solve costs ~40 us here
        if gain.shape[0] == gain.shape[1]:
            return np.linalg.solve(gain, target - free)
        return np.linalg.lstsq(gain, target - free, rcond=None)[0]
