"""Our Levenberg-Marquardt fits with Bayesian regularization (``fda_regulator.lmbr``) against
scipy's MINPACK LM, ``scipy.optimize.least_squares(method='lm')``, on the same objective.

Every comparison minimizes the window's F = beta E_D + alpha E_W with alpha, beta held fixed,
from the same start parameters, through the residual form r = [sqrt(beta) e; sqrt(alpha) w] of
``fda_regulator.lmbr.augmented_problem`` (|r|^2 = F):

- :func:`scipy_window_fit`: scipy's fit of one window (the tests' baseline);
- :func:`compare_with_scipy`: the on-line fits on a simulated NARMA sequence
  (:func:`narma_sequence`), step by step;
- :func:`compare_recorded_fits`: the window fits a scenario run recorded
  (``scripts/bench.sh regulator``, case 4).

scipy is imported where a comparison runs: it is the baseline only, never part of the fits.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Optional, Sequence

import numpy as np
from fda_regulator.lmbr import LmbrNetwork, LmbrOptions, WindowEstimator, augmented_problem

REL_TOL = 1e-9          # ours counts as <= scipy when F_ours <= F_scipy (1 + REL_TOL)
MAX_ITERATIONS_TO_OPTIMUM = 200
SOLVERS = ('br', 'fixed', 'scipy_equal', 'scipy_converged')   # compare_with_scipy's solvers
RECORDED = ('a', 'b', 'c', 'd', 'e')                          # compare_recorded_fits' solvers


def narma_sequence(steps: int, n_out: int, rng: np.random.Generator):
    """A NARMA-like plant y(k+1) = 0.5 y(k) sin(y(k-1)) + 0.3 tanh(u(k)) + 0.1 u(k)^2 + noise
    with a linear nominal model; returns inputs [y(k), y(k-1), u(k)] (steps, 3) and the
    target fy = y(k+1) - nominal prediction (steps, n_out)."""
    u = np.sin(0.05 * np.arange(steps + 2)) + 0.3 * rng.standard_normal(steps + 2)
    y = np.zeros(steps + 2)
    for k in range(1, steps + 1):
        y[k + 1] = (0.5 * y[k] * math.sin(y[k - 1]) + 0.3 * math.tanh(u[k])
                    + 0.1 * u[k] ** 2 + 0.01 * rng.standard_normal())
    k = np.arange(1, steps + 1)
    X = np.column_stack([y[k], y[k - 1], u[k]])
    nominal = 0.3 * y[k] + 0.3 * u[k]
    fy = y[k + 1] - nominal
    T = np.column_stack([fy] + [0.5 * fy * X[:, 2] + 0.2 * X[:, 0] for _ in range(n_out - 1)])
    return X, T


def scipy_window_fit(network: LmbrNetwork, X, T, *, alpha: float, beta: float,
                     max_nfev: Optional[int] = None):
    """Baseline: minimize the same F = beta E_D + alpha E_W at FIXED alpha, beta with
    ``scipy.optimize.least_squares(method='lm')`` (MINPACK lmder with the analytic Jacobian,
    scipy's default tolerances) on the augmented residuals r = [sqrt(beta) e; sqrt(alpha) w],
    starting from the network's parameters. The network is not modified.

    Parameters
    ----------
    network : LmbrNetwork
    X, T : arrays, shapes (N, n_in), (N, n_out)
    alpha, beta : float
        The fixed hyperparameters (alpha >= 0, beta > 0).
    max_nfev : int, optional
        Residual-evaluation budget (scipy's default, 100 n_params, if None).

    Returns
    -------
    parameters : array, shape (n_params,)
    objective : float
        F at those parameters (= |r|^2; least_squares' ``cost`` is half of it).
    nfev : int
        Residual evaluations scipy used (its Jacobian evaluations are not included).
    """
    from scipy.optimize import least_squares

    residuals, jacobian, x0 = augmented_problem(network, X, T, alpha, beta)
    kwargs = {} if max_nfev is None else {'max_nfev': int(max_nfev)}
    res = least_squares(residuals, x0, jac=jacobian, method='lm', **kwargs)
    r = residuals(res.x)
    return res.x.copy(), float(r @ r), int(res.nfev)


# -- on a simulated sequence --------------------------------------------------------------------

@dataclasses.dataclass
class StepRecord:
    """What :func:`compare_with_scipy` records per solver over the steps.

    Attributes
    ----------
    times : dict
        Solver -> solver-call times (s), one per step it ran.
    objectives : dict
        Solver -> F at its result, at that step's fixed alpha, beta; ``'fixed_sampled'``:
        'fixed' on the steps with a converged scipy reference.
    nfev, njev : dict
        Solver -> residual and Jacobian evaluations per step.
    stops : dict
        Stop reason of the 'br' fits -> count.
    """

    times: dict = dataclasses.field(default_factory=lambda: {k: [] for k in SOLVERS})
    objectives: dict = dataclasses.field(
        default_factory=lambda: {k: [] for k in SOLVERS + ('fixed_sampled',)})
    nfev: dict = dataclasses.field(
        default_factory=lambda: {k: [] for k in ('fixed', 'scipy_equal', 'scipy_converged')})
    njev: dict = dataclasses.field(
        default_factory=lambda: {k: [] for k in ('scipy_equal', 'scipy_converged')})
    stops: dict = dataclasses.field(default_factory=dict)


def compare_with_scipy(*, layers: Sequence[int] = (3, 3, 1), window: int = 20,
                       steps: int = 2000, seed: int = 0, options: LmbrOptions = LmbrOptions(),
                       converged_every: int = 10) -> dict:
    """Benchmark the on-line fit against scipy's MINPACK LM on a simulated sequence.

    A NARMA-like plant (:func:`narma_sequence`) gives the patterns; at every step the window
    shifts by one sample and the warm-started Bayesian-regularization fit runs as in the
    regulator ('br'). From the same starting parameters, and with the alpha, beta that fit
    started the step with held fixed, the same objective F is also minimized by: our LM with
    the evidence updates off and the same ``max_iterations`` ('fixed'); scipy
    ``least_squares(method='lm')`` with as many residual evaluations as 'fixed' used that
    step ('scipy_equal'); and, every ``converged_every`` steps (it is slow), scipy with its
    default budget and tolerances ('scipy_converged', the reference optimum; fractions
    against it are over those steps). All objectives are at that step's fixed alpha, beta.
    'br' minimizes a moving objective (alpha, beta change every iteration), so its fraction
    is reported for information, not as a like-for-like comparison. Only the solver calls
    are timed (for scipy, not building its residual closures).

    Returns
    -------
    dict
        Per-step timings in microseconds (p50, p99), speed ratios of the p50s, the median
        residual evaluations (budgets), fractions of steps where our objective is <=
        scipy's * (1 + 1e-9) + 1e-12, and median objectives.
    """
    rng = np.random.default_rng(seed)
    layers = tuple(layers)
    X, T = narma_sequence(steps + window, layers[2], rng)
    est = WindowEstimator(layers=layers, window=window, seed=seed, options=options)
    record = StepRecord()
    for k in range(steps + window):
        est.add(X[k], T[k])
        if not est.ready:
            continue
        if est.network.alpha is None:   # first fit: initializes alpha, beta
            est.fit()
            continue
        _compare_step(est, record, converged_every=converged_every)
    return _step_summary(record, layers=layers, window=window, options=options)


def _compare_step(est: WindowEstimator, record: StepRecord, *, converged_every: int) -> None:
    """One step of :func:`compare_with_scipy`: the regulator's fit ('br'), ours at fixed
    alpha, beta ('fixed') and scipy's from the same start, timed and recorded."""
    from scipy.optimize import least_squares

    clock = time.perf_counter
    times, objectives = record.times, record.objectives
    net = est.network
    Xw, Tw = (a.copy() for a in est.samples())
    a0, b0 = net.alpha, net.beta
    twin = net.copy()
    residuals, jacobian, x0 = augmented_problem(net, Xw, Tw, a0, b0)
    t0 = clock()
    res = est.fit()
    times['br'].append(clock() - t0)
    record.stops[res.stop] = record.stops.get(res.stop, 0) + 1
    objectives['br'].append(net.objective(Xw, Tw, alpha=a0, beta=b0))
    t0 = clock()
    res = twin.fit(Xw, Tw, alpha=a0, beta=b0)
    times['fixed'].append(clock() - t0)
    objectives['fixed'].append(twin.objective(Xw, Tw, alpha=a0, beta=b0))
    record.nfev['fixed'].append(res.evaluations)
    runs = [('scipy_equal', {'max_nfev': res.evaluations})]
    if len(times['fixed']) % converged_every == 1 or converged_every == 1:
        runs.append(('scipy_converged', {}))
        objectives['fixed_sampled'].append(objectives['fixed'][-1])
    for key, budget in runs:
        t0 = clock()
        sol = least_squares(residuals, x0, jac=jacobian, method='lm', **budget)
        times[key].append(clock() - t0)
        r = residuals(sol.x)
        objectives[key].append(float(r @ r))
        record.nfev[key].append(int(sol.nfev))
        record.njev[key].append(int(sol.njev))


def _step_summary(record: StepRecord, *, layers: tuple, window: int,
                  options: LmbrOptions) -> dict:
    """:func:`compare_with_scipy`'s result from its record (times in us)."""
    times, objectives = record.times, record.objectives

    def pct(key, q):
        return round(float(np.percentile(np.asarray(times[key]) * 1e6, q)), 1)

    def leq(a, b, factor=1.0):
        a, b = np.asarray(objectives[a]), np.asarray(objectives[b]) * factor
        return round(float(np.mean(a <= b * (1.0 + 1e-9) + 1e-12)), 4)

    return {
        'layers': layers, 'window': window, 'steps': len(times['br']),
        'converged_reference_steps': len(times['scipy_converged']),
        'max_iterations': options.max_iterations,
        'time_us_p50_p99': {key: (pct(key, 50), pct(key, 99)) for key in times},
        'speedup_p50': {'fixed_vs_scipy_equal': round(pct('scipy_equal', 50)
                                                      / pct('fixed', 50), 2),
                        'fixed_vs_scipy_converged': round(pct('scipy_converged', 50)
                                                          / pct('fixed', 50), 2),
                        'br_vs_scipy_equal': round(pct('scipy_equal', 50) / pct('br', 50), 2)},
        'median_nfev': {key: float(np.median(v)) for key, v in record.nfev.items()},
        'median_njev': {key: float(np.median(v)) for key, v in record.njev.items()},
        'frac_leq': {'fixed_vs_scipy_equal': leq('fixed', 'scipy_equal'),
                     'fixed_vs_scipy_converged': leq('fixed_sampled', 'scipy_converged'),
                     'fixed_within_1pct_of_scipy_converged':
                         leq('fixed_sampled', 'scipy_converged', 1.01),
                     'br_vs_scipy_equal': leq('br', 'scipy_equal')},
        'median_objective': {key: float(np.median(v)) for key, v in objectives.items()
                             if key != 'fixed_sampled'},
        'br_stops': record.stops,
    }


# -- on the window fits of a run ----------------------------------------------------------------

@dataclasses.dataclass
class RecordedComparison:
    """What :func:`compare_recorded_fits` measured on the compared windows.

    Solvers: (a) ours with the run's budget; (b) scipy with as many residual evaluations as
    (a) used; (c) scipy converged (its default tolerances); (d) ours until F <= (c)'s F
    (1 + ``REL_TOL``); (e) ours until F <= (b)'s F (1 + ``REL_TOL``).

    Attributes
    ----------
    compared, sizes : int, list of int
        Windows compared, and their sample counts.
    us, objectives : dict
        Solver -> per-window time (us, the least over the repeats) and F, arrays.
    ours_evals : list of int
        Residual evaluations of (a) per window.
    scipy_nfev, scipy_njev : dict
        (b), (c) -> residual and Jacobian evaluations per window.
    iterations, reached, stops : dict
        (d), (e) -> LM iterations per window, whether F reached the target, and why the
        untimed search for the iteration count stopped ('reached', 'stalled', 'cap').
    elapsed_s : float
        Wall time of the comparison (s).
    """

    compared: int
    sizes: list
    us: dict
    objectives: dict
    ours_evals: list
    scipy_nfev: dict
    scipy_njev: dict
    iterations: dict
    reached: dict
    stops: dict
    elapsed_s: float


def _best_time(call: Callable, reset: Callable, repeats: int):
    """min over ``repeats`` of the perf_counter time of ``call()`` (``reset()`` untimed before
    each); the result of the last call."""
    best = float('inf')
    result = None
    for _ in range(repeats):
        reset()
        start = time.perf_counter()
        result = call()
        best = min(best, time.perf_counter() - start)
    return best, result


def compare_recorded_fits(fits: Sequence[tuple], layers: Sequence[int], options: LmbrOptions,
                          *, windows: int, repeats: int) -> RecordedComparison:
    """Ours (``LmbrNetwork.fit`` at fixed alpha, beta) against scipy
    ``least_squares(method='lm')`` on the same objective, start point and window, for
    ``windows`` of the recorded window fits, evenly spaced.

    Parameters
    ----------
    fits : sequence of tuple
        ``(X, T, start parameters, alpha, beta, mu)`` of each recorded fit.
    layers : sequence of int
        The network's layer sizes.
    options : LmbrOptions
        The run's estimator options (its damping and iteration budget).
    windows : int
        Windows to compare (at most ``len(fits)``).
    repeats : int
        Timed runs per window and solver; the least is kept.

    Returns
    -------
    RecordedComparison
    """
    picked = np.unique(np.linspace(0, len(fits) - 1, min(windows, len(fits))).astype(int))
    times = {key: [] for key in RECORDED}
    out = RecordedComparison(
        compared=len(picked), sizes=[], us={}, objectives={key: [] for key in RECORDED},
        ours_evals=[], scipy_nfev={'b': [], 'c': []}, scipy_njev={'b': [], 'c': []},
        iterations={'d': [], 'e': []}, reached={'d': [], 'e': []}, stops={'d': [], 'e': []},
        elapsed_s=0.0)
    nets = _Solvers(layers, options)
    started = time.perf_counter()
    for i in picked:
        _compare_window(fits[i], nets, out, times, repeats=repeats)
    out.elapsed_s = time.perf_counter() - started
    out.us = {key: np.asarray(v) * 1e6 for key, v in times.items()}
    out.objectives = {key: np.asarray(v) for key, v in out.objectives.items()}
    return out


class _Solvers:
    """The networks of a recorded comparison: ``net`` fits with the run's options,
    ``stepper`` one LM iteration per call, ``probe`` evaluates F."""

    def __init__(self, layers: Sequence[int], options: LmbrOptions) -> None:
        self.layers, self.options = layers, options
        self.net = LmbrNetwork(layers=layers, options=options)
        self.stepper = LmbrNetwork(layers=layers,
                                   options=dataclasses.replace(options, max_iterations=1))
        self.probe = LmbrNetwork(layers=layers, options=options)


def _compare_window(fit: tuple, nets: _Solvers, out: RecordedComparison, times: dict, *,
                    repeats: int) -> None:
    """The five solvers of :class:`RecordedComparison` on one recorded window fit."""
    from scipy.optimize import least_squares

    X, T, w0, alpha, beta, mu0 = fit
    out.sizes.append(X.shape[0])
    objectives = out.objectives

    def objective(vec):
        nets.probe.set_parameters(vec)
        return nets.probe.objective(X, T, alpha=alpha, beta=beta)

    def start(network):
        def reset():
            network.set_parameters(w0)
            network.mu = mu0
        return reset
    # (a) ours, the run's budget
    t, res = _best_time(lambda: nets.net.fit(X, T, alpha=alpha, beta=beta), start(nets.net),
                        repeats)
    times['a'].append(t)
    objectives['a'].append(objective(nets.net.parameters))
    out.ours_evals.append(res.evaluations)
    # (b), (c) scipy from the same start: only least_squares is timed
    nets.probe.set_parameters(w0)
    residuals, jacobian, x0 = augmented_problem(nets.probe, X, T, alpha, beta)
    for key, budget in (('b', {'max_nfev': res.evaluations}), ('c', {})):
        t, sol = _best_time(lambda: least_squares(residuals, x0, jac=jacobian, method='lm',
                                                  **budget), lambda: None, repeats)
        times[key].append(t)
        objectives[key].append(objective(sol.x))
        out.scipy_nfev[key].append(int(sol.nfev))
        out.scipy_njev[key].append(int(sol.njev))
    # (d) ours until F <= scipy converged's F (1 + tol), (e) until F <= the F scipy reached
    # on (a)'s budget
    for key, goal in (('d', 'c'), ('e', 'b')):
        target = objectives[goal][-1] * (1.0 + REL_TOL)
        count, stop = _iterations_to(target, nets.stepper, start(nets.stepper), objective,
                                     lambda: nets.stepper.fit(X, T, alpha=alpha, beta=beta))
        out.stops[key].append(stop)
        long = LmbrNetwork(layers=nets.layers,
                           options=dataclasses.replace(nets.options, max_iterations=count))
        t, res = _best_time(lambda: long.fit(X, T, alpha=alpha, beta=beta), start(long),
                            repeats)
        times[key].append(t)
        objectives[key].append(objective(long.parameters))
        out.iterations[key].append(res.iterations)
        out.reached[key].append(objectives[key][-1] <= target)


def _iterations_to(target: float, stepper, reset, objective, step) -> tuple[int, str]:
    """LM iterations our fit needs to bring F to ``target``, found untimed one iteration per
    ``step()`` call of ``stepper`` (a 1-iteration network) from ``reset()``: (count in 1 ..
    MAX_ITERATIONS_TO_OPTIMUM, 'reached' | 'stalled' | 'cap')."""
    reset()
    count = 0
    while objective(stepper.parameters) > target:
        if count >= MAX_ITERATIONS_TO_OPTIMUM:
            return MAX_ITERATIONS_TO_OPTIMUM, 'cap'
        res = step()
        count += res.iterations
        if res.stop != 'iterations':   # 'mu_max' (no decrease above rounding), 'gradient'
            return min(max(count, 1), MAX_ITERATIONS_TO_OPTIMUM), 'stalled'
    return min(max(count, 1), MAX_ITERATIONS_TO_OPTIMUM), 'reached'
