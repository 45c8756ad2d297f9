import math
import tracemalloc

import numpy as np
import pytest
from fda_experiments.lmbr_benchmark import narma_sequence
from fda_regulator import lmbr
from fda_regulator.lmbr import LmbrNetwork, LmbrOptions, WindowEstimator
from lmbr_data import smooth_windows

NETS = [(3, 3, 1), (3, 4, 2)]


def _smooth(X):
    return 0.5 * np.tanh(1.5 * X[:, :1]) + 0.3 * X[:, 1:2] * X[:, 2:3] - 0.2 * X[:, 2:3]


def _init_hyperparameters(net, X, T):
    """trainbr's first-fit rule, written out independently."""
    e = net.predict_batch(X) - T
    sse, ssw, p = float(np.sum(e * e)), float(net.parameters @ net.parameters), net.n_params
    beta = (e.size - p) / (2.0 * sse)
    beta = beta if beta > 0.0 else 1.0
    return p / (2.0 * ssw), beta


@pytest.mark.parametrize('layers', NETS)
def test_residual_jacobian_matches_central_differences(layers):
    net = LmbrNetwork(layers=layers, seed=3)
    net.set_parameters(net.parameters + np.random.default_rng(1).normal(0.0, 0.3, net.n_params))
    X, T = smooth_windows(7, layers)
    e, jac = net.residual_jacobian(X, T)
    np.testing.assert_allclose(e, (net.predict_batch(X) - T).ravel(), rtol=0, atol=1e-14)
    p0, h = net.parameters, 1e-6
    numeric = np.empty_like(jac)
    for i in range(net.n_params):
        step = np.zeros(net.n_params)
        step[i] = h
        net.set_parameters(p0 + step)
        up = (net.predict_batch(X) - T).ravel()
        net.set_parameters(p0 - step)
        down = (net.predict_batch(X) - T).ravel()
        numeric[:, i] = (up - down) / (2.0 * h)
    assert jac.shape == (7 * layers[2], net.n_params)
    np.testing.assert_allclose(jac, numeric, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize('layers', NETS)
def test_input_jacobian_and_predict_match(layers):
    net = LmbrNetwork(layers=layers, seed=5)
    x = np.array([0.3, -0.7, 0.2])
    y, dydx = net.input_jacobian(x)
    np.testing.assert_allclose(y, net.predict(x), rtol=0, atol=1e-15)
    np.testing.assert_allclose(net.predict_batch(x[None])[0], y, rtol=0, atol=1e-15)
    numeric = np.empty((layers[2], layers[0]))
    for i in range(layers[0]):
        dx = np.zeros(3)
        dx[i] = 1e-6
        numeric[:, i] = (net.predict(x + dx) - net.predict(x - dx)) / 2e-6
    assert dydx.shape == (layers[2], layers[0])
    np.testing.assert_allclose(dydx, numeric, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize('layers', NETS)
@pytest.mark.parametrize('regularization', [True, False])
def test_one_iteration_is_the_trainbr_step_and_update(layers, regularization):
    """Written-out trainbr: init, LM step, gamma at the new point, MacKay update."""
    X, T = smooth_windows(25, layers)
    opts = LmbrOptions(max_iterations=1, regularization=regularization,
                       challenge_collapsed=False)   # the step alone
    net = LmbrNetwork(layers=layers, seed=2, options=opts)
    w0 = net.parameters
    e, jac = net.residual_jacobian(X, T)
    if regularization:
        alpha, beta = _init_hyperparameters(net, X, T)
    else:
        alpha, beta = 0.0, 1.0
    p = net.n_params
    res = net.fit(X, T)
    assert (res.iterations, res.stop) == (1, 'iterations')
    # the accepted trial was the (evaluations - 1)-th: mu raised tenfold after each failure
    mu = opts.mu_initial * opts.mu_increase ** (res.evaluations - 2)
    assert res.mu == pytest.approx(mu * opts.mu_decrease)
    step = np.linalg.solve(beta * jac.T @ jac + (mu + alpha) * np.eye(p),
                           beta * jac.T @ e + alpha * w0)
    np.testing.assert_allclose(net.parameters, w0 - step, rtol=1e-10, atol=1e-12)
    e1, jac1 = net.residual_jacobian(X, T)
    sse, ssw = float(e1 @ e1), float(net.parameters @ net.parameters)
    assert res.sse == pytest.approx(sse, rel=1e-12)
    if regularization:
        gamma = p - alpha * np.trace(np.linalg.inv(beta * jac1.T @ jac1 + alpha * np.eye(p)))
        assert res.gamma == pytest.approx(gamma, rel=1e-9)
        assert res.alpha == pytest.approx(gamma / (2.0 * ssw), rel=1e-9)
        assert res.beta == pytest.approx((e1.size - gamma) / (2.0 * sse), rel=1e-9)
    else:   # plain LM on the SSE
        assert (res.alpha, res.beta, res.gamma) == (0.0, 1.0, float(p))
        assert (net.alpha, net.beta) == (0.0, 1.0)
    assert res.objective == pytest.approx(res.beta * sse + res.alpha * ssw, rel=1e-12)


def test_each_fit_decreases_its_objective_and_plain_lm_the_sse():
    X, T = smooth_windows(25, (3, 3, 1))
    net = LmbrNetwork(layers=(3, 3, 1), seed=0, options=LmbrOptions(max_iterations=1))
    net.fit(X, T)
    for _ in range(30):
        alpha, beta = net.alpha, net.beta
        before = net.objective(X, T)
        res = net.fit(X, T)
        assert res.initial_objective == pytest.approx(before, rel=1e-12)
        # F at the hyperparameters the step was taken with never increases
        assert net.objective(X, T, alpha=alpha, beta=beta) <= before * (1.0 + 1e-12)
        if res.iterations:
            assert net.objective(X, T, alpha=alpha, beta=beta) < before
        # after the evidence update F = beta E_D + alpha E_W = N_e / 2 (no guard active)
        assert res.objective == pytest.approx(T.size / 2.0, rel=1e-9)
    plain = LmbrNetwork(layers=(3, 3, 1), seed=0, options=LmbrOptions(regularization=False))
    results = [plain.fit(X, T) for _ in range(20)]
    sse = [results[0].initial_objective] + [r.sse for r in results]   # alpha 0, beta 1
    assert all(b <= a for a, b in zip(sse, sse[1:]))
    assert sse[-1] < 0.01 * sse[0]


def test_converges_on_smooth_functions():
    x = np.linspace(-2.0, 2.0, 25)[:, None]
    net = LmbrNetwork(layers=(1, 4, 1), seed=0)
    for _ in range(60):
        res = net.fit(x, np.sin(1.5 * x))
    assert math.sqrt(res.sse / 25) < 0.01      # the target's rms is 0.7
    rng = np.random.default_rng(1)
    X = rng.uniform(-1.0, 1.0, (25, 3))
    net = LmbrNetwork(layers=(3, 4, 1), seed=0)
    for _ in range(100):
        res = net.fit(X, _smooth(X))
    assert math.sqrt(res.sse / 25) < 0.03
    assert 1.0 < res.gamma < net.n_params
    test = rng.uniform(-1.0, 1.0, (200, 3))
    assert np.sqrt(np.mean((net.predict_batch(test) - _smooth(test)) ** 2)) < 0.1   # std 0.38


def _exact_targets(X):
    teacher = LmbrNetwork(layers=(3, 4, 2), seed=11)
    return teacher.predict_batch(X)


@pytest.mark.parametrize('damping', lmbr.DAMPING_SCHEDULES)
@pytest.mark.parametrize('case', ['few_errors', 'zero_targets', 'exact_targets', 'tiny_targets'])
def test_hyperparameters_stay_valid(case, damping):
    rng = np.random.default_rng(4)
    n = 5 if case == 'few_errors' else 20    # N_e = 10 < n_params = 26
    X = rng.uniform(-1.0, 1.0, (n, 3))
    T = {'few_errors': rng.normal(0.0, 0.5, (n, 2)), 'zero_targets': np.zeros((n, 2)),
         'exact_targets': _exact_targets(X), 'tiny_targets': 1e-9 * rng.standard_normal((n, 2))}
    net = LmbrNetwork(layers=(3, 4, 2), seed=0, options=LmbrOptions(damping=damping))
    for _ in range(60):
        res = net.fit(X, T[case])
        assert 0.0 < res.gamma <= net.n_params
        for value in (res.alpha, res.beta, res.objective, res.mu):
            assert math.isfinite(value) and value > 0.0
        assert net.finite()
        assert res.stop in lmbr.STOP_REASONS
    if case == 'exact_targets':
        assert res.sse < 1e-6


def test_warm_start_continues_from_the_previous_fit():
    X, T = smooth_windows(20, (3, 3, 1))
    net = LmbrNetwork(layers=(3, 3, 1), seed=1, options=LmbrOptions(max_iterations=2))
    first = net.fit(X, T)
    assert net.objective(X, T) == pytest.approx(first.objective, rel=1e-12)
    weights = net.parameters
    second = net.fit(X, T)
    assert second.initial_objective == pytest.approx(first.objective, rel=1e-12)
    # the same as one fit of 4 iterations: weights, alpha, beta and mu all carried over
    once = LmbrNetwork(layers=(3, 3, 1), seed=1, options=LmbrOptions(max_iterations=4))
    once.fit(X, T)
    np.testing.assert_allclose(once.parameters, net.parameters, rtol=1e-9, atol=1e-12)
    assert (once.alpha, once.mu) == pytest.approx((net.alpha, net.mu), rel=1e-9)
    assert not np.array_equal(weights, net.parameters)

    def mu_after(mu, res):   # x10 per failed trial, x0.1 per accepted one
        return mu * 10.0 ** (res.evaluations - 1 - 2 * res.iterations)

    assert second.mu == pytest.approx(mu_after(first.mu, second), rel=1e-12)   # warm
    reset = LmbrNetwork(layers=(3, 3, 1), seed=1,
                        options=LmbrOptions(max_iterations=2, reset_mu=True))
    reset.fit(X, T)
    res = reset.fit(X, T)
    assert res.mu == pytest.approx(mu_after(LmbrOptions().mu_initial, res), rel=1e-12)


def test_fixed_hyperparameters_leave_the_network_hyperparameters_alone():
    X, T = smooth_windows(20, (3, 3, 1))
    net = LmbrNetwork(layers=(3, 3, 1), seed=1)
    net.fit(X, T)
    state = (net.alpha, net.beta, net.gamma)
    before = net.objective(X, T, alpha=0.5, beta=40.0)
    res = net.fit(X, T, alpha=0.5, beta=40.0)
    assert (net.alpha, net.beta, net.gamma) == state
    assert (res.alpha, res.beta) == (0.5, 40.0) and math.isnan(res.gamma)
    assert res.objective == pytest.approx(net.objective(X, T, alpha=0.5, beta=40.0))
    assert res.objective < before
    with pytest.raises(ValueError):
        net.fit(X, T, alpha=1.0)


def test_public_lapack_fallback_gives_the_same_fit(monkeypatch):
    X, T = smooth_windows(20, (3, 4, 2))
    fast = LmbrNetwork(layers=(3, 4, 2), seed=0)
    results = [fast.fit(X, T) for _ in range(5)]
    monkeypatch.setattr(lmbr, '_SOLVE', lmbr._solve_public)
    monkeypatch.setattr(lmbr, '_INV', lmbr._inv_public)
    slow = LmbrNetwork(layers=(3, 4, 2), seed=0)
    for want in results:
        got = slow.fit(X, T)
        assert got.objective == pytest.approx(want.objective, rel=1e-9)
    np.testing.assert_allclose(slow.parameters, fast.parameters, rtol=1e-8, atol=1e-10)


def test_singular_plain_lm_and_nonfinite_data_are_handled():
    X, T = smooth_windows(4, (3, 3, 1))      # N_e = 4 < 16 parameters: J^T J singular
    plain = LmbrNetwork(layers=(3, 3, 1), options=LmbrOptions(regularization=False))
    with np.errstate(all='raise'):
        for _ in range(20):
            plain.fit(X, T)
    assert plain.finite()
    net = LmbrNetwork(layers=(3, 3, 1))
    weights = net.parameters
    T[1, 0] = np.nan
    res = net.fit(X, T)
    assert res.stop == 'nonfinite' and res.iterations == 0
    assert np.array_equal(net.parameters, weights) and net.alpha is None


def _narma(steps, seed):
    return narma_sequence(steps, 1, np.random.default_rng(seed))


@pytest.mark.parametrize('live', [
    {},                                     # both ways out (the default)
    {'challenge_collapsed': False},         # the restart of a dead hidden layer alone
    {'restart_dead': False},                # the evidence challenge alone
], ids=['both', 'restart_dead', 'challenge_collapsed'])
def test_dead_hidden_layer_is_restarted_on_line(live):
    """fy of a few hundredths: with neither way out the hidden weights decay to exactly 0 and
    the estimator is a moving average for good; with either, it tracks the failure dynamics
    (the challenge gets there before the path has died)."""
    X, T = _narma(600, 0)

    def one_step_mse(options):
        est = WindowEstimator(layers=(3, 3, 1), window=20, seed=0, options=options)
        errors, restarts = [], 0
        for k in range(len(X) - 1):
            est.add(X[k], T[k])
            if est.ready:
                restarts += est.fit().restarted
                if k >= 300:
                    errors.append(float(est.predict(X[k + 1])[0] - T[k + 1, 0]) ** 2)
        return np.mean(errors), restarts, est.network

    dead_mse, restarts, dead = one_step_mse(LmbrOptions(restart_dead=False,
                                                        challenge_collapsed=False))
    assert restarts == 0 and not np.abs(dead.parameters[:-1]).any()   # only b2 left
    live_mse, restarts, _ = one_step_mse(LmbrOptions(**live))
    assert restarts >= 1
    assert live_mse < 0.25 * dead_mse
    assert live_mse < 0.1 * T[300:].var()


def test_alpha_cap_keeps_the_collapsed_state_bounded():
    X, T = smooth_windows(20, (3, 3, 1))
    T = T * 0 + 0.01 * np.random.default_rng(3).standard_normal(T.shape)   # no structure
    net = LmbrNetwork(layers=(3, 3, 1), options=LmbrOptions(restart_dead=False))
    for _ in range(50):
        res = net.fit(X, T)
        assert res.alpha <= 1e4 * res.beta * 20 * (1.0 + 1e-12)


def test_window_estimator_ring_buffer():
    est = WindowEstimator(layers=(2, 3, 1), window=4, min_samples=3)
    buffers = (est._x, est._t)
    rows = [(np.array([k, -k], dtype=float), np.array([10.0 * k])) for k in range(1000)]
    for k, (x, t) in enumerate(rows[:10]):
        est.add(x, t)
        X, T = est.samples()
        n = min(k + 1, 4)
        assert est.ready == (k + 1 >= 3)
        np.testing.assert_array_equal(X[:, 0], np.arange(k + 1 - n, k + 1))
        np.testing.assert_array_equal(T[:, 0], 10.0 * np.arange(k + 1 - n, k + 1))
    with pytest.raises(RuntimeError):
        WindowEstimator(layers=(2, 3, 1), window=4).fit()
    for x, t in rows[10:]:
        est.add(x, t)
    assert est._x is buffers[0] and est._t is buffers[1] and est._x.shape == (8, 2)
    np.testing.assert_array_equal(est.samples()[0][:, 0], [996, 997, 998, 999])
    with pytest.raises(ValueError):
        WindowEstimator(layers=(2, 3, 1), window=4, min_samples=5)


def test_window_estimator_memory_does_not_grow():
    X, T = _narma(1000, 1)
    est = WindowEstimator(layers=(3, 3, 1), window=20)
    for k in range(100):
        est.add(X[k], T[k])
        if est.ready:
            est.fit()
    tracemalloc.start()
    try:
        for k in range(100, 300):
            est.add(X[k], T[k])
            est.fit()
        first = tracemalloc.get_traced_memory()[0]
        for k in range(300, 1000):
            est.add(X[k], T[k])
            est.fit()
            est.predict(X[k])
            est.input_jacobian(X[k])
        last = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert last - first < 4096
    assert len(est.network._work) == 1


def test_same_seed_gives_bit_identical_parameters():
    X, T = _narma(400, 2)

    def run(seed):
        est = WindowEstimator(layers=(3, 3, 1), window=10, seed=seed)
        for k in range(len(X)):
            est.add(X[k], T[k])
            if est.ready:
                est.fit()
        return est.network.parameters, est.network.alpha

    (a, alpha_a), (b, alpha_b) = run(7), run(7)
    assert np.array_equal(a, b) and alpha_a == alpha_b
    assert not np.array_equal(a, run(8)[0])


def test_options_are_validated():
    for bad in ({'max_iterations': 0}, {'mu_decrease': 1.5}, {'mu_initial': 0.0},
                {'min_gradient': -1.0}, {'max_alpha_ratio': 0.0}, {'damping': 'nielsen'},
                {'mu_tau': 0.0}, {'initial_beta': 'one'}):
        with pytest.raises(ValueError):
            LmbrOptions(**bad)
    with pytest.raises(ValueError):
        LmbrNetwork(layers=(3, 2, 2, 1))


# ------------------------------------------------------------------ damping 'gain_ratio'
GAIN = LmbrOptions(damping='gain_ratio')
DAMPING = lmbr.DAMPING_SCHEDULES
GAIN_RATIO = ('gain_ratio', 'scaled_gain_ratio')


@pytest.mark.parametrize('layers', NETS)
def test_one_gain_ratio_iteration_is_nielsens_step_and_update(layers):
    """Written-out Nielsen (1999): mu from tau max diag(beta J^T J + alpha I), x2, x4, ... on
    failed trials, then x max(1/3, 1 - (2 rho - 1)^3) from the gain ratio of the step."""
    X, T = smooth_windows(25, layers)
    opts = LmbrOptions(max_iterations=1, damping='gain_ratio', challenge_collapsed=False)
    net = LmbrNetwork(layers=layers, seed=2, options=opts)
    assert math.isnan(net.mu)                              # set by the first fit
    w0 = net.parameters
    e, jac = net.residual_jacobian(X, T)
    alpha, beta = _init_hyperparameters(net, X, T)
    p = net.n_params
    a = beta * jac.T @ jac + alpha * np.eye(p)
    grad = beta * jac.T @ e + alpha * w0                   # grad F / 2
    mu = opts.mu_tau * np.max(np.diag(a))
    res = net.fit(X, T)
    assert (res.iterations, res.stop) == (1, 'iterations')
    failed = res.evaluations - 2
    mu *= 2.0 ** (failed * (failed + 1) // 2)              # nu = 2, 4, 8, ...
    step = np.linalg.solve(a + mu * np.eye(p), grad)
    np.testing.assert_allclose(net.parameters, w0 - step, rtol=1e-9, atol=1e-12)
    before = beta * (e @ e) + alpha * (w0 @ w0)
    after = beta * res.sse + alpha * res.ssw               # at the step's alpha, beta
    model = before - (beta * np.sum((e - jac @ step) ** 2) + alpha * np.sum((w0 - step) ** 2))
    assert model == pytest.approx(step @ grad + mu * (step @ step), rel=1e-9)   # L(0) - L(h)
    rho = (before - after) / model
    assert rho > 0.0
    assert res.mu == pytest.approx(mu * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), rel=1e-9)


@pytest.mark.parametrize('damping', GAIN_RATIO)
@pytest.mark.parametrize('layers', NETS)
def test_gain_ratio_decreases_f_at_fixed_hyperparameters(layers, damping):
    X, T = smooth_windows(20, layers, seed=1)
    net = LmbrNetwork(layers=layers, seed=0, options=LmbrOptions(damping=damping))
    net.fit(X, T)
    alpha, beta = net.alpha, net.beta
    net.options = LmbrOptions(damping=damping, max_iterations=1, min_gradient=0.0)
    values = [net.objective(X, T, alpha=alpha, beta=beta)]
    for _ in range(80):
        res = net.fit(X, T, alpha=alpha, beta=beta)
        values.append(net.objective(X, T, alpha=alpha, beta=beta))
        assert res.objective == pytest.approx(values[-1], rel=1e-12)
        if res.iterations:
            assert values[-1] < values[-2]
        else:
            assert values[-1] == values[-2] and res.stop in ('mu_max', 'gradient')
    assert all(b <= a for a, b in zip(values, values[1:]))
    assert values[-1] < 0.9 * values[0]


@pytest.mark.parametrize('damping', GAIN_RATIO)
def test_gain_ratio_converges_on_smooth_functions(damping):
    x = np.linspace(-2.0, 2.0, 25)[:, None]
    net = LmbrNetwork(layers=(1, 4, 1), seed=0, options=LmbrOptions(damping=damping))
    for _ in range(60):
        res = net.fit(x, np.sin(1.5 * x))
    assert math.sqrt(res.sse / 25) < 0.01      # the target's rms is 0.7
    rng = np.random.default_rng(1)
    X = rng.uniform(-1.0, 1.0, (25, 3))
    net = LmbrNetwork(layers=(3, 4, 1), seed=0, options=LmbrOptions(damping=damping))
    for _ in range(100):
        res = net.fit(X, _smooth(X))
    assert math.sqrt(res.sse / 25) < 0.03
    assert 1.0 < res.gamma < net.n_params
    test = rng.uniform(-1.0, 1.0, (200, 3))
    assert np.sqrt(np.mean((net.predict_batch(test) - _smooth(test)) ** 2)) < 0.1


@pytest.mark.parametrize('damping', DAMPING)
def test_same_seed_gives_bit_identical_results_for_both_schedules(damping):
    X, T = _narma(400, 2)

    def run(seed):
        est = WindowEstimator(layers=(3, 3, 1), window=10, seed=seed,
                              options=LmbrOptions(damping=damping))
        results = []
        for k in range(len(X)):
            est.add(X[k], T[k])
            if est.ready:
                results.append(est.fit())
        return est.network.parameters, results

    (a, res_a), (b, res_b) = run(7), run(7)
    assert np.array_equal(a, b) and res_a == res_b
    assert not np.array_equal(a, run(8)[0])


def test_gain_ratio_warm_start_singular_and_nonfinite_cases():
    X, T = smooth_windows(20, (3, 3, 1))
    net = LmbrNetwork(layers=(3, 3, 1), seed=1,
                      options=LmbrOptions(max_iterations=2, damping='gain_ratio'))
    net.fit(X, T)
    net.fit(X, T)
    once = LmbrNetwork(layers=(3, 3, 1), seed=1,
                       options=LmbrOptions(max_iterations=4, damping='gain_ratio'))
    once.fit(X, T)     # nu is 2 after every accepted step: two calls of 2 = one call of 4
    np.testing.assert_allclose(once.parameters, net.parameters, rtol=1e-9, atol=1e-12)
    assert once.mu == pytest.approx(net.mu, rel=1e-9)
    net.mu = 123.0     # an assigned mu is the warm start; with reset_mu, tau's rule again
    twin = net.copy()
    twin.options = LmbrOptions(max_iterations=1, damping='gain_ratio', reset_mu=True)
    first = net.copy()
    first.options = twin.options
    first.mu = math.nan
    assert twin.fit(X, T).mu == first.fit(X, T).mu
    X4, T4 = smooth_windows(4, (3, 3, 1))      # N_e = 4 < 16 parameters: J^T J singular
    plain = LmbrNetwork(layers=(3, 3, 1),
                        options=LmbrOptions(regularization=False, damping='gain_ratio'))
    with np.errstate(all='raise'):
        for _ in range(20):
            plain.fit(X4, T4)
    assert plain.finite()
    T4[1, 0] = np.nan
    fresh = LmbrNetwork(layers=(3, 3, 1), options=GAIN)
    res = fresh.fit(X4, T4)
    assert res.stop == 'nonfinite' and res.iterations == 0 and fresh.alpha is None


def test_gain_ratio_restarts_a_dead_hidden_layer():
    """As test_dead_hidden_layer_is_restarted_on_line: the schedule does not avoid the dead
    fixed point, the restart (which re-initializes mu from mu_tau) still gets out of it."""
    X, T = _narma(600, 0)

    def one_step_mse(options):
        est = WindowEstimator(layers=(3, 3, 1), window=20, seed=0, options=options)
        errors, restarts = [], 0
        for k in range(len(X) - 1):
            est.add(X[k], T[k])
            if est.ready:
                res = est.fit()
                restarts += res.restarted
                assert math.isfinite(res.mu) and res.mu > 0.0
                if k >= 300:
                    errors.append(float(est.predict(X[k + 1])[0] - T[k + 1, 0]) ** 2)
        return np.mean(errors), restarts, est.network

    dead_mse, restarts, dead = one_step_mse(LmbrOptions(damping='gain_ratio',
                                                        restart_dead=False,
                                                        challenge_collapsed=False))
    assert restarts == 0 and not np.abs(dead.parameters[:-1]).any()
    live_mse, restarts, _ = one_step_mse(GAIN)
    assert restarts >= 1
    assert live_mse < 0.25 * dead_mse
    assert live_mse < 0.1 * T[300:].var()


# ----------------------------------------------------------- damping 'scaled_gain_ratio'
@pytest.mark.parametrize('layers', NETS)
def test_one_scaled_gain_ratio_iteration_is_marquardts_scaled_step(layers):
    """Written out: the step of (A + mu D) dw = grad, A = beta J^T J + alpha I, D = diag(A)
    (Marquardt 1963), mu = mu_tau at the first fit, x2, x4, ... on failed trials, then Nielsen's
    x max(1/3, 1 - (2 rho - 1)^3) with L(0) - L(h) = dw.grad + mu dw.D dw."""
    X, T = smooth_windows(25, layers)
    opts = LmbrOptions(max_iterations=1, damping='scaled_gain_ratio',
                       challenge_collapsed=False)
    net = LmbrNetwork(layers=layers, seed=2, options=opts)
    assert math.isnan(net.mu)
    w0 = net.parameters
    e, jac = net.residual_jacobian(X, T)
    alpha, beta = _init_hyperparameters(net, X, T)
    a = beta * jac.T @ jac + alpha * np.eye(net.n_params)
    scale = np.diag(np.diag(a))
    grad = beta * jac.T @ e + alpha * w0
    res = net.fit(X, T)
    assert (res.iterations, res.stop) == (1, 'iterations')
    failed = res.evaluations - 2
    mu = opts.mu_tau * 2.0 ** (failed * (failed + 1) // 2)
    step = np.linalg.solve(a + mu * scale, grad)
    np.testing.assert_allclose(net.parameters, w0 - step, rtol=1e-9, atol=1e-12)
    before = beta * (e @ e) + alpha * (w0 @ w0)
    after = beta * res.sse + alpha * res.ssw
    model = before - (beta * np.sum((e - jac @ step) ** 2) + alpha * np.sum((w0 - step) ** 2))
    assert model == pytest.approx(step @ grad + mu * (step @ scale @ step), rel=1e-9)
    rho = (before - after) / model
    assert rho > 0.0
    assert res.mu == pytest.approx(mu * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), rel=1e-9)


def test_scaled_gain_ratio_fits_an_exactly_representable_target_without_regularization():
    """A known minimum, F = 0: targets made by a network of the same shape, plain LM (alpha =
    0, so D is diag(J^T J) alone, floored)."""
    rng = np.random.default_rng(3)
    X = rng.uniform(-1.0, 1.0, (30, 3))
    teacher = LmbrNetwork(layers=(3, 3, 1), seed=11)
    T = teacher.predict_batch(X)
    net = LmbrNetwork(layers=(3, 3, 1), seed=0,
                      options=LmbrOptions(regularization=False, damping='scaled_gain_ratio',
                                          max_iterations=200, min_gradient=0.0))
    res = net.fit(X, T)
    assert res.sse < 1e-9 * res.initial_objective
    dead = LmbrNetwork(layers=(3, 3, 1), seed=0, options=net.options)
    vec = dead.parameters
    vec[12:15] = 0.0      # W2 = 0: every hidden-layer column of J is zero, diag(J^T J) too
    dead.set_parameters(vec)
    with np.errstate(all='raise'):
        res = dead.fit(X, T)
    assert dead.finite() and res.iterations >= 1 and res.objective < res.initial_objective


def _replaced_dynamics(n=60, seed=0):
    """A 4.4.2-like window stream: fy = -0.3 y(k) - 0.6 y(k-1) - u(k) of a few tenths, inputs
    [y(k), y(k-1), u(k)] as the estimator sees them after the first failure."""
    rng = np.random.default_rng(seed)
    y = 0.5 * np.sin(0.3 * np.arange(n)) + 0.05 * rng.standard_normal(n)
    u = rng.uniform(-0.05, 0.05, n)
    X = np.stack([y[1:-1], y[:-2], u[1:-1]], axis=1)
    return X, (-0.3 * X[:, 0] - 0.6 * X[:, 1] - X[:, 2])[:, None]


def _on_line(X, T, options, seed):
    est = WindowEstimator(layers=(3, 3, 1), window=20, seed=seed, options=options,
                          min_samples=1)
    collapsed = restarted = 0
    sse = []
    for k in range(len(X)):
        est.add(X[k], T[k])
        res = est.fit()
        collapsed += res.gamma < 1.5
        restarted += res.restarted
        if k >= 30:
            sse.append(res.sse)
    return collapsed, restarted, float(np.mean(sse)), est.network


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_a_collapsed_fit_loses_to_a_fresh_start_by_its_evidence(seed):
    """Fitted from its first sample on, the network falls into the moving-average fixed point
    and, warm-started, stays there on every later window (the hidden path is shrunk but not
    dead, so restart_dead never fires). The challenger gets out within the first window."""
    X, T = _replaced_dynamics()
    off = LmbrOptions(restart_dead=False, challenge_collapsed=False)
    collapsed, restarted, sse, _ = _on_line(X, T, off, seed)
    assert collapsed == len(X) and restarted == 0 and sse > 1.0
    on = LmbrOptions(restart_dead=False)
    collapsed, restarted, sse, net = _on_line(X, T, on, seed)
    assert collapsed <= 15 and restarted >= 1 and sse < 1e-4
    again = _on_line(X, T, on, seed)[3]   # the challengers come from the seeded stream
    assert np.array_equal(net.parameters, again.parameters) and net.alpha == again.alpha


def test_scale_free_initial_beta_shortens_the_collapse():
    X, T = _replaced_dynamics()
    steps = {kind: sum(_on_line(X, T, LmbrOptions(restart_dead=False, initial_beta=kind),
                                seed)[0] for seed in range(5))
             for kind in ('trainbr', 'scale_free')}
    assert steps['scale_free'] < 0.75 * steps['trainbr']   # measured 41 against 76


@pytest.mark.parametrize('scale', [1.0, 100.0])
def test_initial_beta_on_a_window_smaller_than_the_network(scale):
    """N_e < n_params, where trainbr's (N_e - n_params) / (2 E_D) is negative: trainbr takes
    beta = 1; 'scale_free' takes N_e / (2 E_D), so beta E_D starts at N_e / 2 in any units.
    alpha = n_params / (2 E_W) either way, so F starts at (N_e + n_params) / 2."""
    X, T = smooth_windows(5, (3, 3, 1))
    T = scale * T
    for kind in ('trainbr', 'scale_free'):
        net = LmbrNetwork(layers=(3, 3, 1), seed=4,
                          options=LmbrOptions(initial_beta=kind, max_iterations=1))
        e = net.predict_batch(X) - T
        sse, p = float(np.sum(e * e)), net.n_params
        res = net.fit(X, T)
        expected = sse + p / 2.0 if kind == 'trainbr' else (e.size + p) / 2.0
        assert res.initial_objective == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize('layers', NETS)
def test_log_evidence_is_the_laplace_approximation(layers):
    X, T = smooth_windows(30, layers)
    net = LmbrNetwork(layers=layers, seed=3, options=LmbrOptions(max_iterations=20))
    with pytest.raises(ValueError):
        net.log_evidence(X, T)   # no hyperparameters yet
    net.fit(X, T)
    e, jac = net.residual_jacobian(X, T)
    w, a, b, p = net.parameters, net.alpha, net.beta, net.n_params
    F = b * float(e @ e) + a * float(w @ w)
    # ln of (beta/pi)^(N_e/2) (alpha/pi)^(W/2) (2 pi)^(W/2) det(2 (beta J^T J + alpha I))^-1/2
    # exp(-F), written out with its constants
    hessian = 2.0 * (b * jac.T @ jac + a * np.eye(p))
    expected = (0.5 * e.size * math.log(b / math.pi) + 0.5 * p * math.log(a / math.pi)
                + 0.5 * p * math.log(2.0 * math.pi) - 0.5 * np.linalg.slogdet(hessian)[1] - F)
    assert net.log_evidence(X, T) == pytest.approx(expected, rel=1e-10, abs=1e-9)
    # the fitted network explains the window better than its average does
    average = net.copy()
    vec = np.zeros(p)
    vec[net.n_params - layers[2] * (layers[1] + 1):].reshape(layers[2], -1)[:, -1] = \
        T.mean(axis=0)   # output biases only (layout: module docstring)
    average.set_parameters(vec)
    np.testing.assert_allclose(average.predict_batch(X), np.tile(T.mean(axis=0), (30, 1)),
                               rtol=0, atol=1e-15)
    assert net.log_evidence(X, T) > average.log_evidence(X, T)


def test_scale_free_initial_beta_stays_finite_on_an_almost_exact_start():
    """A start that fits the window to 1e-155 (E_D ~ 1e-310, subnormal): N_e / (2 E_D) would be
    inf, and F with it; E_D is floored here as in every other beta update."""
    X, _ = smooth_windows(5, (3, 3, 1))
    net = LmbrNetwork(layers=(3, 3, 1), seed=4)
    T = net.predict_batch(X) + 1e-155
    res = net.fit(X, T)
    assert math.isfinite(res.beta) and math.isfinite(res.objective)
