"""Reference models producing the desired trajectory y_d(k)."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from fda_core.expr import Expression, evaluate_series


def filtered_reference(r: Expression, a: Sequence[float], steps: int,
                       yd_initial: Sequence[float] = ()) -> np.ndarray:
    """Desired output of the reference model of section 4.1.1.

    y_d(k+1) = a[0] y_d(k) + a[1] y_d(k-1) + ... + r(k), e.g. a = (0.6, 0.2),
    r(k) = 0.2 sin(k pi / 100).

    Returns
    -------
    ndarray, shape (steps + 2,)
        y_d(0) ... y_d(steps + 1) (plant units); y_d(0), y_d(-1), ... from ``yd_initial`` (else 0).
    """
    order = len(a)
    hist = [float(v) for v in yd_initial][:max(order, 1)]
    hist += [0.0] * (max(order, 1) - len(hist))  # hist[0] = y_d(0), hist[1] = y_d(-1)
    rk = evaluate_series(r, range(steps + 1))
    out = np.empty(steps + 2)
    out[0] = hist[0]
    for k in range(steps + 1):
        nxt = sum(a[i] * hist[i] for i in range(order)) + rk[k]
        hist = [nxt] + hist[:-1]
        out[k + 1] = nxt
    return out
