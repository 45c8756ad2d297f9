"""Nominal plant models of the text, in the "linear in control" form the controllers use.

Every model advances one sample as y(k+1) = F(Y_k) + G(Y_k) u(k), where Y_k is the output
history (Y_k[0] = y(k), Y_k[1] = y(k-1), ...). The plant adds the failure terms of (4.5) on top;
the regulator inverts the same F, G for its nominal controller, so both share this module.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np


@dataclass(frozen=True)
class NarmaPlant:
    """SISO NARMA plant (4.1): y(k+1) = y(k) - dt/m (c y(k)^3 + k1 y(k-1)) + dt/m u(k).

    Parameters
    ----------
    dt : float
        Sampling period Delta t (s).
    c, k1, m : float
        Plant parameters of (4.1) (c: cubic stiffness, k1: linear stiffness, m: mass).
    """

    dt: float = 0.01
    c: float = 5.0
    k1: float = 100.0
    m: float = 1.0
    n_outputs: int = field(default=1, init=False)
    n_inputs: int = field(default=1, init=False)
    output_lags: int = field(default=2, init=False)  # uses y(k), y(k-1)

    def free_response(self, y_hist: Sequence[float]) -> np.ndarray:
        """F(Y_k) of (4.1): the next output with u(k) = 0. Shape (1,)."""
        y0, y1 = y_hist[0], y_hist[1]
        return np.array([y0 - self.dt / self.m * (self.c * y0 ** 3 + self.k1 * y1)])

    def input_gain(self, y_hist: Sequence[float]) -> np.ndarray:
        """G(Y_k) of (4.1): dy(k+1)/du(k). Shape (1, 1)."""
        return np.array([[self.dt / self.m]])


MODELS = {'narma': NarmaPlant}


def history_rows(values, n_outputs: int) -> np.ndarray:
    """Initial output history as rows [y(0), y(-1), ...], shape (history, n_outputs).

    A SISO plant takes a flat list of samples; a MIMO plant a list of per-sample lists.
    """
    rows = np.asarray(values, dtype=float)
    if rows.size == 0:
        return np.zeros((0, n_outputs))
    if rows.ndim == 1:
        rows = rows.reshape(-1, 1) if n_outputs == 1 else rows.reshape(1, -1)
    if rows.ndim != 2 or rows.shape[1] != n_outputs:
        raise ValueError(f'initial history must have {n_outputs} value(s) per sample')
    return rows


def make_model(name: str, params: Mapping[str, float]):
    """Build the nominal model ``name`` with ``params``; raise KeyError/TypeError on bad input."""
    return MODELS[name](**params)
