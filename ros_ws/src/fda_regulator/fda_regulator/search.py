"""Gradient search of the effective control input u(k), (3.10)-(3.15), with the variable
learning rate of section 3.1.1; and the network input vectors it moves u(k) through."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

# c*u_j(k) or u_j(k): a scaled sample, whose derivative is the constant c (no differencing)
_SCALED_INPUT = re.compile(r'^(?:([0-9.]+(?:[eE][-+]?[0-9]+)?)\s*\*\s*)?'
                           r'u([1-9][0-9]?)?\(\s*k\s*\)$')


class InputMap:
    """A network's input vector p(k) from expressions over the past outputs and inputs, as a
    function of the candidate u(k) of the search (the only input the search moves).

    Parameters
    ----------
    expressions : sequence of :class:`fda_plant.expr.Expression`
        One per network input, e.g. ``y(k)``, ``y(k-1)``, ``u(k)``.
    n_inputs : int
        Number of plant inputs u1 ... .
    """

    def __init__(self, expressions: Sequence, n_inputs: int) -> None:
        self.expressions = tuple(expressions)
        self.n_inputs = int(n_inputs)
        self._direct = []   # (position, channel, c) of scaled samples c*u_j(k): derivative c
        self._other = []    # positions of other expressions of u(k): finite differences
        for i, e in enumerate(self.expressions):
            if e.min_lag['u'] != 0:
                continue
            match = _SCALED_INPUT.match(e.source.strip())
            if match:
                self._direct.append((i, int(match.group(2) or 1) - 1,
                                     float(match.group(1) or 1.0)))
            else:
                self._other.append(i)
        self.depends_on_u = bool(self._direct or self._other)
        self._base = np.zeros(len(self.expressions))
        self._jacobian = np.zeros((len(self.expressions), self.n_inputs))
        for i, channel, scale in self._direct:
            self._jacobian[i, channel] = scale
        self._k = 0
        self._sampler = None

    def begin(self, k: int, sampler: Callable) -> None:
        """Evaluate the inputs that do not depend on u(k) for step ``k``; ``sampler(kind,
        channel, lag, u_now)`` reads the history (lag 0 of u: ``u_now``)."""
        self._k, self._sampler = k, sampler
        zero = np.zeros(self.n_inputs)
        for i, e in enumerate(self.expressions):
            self._base[i] = e(k, lambda kind, ch, lag: sampler(kind, ch, lag, zero))

    def values(self, u: np.ndarray) -> np.ndarray:
        """p(k) at the candidate u(k), shape (n_in,)."""
        x = self._base.copy()
        for i, channel, scale in self._direct:
            x[i] = scale * u[channel]
        for i in self._other:
            x[i] = self._eval(i, u)
        return x

    def u_jacobian(self, u: np.ndarray) -> np.ndarray:
        """dp(k)/du(k), shape (n_in, n_inputs)."""
        if not self._other:
            return self._jacobian
        jac = self._jacobian.copy()
        for i in self._other:
            for j in range(self.n_inputs):
                h = 1e-6 * (1.0 + abs(float(u[j])))
                up, down = u.copy(), u.copy()
                up[j] += h
                down[j] -= h
                jac[i, j] = (self._eval(i, up) - self._eval(i, down)) / (2.0 * h)
        return jac

    def _eval(self, i: int, u: np.ndarray) -> float:
        sampler = self._sampler
        return self.expressions[i](self._k, lambda kind, ch, lag: sampler(kind, ch, lag, u))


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
    spec : :class:`fda_plant.scenario.SearchSpec`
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
