"""The network input vector p(k) as a function of the candidate u(k): what the search of u(k)
(3.10)-(3.15) moves, and what an NN nominal model or controller is fed."""
from __future__ import annotations

import re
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
    expressions : sequence of :class:`fda_core.expr.Expression`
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
