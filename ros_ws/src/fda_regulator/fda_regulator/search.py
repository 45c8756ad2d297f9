"""Gradient search of the effective control input u(k), (3.10)-(3.15), with the variable
learning rate of section 3.1.1 (the input vectors it moves u(k) through: fda_core.input_map)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass
class SearchResult:
    """Outcome of one search: u(k), iterations used, whether (3.8)/(3.9) holds there, the
    remaining Error(k) of (3.14) (shape (n_controlled,)) and the learning rate reached."""

    u: np.ndarray
    iterations: int
    held: bool
    error: np.ndarray
    rate: float


def inequality_holds(error: np.ndarray, band: np.ndarray) -> bool:
    """(3.8)/(3.9): the prediction lies strictly inside (Ybar -+ S)(a + 1/dt)^-1, i.e.
    |Desire(k) - prediction| < |S(k)| (a + 1/dt)^-1 for every controlled output."""
    return all(abs(e) < b for e, b in zip(error.tolist(), band.tolist()))


def search_control(predict: Callable[[np.ndarray], tuple], u0, *, desire, band, spec,
                   u_limits=(-math.inf, math.inf)) -> SearchResult:
    """Gradient descent on Error(k)^2 over u(k), (3.13) with the gradient (3.15).

    Parameters
    ----------
    predict : callable
        ``predict(u) -> (prediction, jacobian)``: N^y(k+1) + nfy(k+1) for the controlled
        outputs, shape (n_c,), and its derivative with respect to u(k), shape (n_c, n_u).
    u0 : array_like, shape (n_u,)
        Starting point (the nominal command or u(k-1)).
    desire : array_like, shape (n_c,)
        Desire(k) = Ybar(k) (a + 1/dt)^-1, (3.10).
    band : array_like, shape (n_c,)
        |S(k)| (a + 1/dt)^-1, the half width of the interval of (3.8)/(3.9).
    spec : :class:`fda_regulator.spec.SearchSpec`
        Initial rate, its bounds, g, q, iteration limit, u tolerance: the input has converged
        when the next step would move it less than this.
    u_limits : (float, float)
        Actuator limits; the search stays inside them.

    With several outputs the direction is the mean of the per-output gradients of
    Error_i(k)^2 (section 4.4.3), and "worse" compares the sum of Error_i(k)^2. The returned
    ``u`` is the very array of the ``predict`` call that evaluated it (callers may look up what
    they computed there).
    """
    desire = np.asarray(desire, dtype=float)
    band = np.asarray(band, dtype=float)
    low, high = u_limits
    # np.minimum/np.maximum: np.clip costs twice as much on these tiny arrays
    u = np.minimum(np.maximum(np.asarray(u0, dtype=float), low), high)
    prediction, jacobian = predict(u)
    error = desire - prediction
    cost = float(error @ error)
    rate = spec.learning_rate
    scale = -2.0 / error.shape[0]
    iterations = 0
    held = inequality_holds(error, band)
    while not held and iterations < spec.max_iterations:
        step = rate * (scale * (error @ jacobian))  # (3.13) with (3.15), mean over outputs
        if max(map(abs, step.tolist())) < spec.u_tolerance:
            break  # the control input has converged
        iterations += 1
        candidate = np.minimum(np.maximum(u - step, low), high)
        cand_prediction, cand_jacobian = predict(candidate)
        cand_error = desire - cand_prediction
        cand_cost = float(cand_error @ cand_error)
        if not cand_cost < cost:  # worse (or NaN): smaller rate, keep the last position
            if rate >= spec.rate_min:
                rate *= spec.decrease
            continue
        u, error, jacobian, cost = candidate, cand_error, cand_jacobian, cand_cost
        if rate <= spec.rate_max:
            rate *= spec.increase
        held = inequality_holds(error, band)
    return SearchResult(u=u, iterations=iterations, held=held, error=error, rate=rate)
