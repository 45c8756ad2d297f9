import numpy as np
import pytest
from fda_regulator.estimator import OnlineMlp


@pytest.mark.parametrize('activation', ['tanh', 'sigmoid'])
def test_back_propagation_matches_finite_differences(activation):
    net = OnlineMlp(layers=(2, 4, 3, 1), learning_rate=1e-3, seed=3, activation=activation)
    x, target = np.array([0.3, -0.7]), np.array([0.25])

    def loss(n):
        return 0.5 * float(np.sum((target - n.predict(x)) ** 2))

    before = [w.copy() for w in net.weights]
    expected = []
    for i, w in enumerate(net.weights):
        grad = np.zeros_like(w)
        for idx in np.ndindex(w.shape):
            w[idx] += 1e-6
            up = loss(net)
            w[idx] -= 2e-6
            down = loss(net)
            w[idx] += 1e-6
            grad[idx] = (up - down) / 2e-6
        expected.append(before[i] - 1e-3 * grad)
    net.train(x, target)
    for got, want in zip(net.weights, expected):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def test_learns_a_failure_function_on_line():
    rng = np.random.default_rng(0)
    net = OnlineMlp(layers=(2, 30, 30, 1), learning_rate=0.1, steps_per_sample=5, seed=0)
    first = []
    for i in range(3000):
        x = rng.uniform(-1, 1, 2)
        err = net.train(x, [0.5 * np.sin(x[0] * x[1])])
        first.append(abs(err[0]))
    assert np.mean(first[-200:]) < 0.2 * np.mean(first[:200])


def test_seed_reproducible_and_divergence_detected():
    a = OnlineMlp(layers=(2, 5, 1), learning_rate=0.1, seed=4)
    b = OnlineMlp(layers=(2, 5, 1), learning_rate=0.1, seed=4)
    assert all(np.array_equal(p, q) for p, q in zip(a.weights, b.weights))
    assert a.finite()
    a.weights[0][0, 0] = np.nan
    assert not a.finite()


@pytest.mark.parametrize('kwargs', [dict(layers=(2,)), dict(layers=(2, 0, 1)),
                                    dict(layers=(2, 1), activation='relu6')])
def test_bad_structures(kwargs):
    with pytest.raises(ValueError):
        OnlineMlp(learning_rate=0.1, **kwargs)
