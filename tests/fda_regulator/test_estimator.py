import numpy as np
import pytest
from fda_regulator.estimator import OnlineMlp, updates_in_place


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


def test_numpy_estimator_matches_a_plain_torch_one():
    """The same MLP in torch (as in scripts/bench.sh regulator), trained on the same samples
    from the same weights, gives the same predictions to rounding."""
    torch = pytest.importorskip('torch')
    net = OnlineMlp(layers=(2, 30, 30, 1), learning_rate=0.1, steps_per_sample=5, seed=2)
    layers = []
    for i, (w, b) in enumerate(zip(net.weights, net.biases)):
        lin = torch.nn.Linear(w.shape[1], w.shape[0], dtype=torch.float64)
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w))
            lin.bias.copy_(torch.from_numpy(b))
        layers.append(lin)
        if i < len(net.weights) - 1:
            layers.append(torch.nn.Tanh())
    model = torch.nn.Sequential(*layers)
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    rng = np.random.default_rng(1)
    for _ in range(300):
        x = rng.uniform(-1, 1, 2)
        t = np.array([0.5 * np.sin(x[0] * x[1])])
        net.train(x, t)
        xt, tt = torch.from_numpy(x), torch.from_numpy(t)
        for _ in range(5):
            opt.zero_grad()
            (0.5 * ((model(xt) - tt) ** 2).sum()).backward()
            opt.step()
    probe = rng.uniform(-1, 1, (20, 2))
    with torch.no_grad():
        expected = model(torch.from_numpy(probe)).numpy()[:, 0]
    got = np.array([net.predict(p)[0] for p in probe])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10)


def test_blas_rank_one_update_matches_numpy_outer_product():
    """The dger path (weights updated in place by BLAS) and the numpy fallback train alike."""
    fast = OnlineMlp(layers=(2, 30, 30, 1), learning_rate=0.15, steps_per_sample=3, seed=5)
    plain = OnlineMlp(layers=(2, 30, 30, 1), learning_rate=0.15, steps_per_sample=3, seed=5)
    assert fast._dger is not None
    plain._dger = None
    rng = np.random.default_rng(2)
    for _ in range(200):
        x = rng.uniform(-1, 1, 2)
        t = np.array([0.5 * np.sin(x[0] * x[1])])
        np.testing.assert_allclose(fast.train(x, t), plain.train(x, t), rtol=0, atol=1e-12)
    for w_fast, w_plain in zip(fast.weights + fast.biases, plain.weights + plain.biases):
        np.testing.assert_allclose(w_fast, w_plain, rtol=0, atol=1e-12)


def test_in_place_probe_refuses_an_array_blas_would_copy():
    assert updates_in_place(np.zeros((4, 3), order='F'))
    assert not updates_in_place(np.zeros((4, 3), order='C'))
