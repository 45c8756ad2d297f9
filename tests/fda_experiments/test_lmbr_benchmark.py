"""fda_experiments.lmbr_benchmark: scipy's MINPACK LM as the baseline of our LM-BR fits
(fda_regulator.lmbr) on the same objective, and the benchmark's own pieces."""
import numpy as np
import pytest
from fda_experiments.lmbr_benchmark import (MAX_ITERATIONS_TO_OPTIMUM, compare_recorded_fits,
                                            compare_with_scipy, narma_sequence, scipy_window_fit)
from fda_regulator.lmbr import DAMPING_SCHEDULES, LmbrNetwork, LmbrOptions, WindowEstimator
from lmbr_data import smooth_windows

DAMPING = DAMPING_SCHEDULES
GAIN_RATIO = ('gain_ratio', 'scaled_gain_ratio')


def test_lm_matches_scipy_least_squares_at_fixed_hyperparameters():
    pytest.importorskip('scipy')
    for window, seed in [(10, 0), (20, 1), (25, 2)]:
        X, T = smooth_windows(window, (3, 3, 1), seed=seed)
        net = LmbrNetwork(layers=(3, 3, 1), seed=seed,
                          options=LmbrOptions(max_iterations=3))
        net.fit(X, T)                                   # a realistic warm start
        alpha, beta = net.alpha, net.beta
        start = net.copy()
        _, scipy_objective, _ = scipy_window_fit(start, X, T, alpha=alpha, beta=beta)
        ours = net.copy()
        ours.options = LmbrOptions(max_iterations=1000, min_gradient=0.0)   # to convergence
        ours.fit(X, T, alpha=alpha, beta=beta)
        mine = ours.objective(X, T, alpha=alpha, beta=beta)
        assert mine <= scipy_objective * (1.0 + 1e-9) + 1e-12
        np.testing.assert_allclose(start.parameters, net.parameters, rtol=0, atol=0)


def test_gain_ratio_reaches_scipy_converged_objective():
    """At fixed alpha, beta from a warm start: scipy's converged F (MINPACK, default
    tolerances) within 150 LM iterations, and in fewer evaluations than trainbr's schedule
    needs from the same start and mu (it does not always get there in 300 iterations)."""
    pytest.importorskip('scipy')
    for window, seed in [(10, 0), (20, 1), (25, 2), (20, 3), (15, 5)]:
        X, T = smooth_windows(window, (3, 3, 1), seed=seed)
        net = LmbrNetwork(layers=(3, 3, 1), seed=seed,
                          options=LmbrOptions(max_iterations=3, damping='gain_ratio'))
        net.fit(X, T)
        alpha, beta = net.alpha, net.beta
        _, target, _ = scipy_window_fit(net, X, T, alpha=alpha, beta=beta)
        target = target * (1.0 + 1e-9) + 1e-12
        evaluations = {}
        for damping in DAMPING:
            ours = net.copy()
            ours.options = LmbrOptions(max_iterations=1, min_gradient=0.0, damping=damping)
            iterations = evaluations[damping] = 0
            while ours.objective(X, T, alpha=alpha, beta=beta) > target and iterations < 300:
                res = ours.fit(X, T, alpha=alpha, beta=beta)
                assert res.stop == 'iterations'
                iterations += 1
                evaluations[damping] += res.evaluations - 1
            if damping in GAIN_RATIO:
                assert ours.objective(X, T, alpha=alpha, beta=beta) <= target
                assert iterations <= 150
        assert evaluations['gain_ratio'] < evaluations['matlab']
        assert evaluations['scaled_gain_ratio'] < evaluations['matlab']


def test_scaled_gain_ratio_matches_scipy_on_a_toy_window():
    """Same objective, same start, fixed alpha and beta: after enough iterations ours reaches
    scipy's converged F; at the run's 5 iterations, against scipy with as many residual
    evaluations, neither is far behind (on these random windows each wins about half; on the
    case-4 windows of the bench ours wins most)."""
    pytest.importorskip('scipy')
    cases = [(10, 0), (20, 1), (25, 2), (20, 3), (15, 5), (20, 6), (20, 7), (20, 8)]
    for window, seed in cases:
        X, T = smooth_windows(window, (3, 3, 1), seed=seed)
        net = LmbrNetwork(layers=(3, 3, 1), seed=seed,
                          options=LmbrOptions(max_iterations=3, damping='scaled_gain_ratio'))
        for _ in range(5):     # warm-started, as on line
            net.fit(X, T)
        alpha, beta = net.alpha, net.beta
        ours = net.copy()
        ours.options = LmbrOptions(max_iterations=5, damping='scaled_gain_ratio')
        res = ours.fit(X, T, alpha=alpha, beta=beta)
        _, theirs, _ = scipy_window_fit(net, X, T, alpha=alpha, beta=beta,
                                        max_nfev=res.evaluations)
        assert res.objective <= 1.25 * theirs
        _, target, _ = scipy_window_fit(net, X, T, alpha=alpha, beta=beta)
        ours.options = LmbrOptions(max_iterations=300, damping='scaled_gain_ratio',
                                   min_gradient=0.0)
        ours.fit(X, T, alpha=alpha, beta=beta)
        assert ours.objective(X, T, alpha=alpha, beta=beta) <= target * (1.0 + 1e-6) + 1e-12


def test_the_narma_targets_are_the_next_output_less_the_nominal_prediction():
    # X[k] = [y(k), y(k-1), u(k)], T[k] = y(k+1) - (0.3 y(k) + 0.3 u(k)), and the next row's
    # y(k) is this row's y(k+1); the first column of a second output is 0.5 fy u + 0.2 y
    X, T = narma_sequence(50, 2, np.random.default_rng(4))
    assert X.shape == (50, 3) and T.shape == (50, 2)
    np.testing.assert_allclose(T[:-1, 0] + 0.3 * X[:-1, 0] + 0.3 * X[:-1, 2], X[1:, 0],
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(X[1:, 1], X[:-1, 0])
    np.testing.assert_allclose(T[:, 1], 0.5 * T[:, 0] * X[:, 2] + 0.2 * X[:, 0], atol=1e-15)


def test_compare_with_scipy_times_every_step_after_the_first_fit():
    pytest.importorskip('scipy')
    # window 10 is ready at the 10th sample; that step's fit sets alpha, beta and is not
    # compared, so steps + 10 samples give `steps` compared steps; the converged reference
    # runs on compared steps 1, 6, 11 (every 5th from the first)
    found = compare_with_scipy(layers=(3, 3, 1), window=10, steps=12, converged_every=5,
                               options=LmbrOptions(max_iterations=3))
    assert found['steps'] == 12 and found['converged_reference_steps'] == 3
    assert found['max_iterations'] == 3 and sum(found['br_stops'].values()) == 12
    assert all(0.0 <= v <= 1.0 for v in found['frac_leq'].values())
    assert set(found['time_us_p50_p99']) == {'br', 'fixed', 'scipy_equal', 'scipy_converged'}


def test_compare_recorded_fits_runs_the_five_solvers_on_each_window():
    pytest.importorskip('scipy')
    X, T = narma_sequence(40, 1, np.random.default_rng(0))
    est = WindowEstimator(layers=(3, 3, 1), window=15, seed=0)
    fits = []
    for x, t in zip(X, T):
        est.add(x, t)
        if est.ready:
            net = est.network
            if net.alpha is not None:
                Xw, Tw = est.samples()
                fits.append((Xw.copy(), Tw.copy(), net.parameters, net.alpha, net.beta,
                             net.mu))
            est.fit()
    assert len(fits) == 40 - 15     # every fit after the first, which sets alpha, beta
    found = compare_recorded_fits(fits, (3, 3, 1), est.network.options, windows=3, repeats=1)
    assert found.compared == 3 and found.sizes == [15, 15, 15]
    for key in 'abcde':
        assert found.us[key].shape == found.objectives[key].shape == (3,)
        assert np.all(found.us[key] > 0)
    for key in 'de':
        assert set(found.stops[key]) <= {'reached', 'stalled', 'cap'}
        assert all(1 <= n <= MAX_ITERATIONS_TO_OPTIMUM for n in found.iterations[key])
