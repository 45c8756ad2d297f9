"""On-line NN estimator of the failure dynamics: an MLP trained by static back-propagation in
non-batch mode (one gradient step per new sample, or a few), as in section 3.2.1."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

ACTIVATIONS = ('tanh', 'sigmoid')


class OnlineMlp:
    """Multi-layer perceptron ``layers = (n_in, h1, ..., n_out)``: hidden layers ``activation``,
    linear output.

    Parameters
    ----------
    layers : sequence of int
        Neurons per layer, input first, e.g. (2, 30, 30, 1) for section 4.1.1.
    learning_rate : float
        Step of gradient descent on E = 1/2 |target - output|^2 (so MATLAB's MSE convention,
        which halves or doubles it, maps to a factor of 2 here).
    steps_per_sample : int
        Gradient steps taken on each new sample (the text's "epochs"; not stated there).
    seed : int
        Seed of the weight initialization: uniform in +-1/sqrt(fan_in), biases 0.
    activation : {'tanh', 'sigmoid'}
    """

    def __init__(self, *, layers: Sequence[int], learning_rate: float,
                 steps_per_sample: int = 1, seed: int = 0, activation: str = 'tanh') -> None:
        if len(layers) < 2 or any(n < 1 for n in layers):
            raise ValueError(f'layers must be at least two positive sizes, got {list(layers)}')
        if activation not in ACTIVATIONS:
            raise ValueError(f'unknown activation {activation!r}; one of {ACTIVATIONS}')
        rng = np.random.default_rng(seed)
        self.layers = tuple(int(n) for n in layers)
        self.learning_rate = float(learning_rate)
        self.steps_per_sample = int(steps_per_sample)
        self.activation = activation
        self.weights = [rng.uniform(-1.0, 1.0, (n_out, n_in)) / math.sqrt(n_in)
                        for n_in, n_out in zip(self.layers, self.layers[1:])]
        self.biases = [np.zeros(n_out) for n_out in self.layers[1:]]

    def _activate(self, z: np.ndarray) -> np.ndarray:
        """The hidden activation, in place on a fresh array."""
        if self.activation == 'tanh':
            return np.tanh(z, out=z)
        np.negative(z, out=z)
        np.exp(z, out=z)
        z += 1.0
        return np.reciprocal(z, out=z)

    def predict(self, x) -> np.ndarray:
        """Output for input ``x`` (shape (n_in,)); shape (n_out,)."""
        a = np.asarray(x, dtype=float)
        last = len(self.weights) - 1
        for i in range(last):
            a = self._activate(self.weights[i] @ a + self.biases[i])
        return self.weights[last] @ a + self.biases[last]

    def input_jacobian(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Output for ``x`` (shape (n_out,)) and its derivative with respect to the input,
        shape (n_out, n_in): what a gradient search of u(k) through the estimator needs."""
        a = np.asarray(x, dtype=float)
        last = len(self.weights) - 1
        slopes = []
        for i in range(last):
            a = self._activate(self.weights[i] @ a + self.biases[i])
            slopes.append(1.0 - a * a if self.activation == 'tanh' else a * (1.0 - a))
        jac = self.weights[last]
        for i in range(last - 1, -1, -1):
            jac = (jac * slopes[i]) @ self.weights[i]
        return self.weights[last] @ a + self.biases[last], jac

    def train(self, x, target) -> np.ndarray:
        """Back-propagate ``steps_per_sample`` times on one sample; return the error
        ``target - output`` before the update, shape (n_out,)."""
        x = np.asarray(x, dtype=float)
        target = np.asarray(target, dtype=float)
        ws, bs, lr = self.weights, self.biases, self.learning_rate
        last = len(ws) - 1
        tanh = self.activation == 'tanh'
        first_error = None
        # This is the per-step hot path of the regulator: few numpy calls, no temporaries
        # beyond the layer outputs (about 12 us per step for 2-30-30-1 here).
        for _ in range(self.steps_per_sample):
            outs = [x]
            a = x
            for i in range(last):
                a = self._activate(ws[i] @ a + bs[i])
                outs.append(a)
            error = target - (ws[last] @ a + bs[last])
            if first_error is None:
                first_error = error
            # lr folded into delta: each layer's gradient step is outer(lr * delta, input)
            delta = error * -lr
            for i in range(last, -1, -1):
                a = outs[i]
                if i > 0:
                    back = ws[i].T @ delta  # with the weights before this update
                    back *= (1.0 - a * a) if tanh else a * (1.0 - a)
                ws[i] -= np.multiply.outer(delta, a)
                bs[i] -= delta
                if i > 0:
                    delta = back
        return first_error

    def finite(self) -> bool:
        """False once any weight is NaN or infinite (a diverged estimator)."""
        return all(np.all(np.isfinite(w)) for w in self.weights) and all(
            np.all(np.isfinite(b)) for b in self.biases)
