"""NF, the on-line estimator of the failure dynamics: its block-averaged target, its training
pattern, its estimates and a restart on its window."""
import numpy as np
import pytest
from fda_bringup.scenario import parse_scenario
from fda_core.history import SignalHistory
from fda_regulator.estimator import OnlineMlp
from fda_regulator.lmbr import WindowEstimator
from fda_regulator.online_estimator import BlockAverage, OnlineEstimator

BACKPROP = ("regulator: {law: first, estimator: {layers: [2, 5, 1], inputs: ['y(k)', "
            "'y(k-1)'], learning_rate: 0.1}}\n")
LMBR = ("regulator: {law: search, estimator: {type: lmbr, layers: [3, 3, 1], inputs: ['y(k)', "
        "'y(k-1)', '0.5*u(k)'], window: 4}}\n")


def estimator(text, seed=3):
    spec = parse_scenario('steps: 10\n' + text).regulator.estimator
    return OnlineEstimator(spec, n_controlled=1, n_inputs=1, seed=seed, error_limit=20.0)


def history(ys, us):
    """y(k), y(k-1), ... = ys and u(k-1), u(k-2), ... = us, newest first."""
    h = SignalHistory(4, 1, 1, [0.0])
    for y in reversed(ys):
        h.y.appendleft(np.array([y]))
    for u in reversed(us):
        h.u.appendleft(np.array([u]))
    return h


def test_block_average_is_the_mean_so_far_then_each_full_block_held():
    avg = BlockAverage(3)
    targets = [float(avg.update(np.array([v]))[0]) for v in (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)]
    # 1, (1+2)/2, (1+2+3)/3; the block 4, 5, 6 is full at 6: its mean 5 from there on
    assert targets == [1.0, 1.5, 2.0, 2.0, 2.0, 5.0, 5.0]
    avg.reset()
    assert float(avg.update(np.array([8.0]))[0]) == 8.0


def test_start_stop_and_the_steps_it_keeps():
    nf = estimator(BACKPROP)
    assert not nf.running and nf.start_step == nf.first_start_step == -1
    nf.start(5)
    assert nf.running and len(nf.networks) == 1 and isinstance(nf.networks[0], OnlineMlp)
    assert nf.start_step == nf.first_start_step == 5 and len(nf.patterns) == 1
    nf.samples_seen = 4
    nf.stop()
    assert not nf.running
    nf.start(9)
    assert (nf.start_step, nf.first_start_step, nf.samples_seen) == (9, 5, 0)


def test_training_pattern_is_the_inputs_of_step_k_minus_1_and_errors_come_before_the_update():
    nf = estimator(BACKPROP)
    nf.start(0)
    # at offset 1, y(k) and y(k-1) of the pattern are the history's y(k-1) = 0.3, y(k-2) = 0.2
    expected = 0.05 - nf.networks[0].predict(np.array([0.3, 0.2]))[0]
    h = history(ys=[0.4, 0.3, 0.2], us=[1.0, 2.0])
    errors = nf.train(7, np.array([0.05]), h.sampler(1), h.u[0])
    assert errors == [pytest.approx(expected, rel=1e-15)]
    assert nf.samples_seen == 1 and len(nf.patterns[0]) == 1
    x, target = next(iter(nf.patterns[0]))
    np.testing.assert_array_equal(x, [0.3, 0.2])
    np.testing.assert_array_equal(target, [0.05])


def test_estimate_and_its_u_derivative_through_a_scaled_input():
    nf = estimator(LMBR)
    nf.start(0)
    net = nf.networks[0]
    assert isinstance(net, WindowEstimator)
    h = history(ys=[0.4, 0.3, 0.2], us=[1.0, 2.0])
    nf.begin(7, h.sampler(0))
    u = np.array([0.6])
    value, jac = nf.estimate(u, jacobian=True)
    out, dx = net.input_jacobian(np.array([0.4, 0.3, 0.3]))   # 0.5 * u(k) = 0.3
    np.testing.assert_array_equal(value, out)
    assert jac.shape == (1, 1) and jac[0, 0] == pytest.approx(0.5 * dx[0, 2], rel=1e-15)
    assert nf.estimate(u)[1] is None


def test_without_u_among_the_inputs_the_derivative_is_zero():
    nf = estimator(BACKPROP)
    nf.start(0)
    h = history(ys=[0.4, 0.3, 0.2], us=[1.0, 2.0])
    nf.begin(7, h.sampler(0))
    value, jac = nf.estimate(np.array([5.0]), jacobian=True)
    assert value.shape == (1,) and np.array_equal(jac, np.zeros((1, 1)))


@pytest.mark.parametrize('text', [BACKPROP, LMBR], ids=['backprop', 'lmbr'])
def test_a_restart_is_seeded_anew_and_fitted_on_the_recent_window(text):
    nf = estimator(text)
    nf.start(0)
    rng = np.random.default_rng(0)
    for k in range(1, 7):
        h = history(ys=list(rng.uniform(-1, 1, 3)), us=list(rng.uniform(-1, 1, 2)))
        nf.train(k, np.array([rng.uniform(-0.1, 0.1)]), h.sampler(1), h.u[0])
    old = nf.networks[0]
    patterns = nf.patterns
    nf.restart(seed=100, fits=2)
    fresh = nf.networks[0]
    assert fresh is not old and nf.patterns is patterns     # the pattern windows go on
    unfitted = nf.new_networks(100)[0]
    if isinstance(fresh, WindowEstimator):
        xs, ts = old.samples()
        np.testing.assert_array_equal(fresh.samples()[0], xs)     # the window's 4 patterns
        np.testing.assert_array_equal(fresh.samples()[1], ts)
        assert fresh.count == 4
        assert not np.array_equal(fresh.network.parameters, unfitted.network.parameters)
    else:
        for _ in range(2):
            for x, t in patterns[0]:
                unfitted.train(x, t)
        for a, b in zip(fresh.weights, unfitted.weights):
            np.testing.assert_array_equal(a, b)
