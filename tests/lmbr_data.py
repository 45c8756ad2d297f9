"""The training windows of the LM-BR tests (fda_regulator.lmbr and its scipy benchmark)."""
import numpy as np


def smooth_windows(n, layers, seed=0):
    """``n`` inputs uniform on [-1, 1]^layers[0] and smooth targets (tanh, product and sine
    terms, one column per output of ``layers``) with noise of std 0.01. Shapes (n, layers[0]),
    (n, layers[-1])."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, (n, layers[0]))
    T = np.column_stack([0.5 * np.tanh(1.5 * X[:, 0]) + 0.3 * X[:, 1] * X[:, 2] - 0.2 * X[:, 2]
                         + o * 0.4 * np.sin(2.0 * X[:, 1]) for o in range(layers[-1])])
    return X, T + 0.01 * rng.standard_normal(T.shape)
