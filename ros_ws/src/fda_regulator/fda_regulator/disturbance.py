"""Training-free estimates of a failure as a lumped disturbance, the classical baselines of
fault-tolerant control: laws 'tde' and 'adrc' of the on-line regulator; and the
correction of law 'nf_tde' (:class:`ResidualCorrection`), which adds one to NF.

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
from collections import deque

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

    A vector of poles, one per channel, gives the gains of each: shape (n, n_c).
    """
    p = float(pole) if np.ndim(pole) == 0 else np.asarray(pole, dtype=float)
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

    def update(self, residual, *, pole=None) -> np.ndarray:
        """Take rho(k) (shape (n_c,)): correct on e(k) and predict one step (the y row
        without N(k)). ``pole``: this step's pole per channel (shape (n_c,)) in place of
        ``self.pole`` (a time-varying observer). Returns D(k), shape (n_c,)."""
        e = self.innovation(residual)
        correction = (np.outer(self.gains, e) if pole is None
                      else observer_gains(self.order, pole) * e)
        self.state = self.transition @ self.state + correction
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


def local_level_gain(change_variance: float, noise_variance: float) -> float:
    """K, the steady-state Kalman gain of the local-level model

        c(k+1) = c(k) + w(k),   z(k) = c(k) + v(k),   var w = q, var v = r,

    whose filter is c_hat(k) = c_hat(k-1) + K (z(k) - c_hat(k-1)), i.e. the low-pass filter of
    :class:`TimeDelayEstimator` with beta = 1 - K. The prior variance P of the steady state
    solves the Riccati equation P = P - P^2 / (P + r) + q, i.e. P^2 - q P - q r = 0:

        P = (q + sqrt(q^2 + 4 q r)) / 2,    K = P / (P + r).

    r = 0 (no noise): K = 1, the filter is the identity (the raw time-delay estimate); q = 0
    (nothing to track): K = 0. For small q / r, K ~ sqrt(q / r)."""
    q, r = float(change_variance), float(noise_variance)
    if r <= 0.0:
        return 1.0
    p = 0.5 * (q + math.sqrt(q * q + 4.0 * q * r))
    return p / (p + r)


# q / r of the local-level model when no change variance is given: K = 0.27 wherever there is
# noise (measured best on the NARMA plant at 4e-4 and the motor at 4 rpm^2, where the best
# absolute q, 1e-4 and 1 rpm^2, are both about r / 10), K = 1 without
CHANGE_TO_NOISE = 0.1
# sigma = MAD_SCALE * median |x - median x| for Gaussian x: 1 / Phi^-1(3/4)
MAD_SCALE = 1.482602218505602


class NoiseVariance:
    """A robust variance of the residuals rho(k) of (D.2), per channel, while the plant is
    taken as healthy (before the first alarm): in case 1, with an exact nominal model, they
    are the measurement noise as it enters rho (noise-free: exactly 0); with an NN nominal
    model they include its error. The detector raises the alarm some steps after the onset,
    so the last residuals already carry the failure: the variance is taken from the median
    absolute deviation of the last ``memory`` residuals, (MAD_SCALE * MAD)^2, which a few
    such samples do not move (the sample variance would: on 4.1.2.1, noise-free, 3.4e-4 from
    the one faulty residual before the alarm at 21).

    Attributes
    ----------
    count : int
        Residuals taken.
    """

    def __init__(self, n_channels: int, *, memory: int = 500) -> None:
        self.count = 0
        self.n_channels = int(n_channels)
        self._samples: deque = deque(maxlen=int(memory))

    def add(self, residual) -> None:
        """Take rho(k), shape (n_c,); a non-finite one is skipped."""
        x = np.asarray(residual, dtype=float).reshape(self.n_channels)
        if np.all(np.isfinite(x)):
            self.count += 1
            self._samples.append(x)

    @property
    def variance(self) -> np.ndarray:
        """(MAD_SCALE * MAD)^2 per channel, shape (n_c,); zeros before two residuals."""
        if len(self._samples) < 2:
            return np.zeros(self.n_channels)
        x = np.array(self._samples)
        mad = np.median(np.abs(x - np.median(x, axis=0)), axis=0)
        return (MAD_SCALE * mad) ** 2


class ResidualCorrection:
    """Law 'nf_tde': what the on-line NN estimator NF misses, estimated from the residual as
    the training-free laws do. The law cancels

        d_hat(k) = NF(k+1) + c(k),                                                  (D.3)

    NF(k+1) NF's estimate for y(k+1) (at the candidate u(k)) and c(k) the correction, from
    rho(k) of (D.2) and NF_prev(k), NF's estimate for step k made at k-1 (at the u(k-1)
    applied), in one of two ways:

    - noise-free (r = 0): c(k) = L(k) - NF_prev(k), L(k) the level of rho of an extended
      state observer (:class:`ExtendedStateObserver`, the one of law 'adrc') whose pole
      follows how far NF's predicted change of the failure has come true (the weight w of
      :class:`ChangeWeight`):

          p(k) = p_o (1 - w(k-1)),                                                 (D.4)

      p_o the ADRC observer's own pole. Where NF predicts nothing (w = 0, its warm-up, a
      failure it has not learned) the level is ADRC's estimate, whose lag damps a failure
      that feeds back through y; where NF predicts the change (w = 1) the pole is 0, the
      level is rho(k) itself, the time-delay estimate, and NF's predicted change removes its
      lag: d_hat(k) = rho(k) + [NF(k+1) - NF_prev(k)];
    - under measurement noise (r > 0): the filter of :class:`TimeDelayEstimator` on NF's
      one-step error,

          c(k) = c(k-1) + K [rho(k) - NF_prev(k) - c(k-1)],                        (D.4n)

      K the steady-state gain of :func:`local_level_gain` with r and q
      ``change_variance``, per channel; the law then inverts at the first law's target
      Desire(k) (:meth:`fda_regulator.online_law.OnlineLaw.combined`).

    r is the variance of the residuals before the first alarm (:class:`NoiseVariance`; or a
    given one); an estimate below ``noise_floor`` is taken as 0 (an analytic nominal model's
    rounding: nothing a filter should wait for; with an NN model the regulator sets no floor,
    and the fit error is filtered as noise). Before NF drives or
    after it diverged, NF_prev = NF = 0 and the correction alone is cancelled.

    Parameters
    ----------
    n_channels : int
        n_c, the controlled outputs.
    change_variance : float or None
        q >= 0, the variance of the change per step of what NF misses (plant units^2);
        None: CHANGE_TO_NOISE r, a fixed signal-to-noise ratio (K = 0.27 under any noise).
    noise_variance : float or None
        r >= 0; None: estimated from the residuals before the first alarm, and after it
        until ``min_samples`` residuals are in.
    min_samples : int
        The fewest residuals the noise estimate is taken from.
    observer_pole : float
        p_o, 0 <= p_o < 1.
    observer_order : int
        The level observer's order (:data:`ESO_ORDERS`).
    noise_floor : float or array of shape (n_c,)
        The least estimated r taken as noise (plant units^2).
    """

    def __init__(self, n_channels: int, *, change_variance: float | None = None,
                 noise_variance: float | None = None, min_samples: int = 20,
                 observer_pole: float = 0.0, observer_order: int = 2,
                 noise_floor=0.0) -> None:
        self.n_channels = int(n_channels)
        self.min_samples = int(min_samples)
        self.fixed_change = None if change_variance is None else float(change_variance)
        self.noise = None if noise_variance is not None else NoiseVariance(n_channels)
        self.noise_variance = np.full(self.n_channels, float(noise_variance or 0.0))
        self.noise_floor = np.broadcast_to(np.asarray(noise_floor, dtype=float),
                                           (self.n_channels,)).copy()
        self.gain = self._gain()
        self.level = ExtendedStateObserver(self.n_channels, order=observer_order,
                                           pole=observer_pole)
        self.correction = np.zeros(self.n_channels)
        self.weight = ChangeWeight(self.n_channels)
        self._pole_weight = np.zeros(self.n_channels)   # w(k-1) of (D.4)
        self.started = False
        self.with_nf = False

    def _gain(self) -> np.ndarray:
        return np.array([local_level_gain(q, r)
                         for q, r in zip(self.change_variance, self.noise_variance)])

    @property
    def change_variance(self) -> np.ndarray:
        """q per channel, shape (n_c,): the given one, else CHANGE_TO_NOISE r."""
        if self.fixed_change is not None:
            return np.full(self.n_channels, self.fixed_change)
        return CHANGE_TO_NOISE * self.noise_variance

    @property
    def estimate(self) -> np.ndarray:
        """c(k), shape (n_c,)."""
        return self.correction

    @property
    def noisy(self) -> bool:
        """The noise dominates what the correction tracks, r > q (K < (sqrt(5) - 1) / 2)
        on some channel (with q = CHANGE_TO_NOISE r: wherever r > 0)."""
        return bool(np.any(self.noise_variance > self.change_variance))

    def calibrate(self, residual) -> None:
        """rho(k) before the first alarm: into the level observer (it has converged when the
        alarm comes, as ADRC's has) and the noise estimate; after the alarm into the noise
        estimate until ``min_samples`` are in (an alarm the noise itself raised comes after
        a few steps; the robust estimate of :class:`NoiseVariance` bears the failure's
        first samples), K following the estimate."""
        if not self.started:
            self.level.update(residual)
        noise = self.noise
        if noise is None or self.started and noise.count >= self.min_samples:
            return
        noise.add(residual)
        if self.started:
            self._settle()

    def hold(self) -> None:
        """No usable residual this step (a sensor fault): the level observer predicts
        without correction."""
        self.level.hold()

    def start(self) -> None:
        """The first alarm: K from the noise estimate so far."""
        if not self.started and self.noise is not None:
            self._settle()
        self.started = True

    def _settle(self) -> None:
        variance = self.noise.variance
        self.noise_variance = np.where(variance > self.noise_floor, variance, 0.0)
        self.gain = self._gain()

    def update(self, residual, nf_previous=None, nf_next=None) -> np.ndarray:
        """c(k) of (D.4) or (D.4n) with rho(k) and NF_prev(k) (None: NF does not drive,
        NF_prev = 0), and the weight w(k) of NF's predicted change NF(k+1) - NF_prev(k),
        ``nf_next`` NF(k+1) at u(k-1) (:class:`ChangeWeight`); ``nf_next`` None while NF
        drives (the search of cases 2-4, NF's change taken whole): w = 1. Returns the shift
        s, shape (n_c,), of the estimate the law cancels,

            d_hat(k) = NF(k+1) + s,   s = c(k) - (1 - w) [NF(k+1) - NF_prev(k)],     (D.5)

        NF(k+1) and its change in the s taken at u(k-1): at u(k-1) the level c(k) + NF_prev(k)
        plus w times NF's predicted change, and NF's dependence on u(k) whole. Under noise
        NF's change is taken whole (w = 1: the noise in NF's inputs dilutes the slope
        towards 0, errors in x, and the filtered level lags)."""
        rho = np.asarray(residual, dtype=float).reshape(self.n_channels)
        with_nf = nf_previous is not None
        nf_prev = (np.asarray(nf_previous, dtype=float).reshape(self.n_channels) if with_nf
                   else np.zeros(self.n_channels))
        self.correction = self._correction(rho, nf_prev, first_with_nf=with_nf and not
                                           self.with_nf)
        self.with_nf = with_nf
        if not with_nf or nf_next is None:
            self.weight.update(residual, None)
            self._pole_weight = np.full(self.n_channels, 1.0 if with_nf else 0.0)
            return self.correction
        change = np.asarray(nf_next, dtype=float).reshape(self.n_channels) - nf_prev
        w = self._pole_weight = self.weight.update(residual, change)
        return self.correction if self.noisy else self.correction - (1.0 - w) * change

    def _correction(self, rho: np.ndarray, nf_prev: np.ndarray, *,
                    first_with_nf: bool) -> np.ndarray:
        """c(k): (D.4) noise-free, else (D.4n), which the first step with NF after steps
        without it starts at rho(k) - NF_prev(k), so NF's estimate is not counted twice."""
        if not self.noisy:
            level = self.level.update(rho, pole=self.level.pole * (1.0 - self._pole_weight))
            if not np.all(np.isfinite(level)):
                self.level.reset()
                level = self.level.update(rho)
            return level - nf_prev
        z, c = rho - nf_prev, self.correction
        if first_with_nf or not np.all(np.isfinite(c)):
            return z.copy()
        return c + self.gain * (z - c)


class ChangeWeight:
    """How far NF's predicted change of the failure over a step has come true lately: the
    least-squares slope, with forgetting factor lambda, of the residual's change on NF's
    prediction of it, clipped to [0, 1],

        w(k) = clip( sum_i lambda^i x(k-1-i) (rho(k-i) - rho(k-1-i))
                     / sum_i lambda^i x(k-1-i)^2,  0, 1 ),                          (D.6)

    x(k) = NF(k+1) - NF_prev(k) the change NF predicts at step k for rho(k+1) - rho(k)
    (rho(k+1) = d(k), rho(k) = d(k-1) by (D.2)). w = 0 with no evidence yet (the
    time-delay estimate alone), or where no change came (a false alarm: rho stays 0 whatever
    NF's random start predicts); w ~ 1 where NF has learned the failure's shape.

    Parameters
    ----------
    n_channels : int
    memory : float
        lambda, 0 < lambda < 1 (1 / (1 - lambda) steps).
    """

    def __init__(self, n_channels: int, *, memory: float = 0.95) -> None:
        self.memory = float(memory)
        self._sxy = np.zeros(int(n_channels))
        self._sxx = np.zeros(int(n_channels))
        self._rho = None
        self._change = None
        self.value = np.zeros(int(n_channels))

    def update(self, residual, change) -> np.ndarray:
        """Take rho(k) and x(k) (None: NF predicted nothing this step); returns w(k) from
        the pairs up to (x(k-1), rho(k) - rho(k-1)), shape (n_c,)."""
        rho = np.asarray(residual, dtype=float).reshape(self._sxy.shape)
        if self._rho is not None and self._change is not None:
            x, step = self._change, rho - self._rho
            if np.all(np.isfinite(x * step)):
                lam = self.memory
                self._sxy = lam * self._sxy + x * step
                self._sxx = lam * self._sxx + x * x
        positive = self._sxx > 0.0
        slope = np.divide(self._sxy, self._sxx, out=np.zeros_like(self._sxy), where=positive)
        self.value = np.clip(slope, 0.0, 1.0)
        self._rho = rho
        self._change = None if change is None else np.asarray(change, dtype=float)
        return self.value


def make_correction(regulator, *, n_channels: int, dt: float, noise_floor=0.0):
    """The :class:`ResidualCorrection` of law 'nf_tde' of the regulator spec ``regulator`` at
    the period ``dt`` (s), its level observer that of ``regulator.adrc``; None for the other
    laws."""
    if regulator.law != 'nf_tde':
        return None
    spec, adrc = regulator.nf_tde, regulator.adrc
    return ResidualCorrection(n_channels, change_variance=spec.change_variance,
                              noise_variance=spec.noise_variance,
                              observer_pole=bandwidth_pole(adrc.bandwidth, dt),
                              observer_order=adrc.order, noise_floor=noise_floor)
