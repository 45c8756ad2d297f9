"""On-line estimator of the failure dynamics trained by Levenberg-Marquardt with Bayesian
regularization (MATLAB's ``trainbr``: Foresee & Hagan 1997, MacKay 1992) on a time-shifting
window of the last j samples, the set B of (3.25) (sections 3.1.1 and 4.2).

The network has one hidden layer of tanh units and a linear output layer. It minimizes

    F(w) = beta * E_D + alpha * E_W,   E_D = sum_n,o e_no^2,   E_W = sum_i w_i^2,

with e = output - target over all N_e = N * n_out residuals, and re-estimates alpha, beta and
the effective number of parameters gamma after every LM iteration (the evidence updates).

Parameter vector layout (``LmbrNetwork.parameters``, length ``n_h*(n_in+1) + n_out*(n_h+1)``):
the hidden layer as an (n_h, n_in + 1) row-major block, each row the weights of one hidden
unit followed by its bias, then the output layer as an (n_out, n_h + 1) block laid out the same
way. The fit runs every control step, so its hot path is a fixed sequence of numpy calls on
preallocated work arrays: an analytic Jacobian, no Python loop over samples.

Four guards go beyond trainbr, all needed by the on-line, warm-started use on tiny windows
(see ``LmbrOptions``): a cap on alpha / beta; a starting beta that does not depend on the
target's units; a fresh start challenging, by its evidence, a fit that has collapsed to a
moving average; and the restart of a network whose hidden layer the evidence updates have
switched off for good. Besides trainbr's damping schedule (mu / 10
after a success, x 10 after a failed trial) the gain-ratio schedule of Nielsen (1999) is
available (``LmbrOptions.damping``); it fits the same objective with the same evidence updates.
"""
from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

STOP_REASONS = ('iterations', 'gradient', 'objective', 'mu_max', 'nonfinite')
DAMPING_SCHEDULES = ('matlab', 'gain_ratio', 'scaled_gain_ratio')
INITIAL_BETAS = ('scale_free', 'trainbr')

_MU_MIN = 1e-20        # trainbr: mu never falls below this
_SS_FLOOR = 1e-100     # floor of E_D and E_W in alpha, beta (keeps both finite)
_NU_FLOOR = 1e-3       # floor of N_e - gamma, the residual degrees of freedom, in beta
_GAMMA_FLOOR = 1e-12   # floor of gamma, so that alpha stays > 0
_ROUNDING = 1e-14      # relative decrease of F below which a trial cannot be resolved
_D_FLOOR = 1e-12       # 'scaled_gain_ratio' without alpha: D_i >= this * max D (MINPACK: 1)


@dataclass(frozen=True)
class LmbrOptions:
    """Settings of the LM / Bayesian-regularization fit (defaults: MATLAB's trainbr).

    Attributes
    ----------
    max_iterations : int
        LM iterations (accepted steps) per ``fit`` call; bounded for on-line use.
    mu_initial, mu_decrease, mu_increase, mu_max : float
        Marquardt damping: start value, factor on a successful step, factor on a failed trial
        (the three of damping 'matlab'), and the value above which the fit gives up (stop
        'mu_max', both schedules).
    min_gradient : float
        Stop when the norm of the gradient of F, 2 (beta J^T e + alpha w), is below this.
    objective_tolerance : float
        Stop when an iteration decreases F by less than this fraction of F (0: off).
    regularization : bool
        False: plain LM on the SSE (alpha = 0, beta = 1, no evidence updates).
    reset_mu : bool
        True: every ``fit`` call starts from the initial mu (``mu_initial``, or mu_tau's rule
        under 'gain_ratio') as MATLAB's train() does. False (default): mu is warm-started
        from the previous call like the weights, alpha and beta (it is still reset once it has
        exceeded ``mu_max``).
    max_alpha_ratio : float
        Cap on alpha / (beta N), N the samples in the window (not in MATLAB; inf disables it).
        On a window without significant structure the evidence updates drive alpha to
        infinity and every weight to 0, the output bias included; uncapped, alpha reaches
        ~1e88, every later LM trial is below rounding and the fit is stuck at 'mu_max'. beta N
        is the data-term curvature along each output bias (its Jacobian column is all ones),
        so the cap limits the shrinkage of the output towards 0 to 1/(1 + ratio): the numbers
        stay bounded and the bias keeps following the data. Ordinary fits never reach it.
    initial_beta : str
        beta of the first fit (and after a restart) when trainbr's (N_e - n_params) / (2 E_D)
        is not positive, i.e. on a window of fewer residuals than parameters, where trainbr
        takes beta = 1. 'trainbr': that 1. 'scale_free' (default): N_e / (2 E_D), the inverse
        of the initial mean squared error. MATLAB fits normalized targets (mapminmax to
        [-1, 1]), where 1 is of the order of the targets' own spread; fitted in their own units
        (an fy of a few hundredths, 4.4.2's first samples), a beta of 1 puts the prior far
        above the data term, and the evidence iteration shrinks the network to the moving
        average below (``challenge_collapsed``) before the window has filled. N_e / (2 E_D)
        is a beta in the targets' own units, as trainbr's formula gives on a larger window.
    challenge_collapsed : bool
        Warm-started, a network that has fallen into the evidence iteration's moving-average
        fixed point (``restart_dead``; gamma ~ n_out) stays there while the data say otherwise
        (4.4.2: 15 steps at an SSE 1e5 times the one a fresh start reaches on the same window),
        and its hidden path is shrunk, not dead, so ``restart_dead`` does not fire. True
        (default): when a fit ends with gamma < n_out + 0.5, a fresh initialization (the
        seeded stream continued, hyperparameters reset) is fitted on the same window with the
        same budget,
        and the one of larger log evidence ln p(D | alpha, beta) (MacKay 1992, Laplace
        approximation; see ``LmbrNetwork.log_evidence``) is kept; FitResult.restarted says
        which. This at most doubles the cost of a collapsed step; a window without structure
        keeps its average, as it should.
    restart_dead : bool
        Re-initialize a network whose hidden layer has died (not in MATLAB). The evidence
        iteration has a second fixed point besides the fitted one: all weights off but the
        output biases (gamma ~ n_out), i.e. a moving average of the targets. Which one a fit
        falls into depends on the start and on the target scale (small targets against the
        +-1/sqrt(fan_in) initialization, e.g. an fy of a few hundredths, fall into it from
        most seeds). Warm-started on-line, the hidden weights then decay to exactly 0, where
        the Jacobian of every hidden-path weight vanishes: Gauss-Newton cannot leave that
        saddle whatever the later data. True (default): when a fit ends with gamma < n_out +
        0.5 and the hidden path's largest possible effect on the output, n_in n_h
        max|W1| max|W2| max|x|, below 1e-9 max|t| of the window, the next fit starts from a
        fresh initialization (the seeded stream continued) with the hyperparameters reset
        as at the first fit; FitResult.restarted reports it.
    damping : str
        The mu schedule. 'matlab' (default): trainbr's, mu * mu_decrease after a successful trial,
        mu * mu_increase after a failed one. 'gain_ratio': Nielsen's (1999; Madsen, Nielsen &
        Tingleff, Methods for non-linear least squares problems, sec. 3.2) from the gain ratio rho
        = (F(w) - F(w + h)) / (L(0) - L(h)) of the step h, L the Gauss-Newton model of F = beta E_D
        + alpha E_W (alpha, beta those of the step): a trial that lowers F is accepted (as in
        'matlab') and mu *= max(1/3, 1 - (2 rho - 1)^3), nu = 2; a failed trial gives mu *= nu, nu
        *= 2 (nu starts at 2 every call). Fewer failed trials and longer steps: at fixed alpha,
        beta it reaches a lower F per evaluation (the case-4 comparison with scipy's MINPACK in
        ``fda_experiments.bench``); 'matlab' stays the default (trainbr's, and as robust in closed
        loop on all but one case-4 scenario). 'scaled_gain_ratio': the same gain-ratio rule on
        Marquardt's (1963) scaled damping, the step solving (beta J^T J + alpha I + mu D) dw = beta
        J^T e + alpha w with D = diag(beta J^T J + alpha I) at the current point, so that mu is
        dimensionless, relative to each parameter's own curvature (MINPACK lmder's ``mode=1``
        scaling, More 1978, is the same D as a running maximum over a solve; here it is recomputed
        at every iteration, which keeps calls of 1 and of n iterations alike and did as well on the
        case-4 windows). The columns of J differ by decades (output bias against the hidden weights
        of small inputs), and a scalar mu damps the well-determined ones too much whenever it
        protects the poorly determined ones: at equal evaluations this one reaches a lower F than
        scipy's MINPACK on most case-4 windows (``fda_experiments.bench regulator``), and s4_4_1
        runs with it (docs/scenarios.md).
    mu_tau : float
        'gain_ratio' and 'scaled_gain_ratio': mu starts (at the first fit, after a restart,
        after mu_max, or at every call with ``reset_mu``) at mu_tau * max diag(beta J^T J +
        alpha I), Nielsen's tau ('scaled_gain_ratio': at mu_tau itself, its D already being
        that diagonal), instead of the absolute ``mu_initial``: beta ranges over many decades
        with the target scale (1e2 .. 1e7 in the 4.4 runs), and this keeps the relative
        damping of the first step, from a random start, the same whatever that scale.
    """

    max_iterations: int = 5
    mu_initial: float = 0.005
    mu_decrease: float = 0.1
    mu_increase: float = 10.0
    mu_max: float = 1e10
    min_gradient: float = 1e-7
    objective_tolerance: float = 0.0
    regularization: bool = True
    reset_mu: bool = False
    max_alpha_ratio: float = 1e4
    initial_beta: str = 'scale_free'
    challenge_collapsed: bool = True
    restart_dead: bool = True
    damping: str = 'matlab'
    mu_tau: float = 1e-3

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ValueError(f'max_iterations must be >= 1, got {self.max_iterations}')
        if not 0.0 < self.mu_decrease < 1.0 < self.mu_increase:
            raise ValueError('need 0 < mu_decrease < 1 < mu_increase')
        if not 0.0 < self.mu_initial <= self.mu_max:
            raise ValueError('need 0 < mu_initial <= mu_max')
        if self.min_gradient < 0.0 or self.objective_tolerance < 0.0:
            raise ValueError('min_gradient and objective_tolerance must be >= 0')
        if not self.max_alpha_ratio > 0.0:
            raise ValueError('max_alpha_ratio must be > 0')
        if self.damping not in DAMPING_SCHEDULES:
            raise ValueError(f'damping must be one of {DAMPING_SCHEDULES}, got {self.damping!r}')
        if not self.mu_tau > 0.0:
            raise ValueError('mu_tau must be > 0')
        if self.initial_beta not in INITIAL_BETAS:
            raise ValueError(f'initial_beta must be one of {INITIAL_BETAS}, '
                             f'got {self.initial_beta!r}')


@dataclass
class FitResult:
    """Outcome of one ``LmbrNetwork.fit`` call.

    Attributes
    ----------
    iterations : int
        Accepted LM steps taken.
    objective : float
        F = beta * E_D + alpha * E_W at the final weights, with the final alpha and beta.
    sse, ssw : float
        E_D (sum of squared errors, target units squared) and E_W (sum of squared parameters).
    alpha, beta : float
        Hyperparameters after the fit (the fixed ones if they were held fixed).
    gamma : float
        Effective number of parameters, in (0, n_params]; n_params without regularization,
        NaN when alpha and beta were held fixed.
    mu : float
        Marquardt damping after the fit (trainbr's mu, in the units of F's curvature, for
        'matlab' and 'gain_ratio'; the dimensionless factor of D for 'scaled_gain_ratio').
    stop : str
        'iterations' (max_iterations steps taken), 'gradient' (|grad F| < min_gradient),
        'objective' (relative decrease < objective_tolerance), 'mu_max' (no trial lowered F
        before mu exceeded mu_max, or earlier, once the largest decrease still possible was
        below the rounding of F; the next call restarts from the initial mu), or 'nonfinite'
        (the data gave a non-finite error: nothing was changed).
    initial_objective : float
        F at the start of the call, with the hyperparameters the call started with.
    evaluations : int
        Forward passes over the window (the initial one and every LM trial).
    restarted : bool
        The weights kept come from a fresh initialization (LmbrOptions.restart_dead, or a
        challenger that won, LmbrOptions.challenge_collapsed).
    """

    iterations: int
    objective: float
    sse: float
    ssw: float
    alpha: float
    beta: float
    gamma: float
    mu: float
    stop: str
    initial_objective: float = math.nan
    evaluations: int = 0
    restarted: bool = False


def _solve_public(a, b, out, signature=None):
    """``np.linalg.solve`` into ``out``; NaN (like the raw gufunc) if ``a`` is singular."""
    try:
        out[...] = np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        out.fill(math.nan)
    return out


def _inv_public(a, out, signature=None):
    """``np.linalg.inv`` into ``out``; NaN if ``a`` is singular."""
    try:
        out[...] = np.linalg.inv(a)
    except np.linalg.LinAlgError:
        out.fill(math.nan)
    return out


try:
    # The LAPACK gufuncs behind np.linalg.solve / inv, without their ~3 us of argument
    # checking per call (a third of an LM iteration here). A singular matrix gives NaN and an
    # 'invalid' floating-point flag instead of LinAlgError; fit() runs under
    # np.errstate(invalid='ignore') and rejects a NaN trial like any other failed one.
    from numpy.linalg import _umath_linalg as _lapack
    _SOLVE = _lapack.solve1
    _INV = _lapack.inv
except (ImportError, AttributeError):   # pragma: no cover - other numpy layouts
    _SOLVE, _INV = _solve_public, _inv_public


def _strided(base: np.ndarray, offset: int, shape, strides) -> np.ndarray:
    """A writable view of ``base`` starting ``offset`` elements in (never a copy)."""
    return np.lib.stride_tricks.as_strided(base.reshape(-1)[offset:], shape=shape,
                                           strides=strides, writeable=True)


class _Workspace:
    """Preallocated arrays of a fit on N samples, laid out features x samples so that every
    hot-path array is contiguous along the samples.

    Only one forward state is kept: once J^T J and J^T e are formed, J, h and e of the current
    point are not needed any more, so each LM trial overwrites them. J is stored transposed,
    ``jac_t`` (n_params, N_e) with residuals ordered (output, sample), and the hidden
    activations [tanh(W1 x + b1); 1] of output 0 ARE its output-layer block (d e_0n / d W2a[0]).
    """

    def __init__(self, n: int, n_in: int, n_h: int, n_out: int) -> None:
        p = n_h * (n_in + 1) + n_out * (n_h + 1)
        n1 = n_h * (n_in + 1)
        n_e = n * n_out
        self.n = n
        self.xa = np.ones((n_in + 1, n))            # [x; 1]
        self.x = self.xa[:n_in]
        self.t = np.empty((n_out, n))
        self.e = np.empty((n_out, n))               # output - target
        self.e_flat = self.e.reshape(-1)
        self.jac_t = np.zeros((p, n_e))             # J^T: d e_(o,n) / d w
        jt = self.jac_t
        s = jt.strides[1]
        # output block, "diagonal" in (o, o'): J^T[W2a[o, j], (o, n)] = ha[j, n], rest 0
        self.jac_out = _strided(jt, n1 * n_e, (n_out, n_h + 1, n),
                                ((n_h + 1) * n_e * s + n * s, n_e * s, s))
        self.ha = self.jac_out[0]                   # (n_h + 1, n): [h; 1] of the forward pass
        self.ha[n_h] = 1.0
        self.h = self.ha[:n_h]
        self.ha_copy = self.ha[None]                # source for the blocks o >= 1
        # hidden block: J^T[W1a[h, i], (o, n)] = W2[o, h] (1 - h[h, n]^2) xa[i, n]
        self.jac_hidden = jt[:n1].reshape(n_h, n_in + 1, n_out, n)
        self.d = np.empty((n_h, n))                 # 1 - h^2
        self.d3 = self.d[:, None, :]
        self.g = np.empty((n_h, n_out, n))          # W2[o, h] (1 - h^2)
        self.g4 = self.g[:, None, :, :]
        self.xa4 = self.xa[None, :, None, :]
        self.jac_tt = jt.T
        # J^T J; its diagonal is shifted in place for each solve, diag0 keeps the original.
        self.jtj = np.empty((p, p))
        self.diag = self.jtj.reshape(-1)[::p + 1]
        self.diag0 = np.empty(p)
        self.jte = np.empty(p)
        # what an LM step's trials use, in one tuple: unpacked at once, cheaper than one
        # attribute each on the per-step path
        self.trial_arrays = (self.xa, self.t, self.h, self.ha, self.e, self.e_flat, self.jtj,
                             self.diag, self.diag0)


@dataclass
class _LmRun:
    """The state of one fit's LM iterations (``LmbrNetwork._iterate``): the current parameter
    buffer, E_D, E_W and F there, the hyperparameters and mu, and the counts so far."""

    cur: int            # the parameter buffer of the current point (0 or 1)
    sse: float          # E_D
    ssw: float          # E_W
    alpha: float
    beta: float
    gamma: float
    mu: float
    objective: float    # F = beta E_D + alpha E_W
    iterations: int = 0
    evaluations: int = 1   # the forward pass at the start
    stop: str = 'iterations'


class LmbrNetwork:
    """One-hidden-layer tanh MLP ``layers = (n_in, n_hidden, n_out)`` with a linear output,
    trained by Levenberg-Marquardt with Bayesian regularization (MATLAB trainbr semantics).

    Parameters
    ----------
    layers : sequence of 3 int
        (n_in, n_hidden, n_out), e.g. (3, 3, 1) or (3, 4, 2).
    seed : int
        Seed of ``numpy.random.default_rng`` for the initialization: weights uniform in
        +-1/sqrt(fan_in), biases 0 (the same draw order as ``estimator.OnlineMlp``).
    options : LmbrOptions

    Attributes
    ----------
    alpha, beta : float or None
        Hyperparameters of F; None until the first fit initializes them as trainbr does
        (0 and 1 from the start without regularization).
    gamma : float
        Effective number of parameters of the last fit (n_params before the first).
    mu : float
        Marquardt damping carried to the next fit (NaN under damping 'gain_ratio' until a
        fit sets it from mu_tau; any value assigned is used as the warm start).
    """

    def __init__(self, *, layers: Sequence[int], seed: int = 0,
                 options: LmbrOptions = LmbrOptions()) -> None:
        layers = tuple(int(n) for n in layers)
        if len(layers) != 3 or any(n < 1 for n in layers):
            raise ValueError(f'layers must be (n_in, n_hidden, n_out) > 0, got {list(layers)}')
        self.layers = layers
        self.options = options
        n_in, n_h, n_out = layers
        self.n_in, self.n_hidden, self.n_out = n_in, n_h, n_out
        self._n1 = n_h * (n_in + 1)
        self.n_params = self._n1 + n_out * (n_h + 1)
        p = self.n_params
        # Two parameter buffers (current point and LM trial), each with its layer views.
        self._w = [np.zeros(p), np.zeros(p)]
        self._w1a = [w[:self._n1].reshape(n_h, n_in + 1) for w in self._w]
        self._w2a = [w[self._n1:].reshape(n_out, n_h + 1) for w in self._w]
        self._w2 = [a[:, :n_h] for a in self._w2a]
        self._w2_t = [a.T[:, :, None] for a in self._w2]   # (n_h, n_out, 1): for J
        # per current buffer c: (w of c, then w, W1a and W2a of the trial buffer 1 - c)
        self._trial_buffers = [(self._w[c], self._w[1 - c], self._w1a[1 - c],
                                self._w2a[1 - c]) for c in (0, 1)]
        self._cur = 0
        self._rng = np.random.default_rng(seed)
        self._initialize()
        self._work: dict[int, _Workspace] = {}
        self._grad = np.empty(p)
        self._step = np.empty(p)
        self._ainv = np.empty((p, p))
        self._ainv_diag = self._ainv.reshape(-1)[::p + 1]
        self._ones = np.ones(p)
        self._diag_r = np.empty(p)     # 'scaled_gain_ratio': D / beta = diag(J^T J) + alpha / beta
        self._dw_scaled = np.empty(p)  # D dw / beta
        self.reset_hyperparameters()

    # ----------------------------------------------------------------- parameters and state
    def _initialize(self) -> None:
        """Weights uniform in +-1/sqrt(fan_in), biases 0, from the network's seeded stream."""
        n_in, n_h, n_out = self.layers
        w = self._w[self._cur]
        w[:] = 0.0
        self._w1a[self._cur][:, :n_in] = self._rng.uniform(-1.0, 1.0, (n_h, n_in)) / \
            math.sqrt(n_in)
        self._w2a[self._cur][:, :n_h] = self._rng.uniform(-1.0, 1.0, (n_out, n_h)) / \
            math.sqrt(n_h)
        self._dead = False
        self._set_views()

    def _set_views(self) -> None:
        c = self._cur
        self._W1 = self._w1a[c][:, :self.n_in]
        self._b1 = self._w1a[c][:, self.n_in]
        self._W2 = self._w2[c]
        self._b2 = self._w2a[c][:, self.n_hidden]

    def reset_hyperparameters(self) -> None:
        """Forget alpha, beta, gamma and mu: the next fit initializes them as trainbr does."""
        if self.options.regularization:
            self.alpha: Optional[float] = None
            self.beta: Optional[float] = None
        else:
            self.alpha, self.beta = 0.0, 1.0
        self.gamma = float(self.n_params)
        # NaN: set from mu_tau by the next fit (not <= mu_max, so _fit initializes it)
        self.mu = self.options.mu_initial if self.options.damping == 'matlab' else math.nan

    @property
    def parameters(self) -> np.ndarray:
        """Copy of the flat parameter vector, shape (n_params,) (layout: module docstring)."""
        return self._w[self._cur].copy()

    def set_parameters(self, vec) -> None:
        """Set the flat parameter vector, shape (n_params,)."""
        vec = np.asarray(vec, dtype=float)
        if vec.shape != (self.n_params,):
            raise ValueError(f'expected shape ({self.n_params},), got {vec.shape}')
        self._w[self._cur][:] = vec
        self._dead = False

    def copy(self) -> 'LmbrNetwork':
        """An independent network with the same parameters, hyperparameters and mu."""
        other = LmbrNetwork(layers=self.layers, options=self.options)
        other.set_parameters(self._w[self._cur])
        other.alpha, other.beta = self.alpha, self.beta
        other.gamma, other.mu = self.gamma, self.mu
        other._rng = copy.deepcopy(self._rng)
        other._dead = self._dead
        return other

    def finite(self) -> bool:
        """False once any parameter is NaN or infinite."""
        return bool(np.isfinite(self._w[self._cur]).all())

    # --------------------------------------------------------------------------- forward
    def predict(self, x) -> np.ndarray:
        """Output for one input ``x``, shape (n_in,) -> (n_out,)."""
        h = np.tanh(self._W1 @ x + self._b1)
        return self._W2 @ h + self._b2

    def predict_batch(self, X) -> np.ndarray:
        """Outputs for inputs ``X``, shape (N, n_in) -> (N, n_out)."""
        X = np.asarray(X, dtype=float)
        return np.tanh(X @ self._W1.T + self._b1) @ self._W2.T + self._b2

    def input_jacobian(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Output for ``x`` (shape (n_in,)) and its derivative with respect to the input,
        ``dy/dx`` of shape (n_out, n_in): what a gradient search of u through the net needs."""
        h = np.tanh(self._W1 @ x + self._b1)
        slope = self._W2 * (1.0 - h * h)
        return self._W2 @ h + self._b2, slope @ self._W1

    def objective(self, X, T, *, alpha: Optional[float] = None,
                  beta: Optional[float] = None) -> float:
        """F = beta * E_D + alpha * E_W at the current parameters on (X, T) of shapes
        (N, n_in), (N, n_out); alpha and beta default to the network's own."""
        alpha = self.alpha if alpha is None else alpha
        beta = self.beta if beta is None else beta
        if alpha is None or beta is None:
            raise ValueError('no hyperparameters yet: fit first or pass alpha and beta')
        e = self.predict_batch(X) - np.asarray(T, dtype=float).reshape(-1, self.n_out)
        w = self._w[self._cur]
        return float(beta * np.sum(e * e) + alpha * (w @ w))

    # ------------------------------------------------------------------- hot-path pieces
    def _load(self, X, T) -> _Workspace:
        X = np.asarray(X, dtype=float)
        n = X.shape[0]
        work = self._work.get(n)
        if work is None:   # one per window length seen: bounded, no growth in steady state
            work = self._work[n] = _Workspace(n, self.n_in, self.n_hidden, self.n_out)
        np.copyto(work.x, X.T)
        np.copyto(work.t, np.asarray(T, dtype=float).reshape(n, self.n_out).T)
        return work

    def _forward(self, work: _Workspace, s: int) -> float:
        """Forward pass of parameter buffer ``s`` into the work arrays; returns E_D.
        (Inlined in ``_damped_step``'s loop: keep the two in step.)"""
        h = work.h
        np.matmul(self._w1a[s], work.xa, out=h)
        np.tanh(h, out=h)
        np.matmul(self._w2a[s], work.ha, out=work.e)
        np.subtract(work.e, work.t, out=work.e)
        ef = work.e_flat
        return float(np.dot(ef, ef))

    def _jacobian(self, work: _Workspace, s: int) -> None:
        """J^T, J^T J and J^T e after the forward pass of buffer ``s``; ``diag0`` keeps the
        diagonal of J^T J, which each LM solve shifts in place. (Inlined in ``_iterate``'s
        loop: keep the two in step.)"""
        d = work.d
        np.multiply(work.h, work.h, out=d)
        np.subtract(1.0, d, out=d)
        np.multiply(work.d3, self._w2_t[s], out=work.g)
        np.multiply(work.g4, work.xa4, out=work.jac_hidden)
        if self.n_out > 1:
            np.copyto(work.jac_out[1:], work.ha_copy)
        np.dot(work.jac_t, work.jac_tt, out=work.jtj)
        np.dot(work.jac_t, work.e_flat, out=work.jte)
        np.copyto(work.diag0, work.diag)

    def residual_jacobian(self, X, T) -> tuple[np.ndarray, np.ndarray]:
        """Residuals e = output - target, shape (N * n_out,) in the order of
        ``(output - T).ravel()``, and their analytic Jacobian d e / d w, shape
        (N * n_out, n_params), at the current parameters (the code ``fit`` uses)."""
        work = self._load(X, T)
        self._forward(work, self._cur)
        self._jacobian(work, self._cur)
        n, p = work.n, self.n_params
        jac = work.jac_t.reshape(p, self.n_out, n).transpose(2, 1, 0).reshape(-1, p)
        return work.e.T.reshape(-1).copy(), jac.copy()

    # ------------------------------------------------------------------------------- fit
    def fit(self, X, T, *, alpha: Optional[float] = None,
            beta: Optional[float] = None) -> FitResult:
        """Up to ``options.max_iterations`` LM steps on the window (X, T), warm-started.

        Parameters
        ----------
        X : array, shape (N, n_in)
            Input patterns (their order does not change the fit).
        T : array, shape (N, n_out)
            Targets (e.g. fy, in output units).
        alpha, beta : float, optional
            Given both: minimize F at these fixed hyperparameters (beta > 0, alpha >= 0), with
            no evidence update; the network's own alpha, beta and gamma are left untouched.

        Returns
        -------
        FitResult

        Notes
        -----
        The weights, alpha, beta and mu carry over between calls (warm start). The first call
        initializes like trainbr: gamma = n_params, beta = (N_e - gamma) / (2 E_D), or 1 if
        that is <= 0 or E_D = 0, and alpha = gamma / (2 E_W). Non-finite data change
        nothing and return stop 'nonfinite' (no exception on the control path).
        """
        if (alpha is None) != (beta is None):
            raise ValueError('pass both alpha and beta, or neither')
        if beta is not None and not (beta > 0.0 and alpha >= 0.0):
            raise ValueError(f'need beta > 0 and alpha >= 0, got {alpha}, {beta}')
        work = self._load(X, T)
        with np.errstate(invalid='ignore'):   # a singular LM matrix: NaN trial, rejected
            result = self._fit(work, alpha, beta)
            if (alpha is None and self.options.challenge_collapsed and self.options.regularization
                    and result.gamma < self.n_out + 0.5 and result.stop != 'nonfinite'):
                result = self._challenge(work, result)
        return result

    def _challenge(self, work: _Workspace, result: FitResult) -> FitResult:
        """A fit collapsed to the moving average against a fresh start on the same window:
        the larger log evidence stays (see LmbrOptions.challenge_collapsed)."""
        incumbent = self._evidence(work, result.sse, result.ssw)
        saved = (self._w[self._cur].copy(), self.alpha, self.beta, self.gamma, self.mu,
                 self._dead)
        self._initialize()            # the seeded stream moves on either way: reproducible
        self.reset_hyperparameters()
        challenger = self._fit(work, None, None)
        evaluations = result.evaluations + challenger.evaluations
        if self._evidence(work, challenger.sse, challenger.ssw) > incumbent:   # False for NaN
            return dataclasses.replace(challenger, restarted=True, evaluations=evaluations)
        w, self.alpha, self.beta, self.gamma, self.mu, self._dead = saved
        self._w[self._cur][:] = w
        self._set_views()
        return dataclasses.replace(result, evaluations=evaluations)

    def _evidence(self, work: _Workspace, sse: float, ssw: float) -> float:
        """ln p(D | alpha, beta) at the current weights (E_D ``sse``, E_W ``ssw``), alpha and
        beta, from the J^T J of the current point that a fit leaves in ``work`` (its diagonal
        shifted: ``diag0`` keeps the original; see ``log_evidence``)."""
        alpha, beta = self.alpha, self.beta
        p = self.n_params
        objective = beta * sse + alpha * ssw
        np.add(work.diag0, alpha / beta, out=work.diag)
        sign, logdet = np.linalg.slogdet(work.jtj)
        if not sign > 0.0:
            return -math.inf
        n_e = work.n * self.n_out
        return (0.5 * n_e * math.log(beta / math.pi) + 0.5 * p * math.log(alpha) - objective
                - 0.5 * (p * math.log(beta) + logdet))

    def log_evidence(self, X, T) -> float:
        """Log evidence ln p(D | alpha, beta) of the window (X, T) at the current weights and
        hyperparameters, in the Laplace (Gauss-Newton) approximation about them (MacKay 1992):
        (N_e / 2) ln(beta / pi) + (W / 2) ln alpha - F - (1 / 2) ln det(beta J^T J + alpha I),
        W = n_params, with the likelihood (beta / pi)^(N_e / 2) exp(-beta E_D) and the prior
        (alpha / pi)^(W / 2) exp(-alpha E_W) that F = beta E_D + alpha E_W stands for. The
        comparison ``challenge_collapsed`` makes; needs fitted (or given) hyperparameters."""
        if self.alpha is None or self.beta is None or not self.alpha > 0.0:
            raise ValueError('no positive alpha, beta yet: fit with regularization first')
        work = self._load(X, T)
        sse = self._forward(work, self._cur)
        self._jacobian(work, self._cur)
        w = self._w[self._cur]
        return self._evidence(work, sse, float(np.dot(w, w)))

    def _fit(self, work: _Workspace, alpha, beta) -> FitResult:
        """Up to ``options.max_iterations`` LM steps from the current weights on the window
        loaded in ``work`` (see :meth:`fit`); ``alpha``, ``beta`` None: with the evidence
        updates, else held fixed."""
        opt = self.options
        fixed = alpha is not None
        cur = self._cur
        w = self._w
        sse = self._forward(work, cur)
        ssw = float(np.dot(w[cur], w[cur]))
        if not (math.isfinite(sse) and math.isfinite(ssw)):
            a, b = (alpha, beta) if fixed else (self.alpha, self.beta)
            return FitResult(iterations=0, objective=math.nan, sse=sse, ssw=ssw,
                             alpha=math.nan if a is None else a,
                             beta=math.nan if b is None else b, gamma=self.gamma, mu=self.mu,
                             stop='nonfinite', initial_objective=math.nan, evaluations=1)
        restarted = self._dead and not fixed
        if restarted:   # see LmbrOptions.restart_dead
            self._initialize()
            self.reset_hyperparameters()
            cur = self._cur
            sse = self._forward(work, cur)
            ssw = float(np.dot(w[cur], w[cur]))
        alpha, beta = self._starting_hyperparameters(work, alpha, beta, sse=sse, ssw=ssw)
        run = _LmRun(cur=cur, sse=sse, ssw=ssw, alpha=alpha, beta=beta, gamma=self.gamma,
                     mu=math.nan, objective=beta * sse + alpha * ssw)
        initial_objective = run.objective
        self._jacobian(work, cur)
        run.mu = self._starting_mu(work, alpha, beta)
        regularize = opt.regularization and not fixed
        self._iterate(work, run, regularize=regularize)
        self._cur = run.cur
        self._set_views()
        self.mu = run.mu
        if not fixed:
            self.alpha, self.beta = run.alpha, run.beta
            self.gamma = run.gamma if opt.regularization else float(self.n_params)
            if regularize and opt.restart_dead and run.gamma < self.n_out + 0.5:
                self._dead = self._hidden_path_dead(work)
        return FitResult(iterations=run.iterations, objective=run.objective, sse=run.sse,
                         ssw=run.ssw, alpha=run.alpha, beta=run.beta,
                         gamma=math.nan if fixed else self.gamma, mu=run.mu, stop=run.stop,
                         initial_objective=initial_objective, evaluations=run.evaluations,
                         restarted=restarted)

    def _starting_hyperparameters(self, work: _Workspace, alpha, beta, *, sse: float,
                                  ssw: float) -> tuple[float, float]:
        """alpha, beta a fit starts from: the fixed ones if given, 0 and 1 without
        regularization, trainbr's initialization at the first fit (it sets gamma =
        n_params), else the network's own."""
        opt = self.options
        if alpha is not None:
            return float(alpha), float(beta)
        if not opt.regularization:
            return 0.0, 1.0
        if self.alpha is not None:
            return self.alpha, self.beta
        p = self.n_params
        n_errors = work.n * self.n_out
        self.gamma = float(p)
        beta = (n_errors - p) / (2.0 * sse) if sse > 0.0 else 1.0
        if not beta > 0.0:   # fewer residuals than parameters (see initial_beta)
            beta = n_errors / (2.0 * max(sse, _SS_FLOOR)) \
                if opt.initial_beta == 'scale_free' else 1.0
        alpha = min(p / (2.0 * max(ssw, _SS_FLOOR)), opt.max_alpha_ratio * beta * work.n)
        return alpha, beta

    def _starting_mu(self, work: _Workspace, alpha: float, beta: float) -> float:
        """mu a fit starts from: the network's (warm start), unless ``reset_mu`` or it is not
        set yet or beyond mu_max; then the schedule's initial mu (see mu_tau). Needs the
        J^T J of the starting point in ``work``."""
        opt = self.options
        mu = self.mu
        if not opt.reset_mu and mu <= opt.mu_max:   # False for NaN too: not set yet
            return mu
        if opt.damping == 'scaled_gain_ratio':   # relative to D (see mu_tau)
            return min(max(opt.mu_tau, _MU_MIN), opt.mu_max)
        if opt.damping == 'gain_ratio':   # tau max diag(beta J^T J + alpha I) (Nielsen)
            mu = opt.mu_tau * (beta * float(work.diag0.max()) + alpha)
            if not mu >= _MU_MIN:    # also NaN
                return _MU_MIN
            return opt.mu_max if mu > opt.mu_max else mu
        return opt.mu_initial

    def _iterate(self, work: _Workspace, run: _LmRun, *, regularize: bool) -> None:
        """The LM iterations of a fit, from and into ``run``: each takes a step that lowers F
        (:meth:`_damped_step`), forms J at the new point and, with ``regularize``,
        re-estimates gamma, alpha and beta (:meth:`_reestimate`). Stops after
        ``max_iterations`` steps, or on the gradient, mu_max or objective criterion. The loop
        runs every control step: it works on locals (cheaper than attributes), the state
        moving into ``run`` at the end."""
        opt = self.options
        h, ef, jtj, jte, diag, diag0 = work.h, work.e_flat, work.jtj, work.jte, work.diag, \
            work.diag0
        d, d3, gn, g4, xa4 = work.d, work.d3, work.g, work.g4, work.xa4
        jac_t, jac_tt, jac_hidden = work.jac_t, work.jac_tt, work.jac_hidden
        jac_rest, ha_copy = (work.jac_out[1:], work.ha_copy) if self.n_out > 1 else (None, None)
        w, w2t, g = self._w, self._w2_t, self._grad
        multiply, subtract, add, dot, copyto = np.multiply, np.subtract, np.add, np.dot, \
            np.copyto
        min_grad2 = opt.min_gradient ** 2
        cur, sse, ssw, objective = run.cur, run.sse, run.ssw, run.objective
        alpha, beta, gamma, mu = run.alpha, run.beta, run.gamma, run.mu
        nu = 2.0   # gain_ratio: factor of the next failed trial
        evaluations, iterations, stop = 1, 0, 'iterations'
        while iterations < opt.max_iterations:
            rho = alpha / beta
            multiply(w[cur], rho, out=g)
            add(g, jte, out=g)        # g = (beta J^T e + alpha w) / beta = grad F / (2 beta)
            if 4.0 * beta * beta * float(dot(g, g)) < min_grad2:
                stop = 'gradient'
                break
            mu, nu, trials, sse_t, ssw_t, objective_t = self._damped_step(
                work, cur, alpha, beta, rho, mu, nu, objective)
            evaluations += trials
            if mu > opt.mu_max:
                stop = 'mu_max'
                break
            iterations += 1
            decrease = (objective - objective_t) / objective
            cur = 1 - cur   # the trial buffer holds the new point
            sse, ssw, objective = sse_t, ssw_t, objective_t
            # J^T, J^T J, J^T e at the new point (= _jacobian)
            multiply(h, h, out=d)
            subtract(1.0, d, out=d)
            multiply(d3, w2t[cur], out=gn)
            multiply(g4, xa4, out=jac_hidden)
            if jac_rest is not None:
                copyto(jac_rest, ha_copy)
            dot(jac_t, jac_tt, out=jtj)
            dot(jac_t, ef, out=jte)
            copyto(diag0, diag)
            if regularize:
                gamma, alpha, beta, objective = self._reestimate(work, rho, gamma, sse, ssw)
            if decrease < opt.objective_tolerance:
                stop = 'objective'
                break
        run.cur, run.sse, run.ssw, run.objective = cur, sse, ssw, objective
        run.alpha, run.beta, run.gamma, run.mu = alpha, beta, gamma, mu
        run.iterations, run.evaluations, run.stop = iterations, evaluations, stop

    def _damped_step(self, work: _Workspace, cur: int, alpha: float, beta: float, rho: float,
                     mu: float, nu: float, objective: float):
        """One LM step from parameter buffer ``cur`` into the other one: raise mu until F
        decreases (Foresee & Hagan 1997; trainbr), with the gradient g (``self._grad``, see
        :meth:`_iterate`) and the J^T J of the current point in ``work``, rho = alpha / beta.

        Every solve uses the system divided by beta, (J^T J + c I) dw = J^T e + rho w with
        c = (mu + alpha) / beta: the same step, same mu, as trainbr's (beta J^T J + (mu +
        alpha) I) dw = beta J^T e + alpha w, and immune to the scale of beta.

        Returns
        -------
        mu, nu : float
            The damping after the step (mu > mu_max: no trial lowered F) and gain_ratio's
            factor of the next failed trial.
        trials : int
            Forward passes made, one per trial.
        sse, ssw, objective : float
            E_D, E_W and F of the last trial (at the step's alpha, beta).
        """
        opt = self.options
        scaled = opt.damping == 'scaled_gain_ratio'
        gain_ratio = scaled or opt.damping == 'gain_ratio'
        mu_max, mu_inc = opt.mu_max, opt.mu_increase
        matmul, tanh, multiply, subtract, add, dot = np.matmul, np.tanh, np.multiply, \
            np.subtract, np.add, np.dot
        xa, tgt, h, ha, e, ef, jtj, diag, diag0 = work.trial_arrays
        wc, wt, w1t, w2t = self._trial_buffers[cur]
        g, dw, diag_r = self._grad, self._step, self._diag_r
        if scaled:   # D / beta, fixed over this step's trials
            self._scaling(diag0, rho)
        trials = 0
        while True:
            if scaled:   # diagonal of J^T J + rho I + mu D / beta = (1 + mu) D / beta
                multiply(diag_r, 1.0 + mu, out=diag)
            else:
                add(diag0, (mu + alpha) / beta, out=diag)
            _SOLVE(jtj, g, out=dw, signature='dd->d')
            subtract(wc, dw, out=wt)
            matmul(w1t, xa, out=h)   # the forward pass of the trial (= _forward)
            tanh(h, out=h)
            matmul(w2t, ha, out=e)
            subtract(e, tgt, out=e)
            sse_t = float(dot(ef, ef))
            ssw_t = float(dot(wt, wt))
            objective_t = beta * sse_t + alpha * ssw_t
            trials += 1
            if objective_t < objective:   # False for NaN too
                if gain_ratio:
                    mu = self._gain_ratio_mu(mu, beta, objective - objective_t, scaled)
                    nu = 2.0
                else:
                    mu *= opt.mu_decrease
                if mu < _MU_MIN:
                    mu = _MU_MIN
                return mu, nu, trials, sse_t, ssw_t, objective_t
            if gain_ratio:
                mu *= nu
                nu *= 2.0
            else:
                mu *= mu_inc
            # A larger mu only shortens the step. Once even this one could not lower F by
            # more than its rounding (the model decrease is at most 2 beta g.dw), the
            # remaining trials up to mu_max are wasted: stop as trainbr would, early.
            # (A NaN step, from a singular matrix without regularization, just retries.)
            if mu > mu_max or 2.0 * beta * float(dot(g, dw)) <= _ROUNDING * objective:
                return max(mu, mu_max * mu_inc), nu, trials, sse_t, ssw_t, objective_t

    def _scaling(self, diag0: np.ndarray, rho: float) -> None:
        """'scaled_gain_ratio': D / beta = diag(J^T J) + rho into ``self._diag_r``, D of
        Marquardt's scaled damping at the current point (see LmbrOptions.damping)."""
        diag_r = self._diag_r
        np.add(diag0, rho, out=diag_r)
        if rho == 0.0:   # no alpha I: a dead unit's zero column would leave D singular
            np.maximum(diag_r, _D_FLOOR * float(diag_r.max()), out=diag_r)

    def _gain_ratio_mu(self, mu: float, beta: float, decrease: float, scaled: bool) -> float:
        """Nielsen's update of mu after a step ``self._step`` = dw that lowered F by
        ``decrease``: mu * max(1/3, 1 - (2 rho - 1)^3), rho = decrease / (L(0) - L(h)) the gain
        ratio, from the gradient ``self._grad`` = g the step solved for."""
        g, dw = self._grad, self._step
        # L(0) - L(h) = beta g.dw + mu dw.M dw (> 0: the matrix is positive definite), from
        # (beta J^T J + alpha I + mu M) dw = beta g, M = I or D
        if scaled:
            np.multiply(dw, self._diag_r, out=self._dw_scaled)
            model = beta * (float(np.dot(g, dw)) + mu * float(np.dot(dw, self._dw_scaled)))
        else:
            model = beta * float(np.dot(g, dw)) + mu * float(np.dot(dw, dw))
        gain = decrease / model if model > 0.0 else 1.0
        r = 2.0 * gain - 1.0
        return mu * max(1.0 / 3.0, 1.0 - r * r * r)

    def _reestimate(self, work: _Workspace, rho: float, gamma: float, sse: float,
                    ssw: float) -> tuple[float, float, float, float]:
        """The evidence updates after an LM step (Foresee & Hagan 1997): gamma, alpha, beta
        and F at the new point, from the J^T J of that point in ``work`` and the rho =
        alpha / beta of the step; ``gamma`` the last one (kept if the new one is not finite,
        rho having underflowed)."""
        p = self.n_params
        # gamma = n_params - alpha tr((beta J^T J + alpha I)^-1)   (Foresee & Hagan)
        #       = n_params - rho tr((J^T J + rho I)^-1),   rho = alpha / beta,
        # with the J of the NEW point (exact: that J is needed for the next step anyway, so
        # only the last iteration of a call pays for it) and the alpha, beta of this step.
        np.add(work.diag0, rho, out=work.diag)
        _INV(work.jtj, out=self._ainv, signature='d->d')
        gamma_new = p - rho * float(np.dot(self._ainv_diag, self._ones))
        if math.isfinite(gamma_new):
            gamma = min(max(gamma_new, _GAMMA_FLOOR), float(p))   # in (0, n_params]
        # MacKay's re-estimation alpha = gamma / (2 E_W), beta = (N_e - gamma) / (2 E_D)
        # (Foresee & Hagan eq. 17-18), guarded to stay positive and finite: E_D, E_W floored
        # at 1e-100 (an exactly fitted window or all-zero weights would give 1/0; the floor
        # keeps beta J^T J far from overflow), N_e - gamma at 1e-3 (> 0 in exact arithmetic,
        # gamma < rank J <= N_e, but rounding can break that when N_e < n_params),
        # alpha <= max_alpha_ratio * beta * N.
        beta = max(work.n * self.n_out - gamma, _NU_FLOOR) / (2.0 * max(sse, _SS_FLOOR))
        alpha = gamma / (2.0 * max(ssw, _SS_FLOOR))
        ratio_cap = self.options.max_alpha_ratio * work.n
        if alpha > ratio_cap * beta:
            alpha = ratio_cap * beta
        return gamma, alpha, beta, beta * sse + alpha * ssw

    def _hidden_path_dead(self, work: _Workspace) -> bool:
        """True if the hidden path's largest possible effect on the output over the window,
        n_in n_h max|W1| max|W2| max|x|, is below 1e-9 max|t| (see LmbrOptions.restart_dead)."""
        path = self.n_in * self.n_hidden * float(np.abs(self._W1).max()) * \
            float(np.abs(self._W2).max()) * float(np.abs(work.x).max())
        return path <= 1e-9 * float(np.abs(work.t).max())


class WindowEstimator:
    """The time-shifting window B of (3.25): the last ``window`` patterns (x, t) and an
    ``LmbrNetwork`` re-fitted on them, warm-started, at every step.

    Parameters
    ----------
    layers : sequence of 3 int
        (n_in, n_hidden, n_out) of the network.
    window : int
        j, the number of most recent samples fitted (10, 20 or 25 in section 4.2).
    seed : int
        Seed of the network initialization.
    options : LmbrOptions
    min_samples : int, optional
        Samples needed before ``ready`` is True (default: ``window``).

    Notes
    -----
    Each pattern is stored twice, at slots i and i + window of (2 window, n) arrays, so the
    chronological window is always one contiguous slice: no per-step allocation, no copy.
    """

    def __init__(self, *, layers: Sequence[int], window: int, seed: int = 0,
                 options: LmbrOptions = LmbrOptions(),
                 min_samples: Optional[int] = None) -> None:
        window = int(window)
        if window < 1:
            raise ValueError(f'window must be >= 1, got {window}')
        min_samples = window if min_samples is None else int(min_samples)
        if not 1 <= min_samples <= window:
            raise ValueError(f'min_samples must be in [1, window], got {min_samples}')
        self.network = LmbrNetwork(layers=layers, seed=seed, options=options)
        self.window = window
        self.min_samples = min_samples
        self._x = np.zeros((2 * window, self.network.n_in))
        self._t = np.zeros((2 * window, self.network.n_out))
        self.count = 0   # patterns added so far

    @property
    def ready(self) -> bool:
        """True once the window holds at least ``min_samples`` patterns."""
        return self.count >= self.min_samples

    def add(self, x, t) -> None:
        """Append a pattern: input ``x`` shape (n_in,), target ``t`` shape (n_out,)."""
        i = self.count % self.window
        self._x[i] = x
        self._x[i + self.window] = x
        self._t[i] = t
        self._t[i + self.window] = t
        self.count += 1

    def samples(self) -> tuple[np.ndarray, np.ndarray]:
        """The window's patterns, oldest first: views of shapes (n, n_in), (n, n_out) with
        n = min(count, window); valid until the next ``add``."""
        if self.count < self.window:
            return self._x[:self.count], self._t[:self.count]
        start = self.count % self.window
        stop = start + self.window
        return self._x[start:stop], self._t[start:stop]

    def fit(self) -> FitResult:
        """Fit the network on the current window (warm-started); needs ``ready``."""
        if not self.ready:
            raise RuntimeError(f'window holds {self.count} < {self.min_samples} samples')
        X, T = self.samples()
        return self.network.fit(X, T)

    def predict(self, x) -> np.ndarray:
        """Network output for ``x``, shape (n_in,) -> (n_out,)."""
        return self.network.predict(x)

    def input_jacobian(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Network output and d output / d x, shapes (n_out,), (n_out, n_in)."""
        return self.network.input_jacobian(x)

    def finite(self) -> bool:
        """False once the network's parameters are not all finite."""
        return self.network.finite()


# ------------------------------------------------------------------------- benchmark helpers
def augmented_problem(network: LmbrNetwork, X, T, alpha: float, beta: float):
    """Residual and Jacobian callables of r(w) = [sqrt(beta) e(w); sqrt(alpha) w] (so that
    |r|^2 = F) on a private copy of ``network``, and the start point."""
    net = network.copy()
    work = net._load(X, T)
    s = net._cur
    sa, sb = math.sqrt(alpha), math.sqrt(beta)
    n_e = work.n * net.n_out
    p = net.n_params
    jac_full = np.zeros((n_e + p, p))
    jac_full[n_e:] = sa * np.eye(p)

    def residuals(vec):
        net._w[s][:] = vec
        net._forward(work, s)
        return np.concatenate([sb * work.e_flat, sa * vec])

    def jacobian(vec):
        net._w[s][:] = vec
        net._forward(work, s)
        net._jacobian(work, s)
        jac_full[:n_e] = sb * work.jac_tt
        return jac_full.copy()   # MINPACK may work in place on what it is given

    return residuals, jacobian, net.parameters
