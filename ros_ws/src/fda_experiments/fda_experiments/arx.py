"""ARX identification of a nominal model from recorded samples (issue 19, point 3).

The model of one output y driven by n_u inputs u_1 … u_nu, with na past outputs and nb past
samples of every input::

    y(k+1) = sum_{i=0}^{na-1} a_i y(k-i) + sum_{j=1}^{nu} sum_{l=0}^{nb-1} b_{j,l} u_j(k-l) + c

fitted by linear least squares on the regressors of the recorded y and u (the input u(k) is the
one applied over [k, k+1), as PlantOutput.u_applied of sample k+1 reports it). The orders are
chosen on a validation split: the model run free over the held-out part (its own past outputs,
the recorded inputs) with the least RMS error, the smallest orders within ``tolerance`` of it
(a larger model that fits the noise better does not win). :meth:`ArxModel.expression` writes
the fitted model as a scenario expression (``plant.model: expression``), which the regulator
and the detector already take as their nominal model.

No rclpy here; the command line is :mod:`fda_experiments.identify`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from fda_core.models import ARX_MAX_LAGS


@dataclass(frozen=True)
class ArxModel:
    """y(k+1) = a · [y(k) … y(k−na+1)] + Σ_j b_j · [u_j(k) … u_j(k−nb+1)] + c.

    Parameters
    ----------
    a : ndarray, shape (na,)
        Output coefficients, a[i] multiplies y(k−i).
    b : ndarray, shape (nu, nb)
        Input coefficients, b[j, l] multiplies u_{j+1}(k−l).
    c : float
        Constant term (plant units).
    """

    a: np.ndarray
    b: np.ndarray
    c: float = 0.0

    @property
    def na(self) -> int:
        return len(self.a)

    @property
    def nb(self) -> int:
        return self.b.shape[1]

    @property
    def lag(self) -> int:
        """Samples of history one prediction needs."""
        return max(self.na, self.nb)

    def predict(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One-step predictions of y(k+1) for k = lag−1 … N−2, from the recorded y and u.

        Parameters
        ----------
        y : ndarray, shape (N,)
            Recorded output.
        u : ndarray, shape (N, nu)
            Recorded inputs, u[k] applied over [k, k+1).

        Returns
        -------
        ndarray, shape (N − lag,)
            The prediction of y[lag:], each from the samples before it.
        """
        phi, _ = regressors(y, u, na=self.na, nb=self.nb, lag=self.lag)
        return phi @ self.theta

    def free_run(self, y_start: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The model driven by the recorded inputs ``u`` alone, from the first ``lag`` outputs
        ``y_start`` (shape (lag,)); returns y, shape (N,), its first ``lag`` values y_start."""
        u = _inputs(u, len(u))
        y = np.empty(len(u))
        y[:self.lag] = y_start[:self.lag]
        for k in range(self.lag - 1, len(u) - 1):
            past_y = y[k - self.na + 1:k + 1][::-1]
            past_u = u[k - self.nb + 1:k + 1][::-1].T        # (nu, nb)
            y[k + 1] = self.a @ past_y + np.sum(self.b * past_u) + self.c
        return y

    @property
    def theta(self) -> np.ndarray:
        """The coefficients in the order of :func:`regressors`' columns."""
        return np.concatenate([self.a, self.b.ravel(), [self.c]])

    def plant_params(self, dt: float) -> dict:
        """The model as the ``plant.params`` of a ``plant.model: arx`` scenario (one input,
        nb = 1, na <= :data:`fda_core.models.ARX_MAX_LAGS`): what the regulator's laws invert.

        Raises
        ------
        ValueError
            If the model has more inputs, input lags or output lags than that.
        """
        if self.b.shape != (1, 1) or self.na > ARX_MAX_LAGS:
            raise ValueError(f'an arx plant takes one input, nb = 1 and na <= {ARX_MAX_LAGS}; '
                             f'this model has {self.b.shape[0]} input(s), nb = {self.nb}, '
                             f'na = {self.na}')
        params = {'dt': float(dt)}
        params.update({f'a{i + 1}': float(a) for i, a in enumerate(self.a)})
        params.update({'b': float(self.b[0, 0]), 'c': float(self.c)})
        return params

    def expression(self) -> str:
        """The model as a scenario expression of ``y(k-i)`` and ``u(k-l)`` (``u1``, ``u2`` …
        with several inputs): ``plant.equations`` of a ``plant.model: expression``."""
        terms = [f'{float(a)!r}*y(k{_lag(i)})' for i, a in enumerate(self.a)]
        names = ['u'] if self.b.shape[0] == 1 else [f'u{j + 1}' for j in range(self.b.shape[0])]
        for name, row in zip(names, self.b):
            terms += [f'{float(b)!r}*{name}(k{_lag(lag)})' for lag, b in enumerate(row)]
        terms.append(repr(float(self.c)))
        return ' + '.join(terms).replace('+ -', '- ')


def _lag(i: int) -> str:
    return f'-{i}' if i else ''


def _inputs(u: np.ndarray, n: int) -> np.ndarray:
    u = np.asarray(u, dtype=float)
    u = u.reshape(n, -1) if u.ndim != 2 else u
    if len(u) != n:
        raise ValueError(f'u has {len(u)} samples, y {n}')
    return u


def regressors(y: np.ndarray, u: np.ndarray, *, na: int, nb: int,
               lag: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares problem of an (na, nb) model: rows for k = lag−1 … N−2.

    Returns
    -------
    phi : ndarray, shape (N − lag, na + nu·nb + 1)
        y(k) … y(k−na+1), then u_1(k) … u_1(k−nb+1), …, then 1.
    target : ndarray, shape (N − lag,)
        y(k+1).
    """
    y = np.asarray(y, dtype=float)
    u = _inputs(u, len(y))
    lag = max(na, nb) if lag is None else lag
    ks = np.arange(lag - 1, len(y) - 1)
    cols = [y[ks - i] for i in range(na)]
    for j in range(u.shape[1]):
        cols += [u[ks - i, j] for i in range(nb)]
    cols.append(np.ones(len(ks)))
    return np.column_stack(cols), y[ks + 1]


def fit_arx(y: np.ndarray, u: np.ndarray, *, na: int, nb: int,
            noise_std: float = 0.0) -> ArxModel:
    """The (na, nb) ARX model of y and u by linear least squares (see :func:`regressors`).

    Rows with a non-finite entry (a sample missing, a command that came late: NaN in y or u)
    are left out. With ``noise_std`` s > 0, white measurement noise of variance s^2 on y is
    compensated: it inflates each y-lag diagonal entry of phi'phi by n s^2 and, left alone,
    drags the y coefficients towards 0 (a slow excitation, where y(k) ~ K u(k), suffers most);
    theta = (phi'phi - n s^2 I_y)^-1 phi' target is the bias-compensated least squares
    estimate (Soderstrom & Stoica, System Identification, sec. 7.6), consistent for white
    noise since y(k+1)'s own noise is uncorrelated with the regressors.

    Raises
    ------
    ValueError
        If there are fewer usable rows than coefficients, na, nb < 1, or ``noise_std`` is
        negative or leaves the corrected normal equations singular.
    """
    if na < 1 or nb < 1:
        raise ValueError(f'orders must be >= 1, got na={na}, nb={nb}')
    if not noise_std >= 0:
        raise ValueError(f'noise_std must be >= 0, got {noise_std!r}')
    phi, target = regressors(y, u, na=na, nb=nb)
    ok = np.isfinite(target) & np.all(np.isfinite(phi), axis=1)
    phi, target = phi[ok], target[ok]
    if len(target) <= phi.shape[1]:
        raise ValueError(f'{len(target)} usable samples for {phi.shape[1]} coefficients')
    if noise_std == 0:
        theta = np.linalg.lstsq(phi, target, rcond=None)[0]
    else:
        normal = phi.T @ phi
        normal[np.arange(na), np.arange(na)] -= len(target) * noise_std ** 2
        if not np.all(np.linalg.eigvalsh(normal) > 0):
            raise ValueError(f'noise_std {noise_std:g} exceeds what the data can hold')
        theta = np.linalg.solve(normal, phi.T @ target)
    nu = _inputs(u, len(y)).shape[1]
    return ArxModel(a=theta[:na], b=theta[na:na + nu * nb].reshape(nu, nb), c=float(theta[-1]))


def held(u: np.ndarray) -> np.ndarray:
    """``u`` with each non-finite sample replaced by the last finite one before it (0 at the
    start): a command that came late leaves the driver holding the one before."""
    u = np.asarray(u, dtype=float)
    flat = u.reshape(len(u), -1)
    rows = np.arange(len(u))[:, None]
    last = np.maximum.accumulate(np.where(np.isfinite(flat), rows, -1), axis=0)
    filled = np.where(last >= 0, flat[np.maximum(last, 0), np.arange(flat.shape[1])], 0.0)
    return filled.reshape(u.shape)


def free_run_rms(model: ArxModel, y: np.ndarray, u: np.ndarray) -> float:
    """RMS error of the model run free over y, u from y's first ``lag`` samples."""
    with np.errstate(all='ignore'):   # an unstable candidate runs off to inf: it loses
        run = model.free_run(np.asarray(y, dtype=float), held(u))
        return float(np.sqrt(np.mean((run[model.lag:] - y[model.lag:]) ** 2)))


def select_orders(y: np.ndarray, u: np.ndarray, *, max_na: int = 4, max_nb: int = 4,
                  split: float = 0.7, tolerance: float = 0.01,
                  noise_std: float = 0.0) -> tuple[ArxModel, list]:
    """Fit every (na, nb) up to the maxima on the first ``split`` of the samples, score each by
    its free-run RMS error on the rest, and keep the smallest na + nb whose score is within
    ``tolerance`` (relative) of the best. ``noise_std``: see :func:`fit_arx`.

    Returns
    -------
    model : ArxModel
        The chosen orders, refitted on the first part only (the rest stays held out).
    table : list of dict
        ``{'na', 'nb', 'one_step_rms', 'free_run_rms'}`` of every candidate (validation part).
    """
    y = np.asarray(y, dtype=float)
    u = _inputs(u, len(y))
    cut = int(split * len(y))
    table = []
    for na in range(1, max_na + 1):
        for nb in range(1, max_nb + 1):
            try:
                model = fit_arx(y[:cut], u[:cut], na=na, nb=nb, noise_std=noise_std)
            except ValueError:       # the compensation leaves this order singular: it loses
                continue
            table.append({'na': na, 'nb': nb, **validation_errors(model, y[cut:], u[cut:])})
    if not table:
        raise ValueError('no order could be fitted')
    chosen = smallest_within(table, tolerance, size=lambda r: (r['na'] + r['nb'],
                                                               r['free_run_rms']))
    return fit_arx(y[:cut], u[:cut], na=chosen['na'], nb=chosen['nb'],
                   noise_std=noise_std), table


def smallest_within(table, tolerance: float, *, size, floor: float = 0.0) -> dict:
    """The row of ``table`` least by ``size`` among those whose ``free_run_rms`` is within
    ``tolerance`` (relative) plus ``floor`` (absolute) of the best: a larger model that only
    fits the noise better does not win."""
    limit = min(row['free_run_rms'] for row in table) * (1 + tolerance) + floor
    return min((r for r in table if r['free_run_rms'] <= limit), key=size)


def validation_errors(model: ArxModel, y: np.ndarray, u: np.ndarray) -> dict:
    """``one_step_rms`` (rows with finite entries) and ``free_run_rms`` (inf if the model runs
    off) of ``model`` on held-out y, u (output units)."""
    with np.errstate(all='ignore'):
        one_step = model.predict(y, u) - y[model.lag:]
    one_step = one_step[np.isfinite(one_step)]
    free = free_run_rms(model, y, u)
    return {'one_step_rms': float(np.sqrt(np.mean(one_step ** 2))) if one_step.size
            else float('inf'), 'free_run_rms': free if np.isfinite(free) else float('inf')}
