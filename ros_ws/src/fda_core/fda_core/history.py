"""Past outputs and inputs of a plant as the nodes see them, for safe expressions and NN inputs."""
from __future__ import annotations

from collections import deque

import numpy as np

from .models import history_rows


class SignalHistory:
    """y(k), y(k-1), ... and u(k-1), u(k-2), ..., newest first.

    During step k, ``y[0]`` is y(k) and ``u[0]`` is u(k-1): the input of step k is not decided
    yet. :meth:`sampler` reads them with the sample convention of :mod:`fda_core.expr`.

    Parameters
    ----------
    depth : int
        Samples kept of each signal.
    n_outputs, n_inputs : int
    y_initial : array_like
        y(0), y(-1), ...; y(0) itself arrives with the first sample, the older rows are kept.
    """

    def __init__(self, depth: int, n_outputs: int, n_inputs: int, y_initial=()) -> None:
        self.y = deque([np.zeros(n_outputs) for _ in range(depth)], maxlen=depth)
        self.u = deque([np.zeros(n_inputs) for _ in range(depth)], maxlen=depth)
        for i, row in enumerate(history_rows(y_initial, n_outputs)[1:depth]):
            self.y[i] = row.copy()

    def push_output(self, y) -> None:
        """Take y(k), shape (n_outputs,)."""
        self.y.appendleft(np.array(y, dtype=float))

    def push_input(self, u) -> None:
        """Take the applied u(k), shape (n_inputs,), once step k is decided."""
        self.u.appendleft(np.array(u, dtype=float))

    def sampler(self, offset: int):
        """Sample accessor ``(kind, channel, lag, u_now)`` as seen ``offset`` steps ago; u(k)
        (lag 0 at offset 0) is the candidate ``u_now`` of the decision being made."""
        y, u = self.y, self.u

        def sample(kind: str, channel: int, lag: int, u_now=None) -> float:
            if kind == 'y':
                return float(y[lag + offset][channel])
            at = lag + offset - 1
            return float(u_now[channel] if at < 0 else u[at][channel])
        return sample
