"""Training-free estimates of a failure as a lumped disturbance, the classical baselines of
fault-tolerant control: laws 'tde' and 'adrc' of the on-line regulator.

Both read the plant, per controlled output c, as

    y_c(k+1) = N_c(k) + d_c(k),                                                    (D.1)

N_c(k) the nominal model's prediction N^y(k+1) at the u(k) the plant applied (the known part)
and d_c(k) everything it does not explain: the failure, unmodelled dynamics, noise. What they
receive each step k is the residual

    rho_c(k) = y_c(k) - N_c(k-1) = d_c(k-1),                                        (D.2)

the measured output less the nominal model's prediction of it made at k-1 (the regulator keeps
that prediction), and what they give is d_hat_c(k), the estimate of d_c(k) the law cancels in
u(k):

- :class:`TimeDelayEstimator`, time-delay estimation (Youcef-Toumi & Ito 1990, J. Dyn. Syst.
  Meas. Control 112(1):133-142): d_hat(k) = rho(k), the disturbance of one step ago, optionally
  low-pass filtered;
- :class:`ExtendedStateObserver`, the discrete linear extended state observer of ADRC (Han
  2009, IEEE TIE 56(3)) on top of the known N, its gains placed by the observer bandwidth
  (Gao 2003, ACC): every observer pole at z = exp(-omega_o dt).

Everything here is pure numpy and per channel: arrays of shape (n_c,), n_c the controlled
outputs, in the output's units.
"""
from __future__ import annotations

import math

import numpy as np

ESO_ORDERS = (2, 3)


class TimeDelayEstimator:
    """d_hat(k) = rho(k) of (D.2), the time-delay estimate, through the first-order low-pass
    filter

        d_f(k) = beta d_f(k-1) + (1 - beta) rho(k),    d_f = 0 before the first residual,

    (beta = 0: no filter, the estimate is last step's residual itself). The filter trades
    measurement noise for lag: its DC gain is 1, its time constant -dt / ln(beta).

    Parameters
    ----------
    n_channels : int
        n_c, the controlled outputs.
    beta : float
        The filter's pole, 0 <= beta < 1.

    Attributes
    ----------
    estimate : ndarray, shape (n_c,)
        d_hat(k) after the last :meth:`update` (zeros before any).
    """

    def __init__(self, n_channels: int, *, beta: float = 0.0) -> None:
        if not 0.0 <= beta < 1.0:
            raise ValueError(f'the filter pole must satisfy 0 <= beta < 1, got {beta}')
        self.beta = float(beta)
        self.n_channels = int(n_channels)
        self.reset()

    def reset(self) -> None:
        """Forget every residual: the estimate is zero again."""
        self.estimate = np.zeros(self.n_channels)

    def update(self, residual) -> np.ndarray:
        """Take rho(k) (shape (n_c,)); returns d_hat(k), shape (n_c,)."""
        rho = np.asarray(residual, dtype=float).reshape(self.n_channels)
        self.estimate = self.beta * self.estimate + (1.0 - self.beta) * rho
        return self.estimate

    def innovation(self, residual) -> np.ndarray:
        """rho(k) - d_hat(k-1), shape (n_c,): the error of last step's estimate, i.e. of the
        prediction N(k-1) + d_hat(k-1) of y(k). Call before :meth:`update` of rho(k)."""
        return np.asarray(residual, dtype=float).reshape(self.n_channels) - self.estimate

    def hold(self) -> None:
        """No residual this step (a sensor fault): the estimate is kept."""


def observer_gains(order: int, pole: float) -> np.ndarray:
    """The gains L of the ESO of ``order`` n (:class:`ExtendedStateObserver`) that put all n
    poles of its error dynamics at z = ``pole``. Shape (n,).

    The error e = x - x_hat evolves as e(k+1) = (A - L C) e(k), with, for n = 2 (states y,
    d) and n = 3 (states y, d, r),

        A2 = [[0, 1],     A3 = [[0, 1, 0],     C = [1, 0(, 0)].
              [0, 1]],          [0, 1, 1],
                                [0, 0, 1]],

    Expanding det(zI - A + L C) along its first column:

        n = 2:  (z + l1)(z - 1) + l2
              = z^2 + (l1 - 1) z + (l2 - l1),
        n = 3:  (z + l1)(z - 1)^2 + l2 (z - 1) + l3
              = z^3 + (l1 - 2) z^2 + (1 - 2 l1 + l2) z + (l1 - l2 + l3).

    Equating the coefficients with (z - p)^2 = z^2 - 2p z + p^2 and
    (z - p)^3 = z^3 - 3p z^2 + 3p^2 z - p^3:

        n = 2:  l1 = 1 - 2p,  l2 = (1 - p)^2;
        n = 3:  l1 = 2 - 3p,  l2 = 3 (1 - p)^2,  l3 = (1 - p)^3.
    """
    p = float(pole)
    if order == 2:
        return np.array([1.0 - 2.0 * p, (1.0 - p) ** 2])
    if order == 3:
        return np.array([2.0 - 3.0 * p, 3.0 * (1.0 - p) ** 2, (1.0 - p) ** 3])
    raise ValueError(f'the ESO order is one of {ESO_ORDERS}, got {order}')


def bandwidth_pole(bandwidth: float, dt: float) -> float:
    """z = exp(-omega_o dt): the discrete pole of the continuous observer bandwidth
    ``bandwidth`` omega_o (rad/s) at the sampling period ``dt`` (s)."""
    return math.exp(-float(bandwidth) * float(dt))


class ExtendedStateObserver:
    """The discrete linear ESO of ADRC on top of the known nominal part N, one per channel.

    The observer's model of (D.1) is a constant disturbance (order 2: states y, d) or a ramp
    (order 3, for incipient failures: states y, d and r, d's change per step):

        y(k+1) = N(k) + d(k),   d(k+1) = d(k) (+ r(k)),   r(k+1) = r(k).

    The predictor form with the innovation e(k) = y(k) - y_hat(k):

        y_hat(k+1) = N(k) + d_hat(k) + l1 e(k),
        d_hat(k+1) = d_hat(k) (+ r_hat(k)) + l2 e(k),
        r_hat(k+1) = r_hat(k) + l3 e(k),

    the gains L of :func:`observer_gains`, every pole of the error dynamics A - L C at z = p.
    The estimate the law cancels in u(k) is the observer's own prediction of y(k+1) less the
    known part, D(k) = y_hat(k+1) - N(k) = d_hat(k) + l1 e(k). As y_hat(k) = N(k-1) + D(k-1),
    the innovation is e(k) = rho(k) - D(k-1) with rho of (D.2): the observer runs on the
    residual alone, and N(k) never needs to be known before u(k) is. With p = 0 and order 2 it
    is the time-delay estimate, D(k) = rho(k) (deadbeat).

    Parameters
    ----------
    n_channels : int
        n_c, the controlled outputs.
    order : int
        2 or 3 (:data:`ESO_ORDERS`).
    pole : float
        p, 0 <= p < 1; from a bandwidth omega_o (rad/s), ``bandwidth_pole(omega_o, dt)``.

    Attributes
    ----------
    gains : ndarray, shape (order,)
        L.
    state : ndarray, shape (order, n_c)
        Rows D(k) (the y row less N), d_hat(k+1), (r_hat(k+1)) after the last update.
    """

    def __init__(self, n_channels: int, *, order: int = 2, pole: float = 0.5) -> None:
        if not 0.0 <= pole < 1.0:
            raise ValueError(f'the observer pole must satisfy 0 <= p < 1, got {pole}')
        self.order = int(order)
        self.pole = float(pole)
        self.gains = observer_gains(self.order, self.pole)
        self.n_channels = int(n_channels)
        self.transition = np.eye(self.order, k=1) + np.diag([0.0] + [1.0] * (self.order - 1))
        self.reset()

    def reset(self) -> None:
        """Start over from x_hat = 0 (no disturbance)."""
        self.state = np.zeros((self.order, self.n_channels))

    @property
    def estimate(self) -> np.ndarray:
        """D(k) = d_hat(k) + l1 e(k), shape (n_c,): the disturbance on y(k+1)."""
        return self.state[0]

    def error_matrix(self) -> np.ndarray:
        """A - L C, shape (order, order): the error dynamics e(k+1) = (A - L C) e(k)."""
        return self.transition - np.outer(self.gains, np.eye(self.order)[0])

    def innovation(self, residual) -> np.ndarray:
        """e(k) = rho(k) - D(k-1), shape (n_c,): the error of the observer's prediction of
        y(k). Call before :meth:`update` of rho(k)."""
        return np.asarray(residual, dtype=float).reshape(self.n_channels) - self.state[0]

    def update(self, residual) -> np.ndarray:
        """Take rho(k) (shape (n_c,)): correct on e(k) and predict one step (the y row
        without N(k)). Returns D(k), shape (n_c,)."""
        e = self.innovation(residual)
        self.state = self.transition @ self.state + np.outer(self.gains, e)
        return self.state[0]

    def hold(self) -> None:
        """No measurement this step (a sensor fault): predict without correction, as if
        y(k) had been y_hat(k)."""
        self.state = self.transition @ self.state


class DisturbanceSource:
    """The estimate the on-line regulator acts on under laws 'tde' and 'adrc', in place of
    the NN estimator NF: the estimator observes every step from step 1 on (the ESO has
    converged when the alarm comes), and the law applies its estimate while the source is
    engaged, from the first alarm (Fig. 3.2) or through each unanticipated episode
    (chapter VI).

    Parameters
    ----------
    estimator : TimeDelayEstimator or ExtendedStateObserver

    Attributes
    ----------
    running : bool
        Engaged: the on-line regulator acts on the estimate.
    start_step, first_start_step : int
        The step of the last engagement and of the first one (-1: none yet).
    innovation : list of float
        The error of the last prediction of y(k), per controlled output, before the update
        with rho(k) ([] when the step had no residual).
    """

    def __init__(self, estimator) -> None:
        self.estimator = estimator
        self.running = False
        self.start_step = -1
        self.first_start_step = -1
        self.innovation: list = []

    @property
    def estimate(self) -> np.ndarray:
        """d_hat(k) for u(k), shape (n_c,)."""
        return self.estimator.estimate

    def observe(self, residual: np.ndarray) -> None:
        """Take rho(k) of (D.2), shape (n_c,)."""
        self.innovation = self.estimator.innovation(residual).tolist()
        self.estimator.update(residual)

    def hold(self) -> None:
        """No usable residual this step (a sensor fault, or the history still holds one)."""
        self.innovation = []
        self.estimator.hold()

    def start(self, step: int) -> None:
        """Engage at ``step``; an estimate that went non-finite starts over from zero."""
        if not np.all(np.isfinite(self.estimator.estimate)):
            self.estimator.reset()
        self.running = True
        self.start_step = step
        if self.first_start_step < 0:
            self.first_start_step = step

    def stop(self) -> None:
        """Disengage (the diagnosis recognized the failure); the estimator goes on
        observing."""
        self.running = False


def make_disturbance_source(regulator, *, n_channels: int, dt: float):
    """The :class:`DisturbanceSource` of law ``regulator.law`` ('tde' or 'adrc') of the
    regulator spec ``regulator`` (:class:`fda_regulator.spec.RegulatorSpec`) at the period
    ``dt`` (s); None for the laws of the NN estimator."""
    if regulator.law == 'tde':
        return DisturbanceSource(TimeDelayEstimator(n_channels, beta=regulator.tde.filter))
    if regulator.law == 'adrc':
        adrc = regulator.adrc
        return DisturbanceSource(ExtendedStateObserver(
            n_channels, order=adrc.order, pole=bandwidth_pole(adrc.bandwidth, dt)))
    return None
