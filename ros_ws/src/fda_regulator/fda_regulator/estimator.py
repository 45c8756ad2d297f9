"""On-line NN estimator of the failure dynamics: an MLP trained by static back-propagation in
non-batch mode (one gradient step per new sample, or a few), as in section 3.2.1."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.linalg import blas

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
    error_limit : float
        Bound of the error |target - output| back-propagated in one step (output units; the
        error reported is not clipped): a bounded step keeps the weights finite whatever a
        sample holds.
    """

    def __init__(self, *, layers: Sequence[int], learning_rate: float,
                 steps_per_sample: int = 1, seed: int = 0, activation: str = 'tanh',
                 error_limit: float = math.inf) -> None:
        if len(layers) < 2 or any(n < 1 for n in layers):
            raise ValueError(f'layers must be at least two positive sizes, got {list(layers)}')
        if activation not in ACTIVATIONS:
            raise ValueError(f'unknown activation {activation!r}; one of {ACTIVATIONS}')
        rng = np.random.default_rng(seed)
        self.layers = tuple(int(n) for n in layers)
        self.learning_rate = float(learning_rate)
        self.steps_per_sample = int(steps_per_sample)
        self.activation = activation
        if not error_limit > 0:
            raise ValueError(f'error_limit must be > 0, got {error_limit}')
        self.error_limit = float(error_limit)
        pairs = list(zip(self.layers, self.layers[1:]))
        # One flat buffer holds every layer's [W | b] (bias as the last column), so a step's
        # update of a layer is one outer product, and the finiteness check is one reduction.
        self._flat = np.zeros(sum(n_out * (n_in + 1) for n_in, n_out in pairs))
        self._augmented, offset = [], 0
        for n_in, n_out in pairs:
            block = self._flat[offset:offset + n_out * (n_in + 1)].reshape(n_out, n_in + 1)
            block[:, :n_in] = rng.uniform(-1.0, 1.0, (n_out, n_in)) / math.sqrt(n_in)
            self._augmented.append(block)
            offset += block.size
        # views into the flat buffer: writing through them changes the network
        self.weights = [block[:, :-1] for block in self._augmented]
        self.biases = [block[:, -1] for block in self._augmented]
        self._transposed = [w.T for w in self.weights]
        # Layer inputs with a constant 1 appended (the bias input), and their value parts
        self._inputs = [np.ones(n + 1) for n in self.layers[:-1]]
        self._values = [a[:-1] for a in self._inputs]
        self._sums = [np.zeros(n) for n in self.layers[1:-1]]
        self._output = np.zeros(self.layers[-1])
        self._backs = [np.zeros(n) for n in self.layers[1:-1]]
        self._slopes = [np.zeros(n) for n in self.layers[1:-1]]
        # [W | b]^T of each layer is Fortran-ordered, so BLAS dger updates it in place: one
        # call per layer and step instead of numpy's outer product and subtraction (2.4 us
        # against 0.9 us for 30 x 31 here).
        self._blocks_t = [block.T for block in self._augmented]
        self._dger = (blas.dger if all(updates_in_place(b) for b in self._blocks_t)
                      else None)   # None: numpy's outer product instead

    def _activate(self, z: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The hidden activation of ``z`` into ``out``."""
        if self.activation == 'tanh':
            return np.tanh(z, out=out)
        np.negative(z, out=out)
        np.exp(out, out=out)
        out += 1.0
        return np.reciprocal(out, out=out)

    def predict(self, x) -> np.ndarray:
        """Output for input ``x`` (shape (n_in,)); shape (n_out,)."""
        return self._forward(x).copy()

    def _forward(self, x) -> np.ndarray:
        """Forward pass through the layer buffers; the output buffer (overwritten next call)."""
        blocks, inputs, values = self._augmented, self._inputs, self._values
        values[0][:] = x
        last = len(blocks) - 1
        for i in range(last):
            self._activate(np.dot(blocks[i], inputs[i], out=self._sums[i]), values[i + 1])
        return np.dot(blocks[last], inputs[last], out=self._output)

    def input_jacobian(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Output for ``x`` (shape (n_out,)) and its derivative with respect to the input,
        shape (n_out, n_in): what a gradient search of u(k) through the estimator needs."""
        a = np.asarray(x, dtype=float)
        last = len(self.weights) - 1
        slopes = []
        for i in range(last):
            z = self.weights[i] @ a + self.biases[i]
            a = self._activate(z, z)
            slopes.append(1.0 - a * a if self.activation == 'tanh' else a * (1.0 - a))
        jac = self.weights[last]
        for i in range(last - 1, -1, -1):
            jac = (jac * slopes[i]) @ self.weights[i]
        return self.weights[last] @ a + self.biases[last], jac

    def train(self, x, target) -> np.ndarray:
        """Back-propagate ``steps_per_sample`` times on one sample; return the error
        ``target - output`` before the update, shape (n_out,)."""
        target = np.asarray(target, dtype=float)
        blocks, transposed = self._augmented, self._transposed
        inputs, values, backs, slopes = self._inputs, self._values, self._backs, self._slopes
        last = len(blocks) - 1
        tanh = self.activation == 'tanh'
        dot, multiply, subtract, outer = np.dot, np.multiply, np.subtract, np.multiply.outer
        blocks_t, dger = self._blocks_t, self._dger
        minus_lr = -self.learning_rate
        first_error = None
        # The per-step hot path of the case-1 regulator: numpy's per-call cost, not the
        # arithmetic, is what a 2-30-30-1 net pays, so the calls are few and write in place.
        limit = self.error_limit
        for _ in range(self.steps_per_sample):
            error = subtract(target, self._forward(x))
            if first_error is None:
                first_error = error
            if not all(abs(e) <= limit for e in error.tolist()):  # rare: plain floats first
                error = np.minimum(np.maximum(error, -limit), limit)
            # lr folded into delta: each layer's step is W -= outer(lr * delta, [input, 1])
            delta = multiply(error, minus_lr)
            for i in range(last, 0, -1):
                a, slope = values[i], slopes[i - 1]
                back = dot(transposed[i], delta, out=backs[i - 1])  # weights before the update
                if tanh:
                    subtract(1.0, multiply(a, a, out=slope), out=slope)
                else:
                    multiply(a, subtract(1.0, a, out=slope), out=slope)
                back *= slope
                if dger:
                    dger(-1.0, inputs[i], delta, a=blocks_t[i], overwrite_a=1)
                else:
                    blocks[i] -= outer(delta, inputs[i])
                delta = back
            if dger:
                dger(-1.0, inputs[0], delta, a=blocks_t[0], overwrite_a=1)
            else:
                blocks[0] -= outer(delta, inputs[0])
        return first_error

    def finite(self) -> bool:
        """False once any weight is NaN or infinite (a diverged estimator)."""
        # a NaN or inf anywhere makes the sum NaN or inf (finite weights near 1e308 would
        # overflow it too, and such a net has diverged as well)
        return math.isfinite(self._flat.sum())


def updates_in_place(block_t: np.ndarray) -> bool:
    """True when BLAS dger writes its rank-one update into ``block_t`` itself (it copies an
    array that is not Fortran-ordered, and the copy would leave the network untouched)."""
    probe = np.zeros(block_t.shape[0]), np.zeros(block_t.shape[1])
    out = blas.dger(0.0, *probe, a=block_t, overwrite_a=1)
    return np.shares_memory(out, block_t) and out.ctypes.data == block_t.ctypes.data
