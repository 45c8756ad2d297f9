"""NN nominal model and NN nominal controller of a bridged plant, from recorded records
(issue 19, points 3 and 4; ``scripts/identify.sh --model nn``).

The text's cases 3 and 4 identify the unknown plant off-line as an MLP, y(k+1) =
N(y(k), ..., y(k-n+1), u(k)) ((4.12)), and control it through a second MLP trained to invert
the first (§4.3.1): u(k) = C(y(k), ..., y*(k+1)). Here both come from a recording instead of
the text's equations:

- the model: inputs the output lags the ARX selection found (:mod:`fda_experiments.
  identify_bridge`) and u(k), ``hidden`` tanh neurons, fitted by
  :func:`fda_experiments.train_models.fit_mlp` (Levenberg-Marquardt, torch float64) on the
  first 70 % of each record, validated one step ahead and run free on the rest;
- the controller: the recorded (y(k), ..., y(k-n+1)), each with a u drawn over the model's
  input domain and the target y*(k+1) the model gives for it, and a second MLP fitted to
  (y(k), ..., y*(k+1)) -> u: the model's inverse where the plant went.

Both are written as the project's versioned model files (:mod:`fda_core.nn_models`), which
the regulator (``regulator.nominal: nn``, ``nominal_model``, ``nominal_controller``) and the
detector (N^y of (6.1)) load. No rclpy here.
"""
from __future__ import annotations

import numpy as np
from fda_core.nn_models import model_from_dict

from .arx import held
from .train_models import artifact, fit_mlp

HIDDEN = 10
OPTIMIZER = {'method': 'levenberg_marquardt', 'iterations': 300, 'weight_decay': 1e-8,
             'mu': 1e-3, 'mu_max': 1e10}


def lag_names(na: int) -> list:
    """``['y(k)', 'y(k-1)', ...]``, ``na`` of them."""
    return ['y(k)'] + [f'y(k-{i})' for i in range(1, na)]


def model_rows(records, na: int) -> tuple:
    """Inputs [y(k) ... y(k-na+1), u(k)] and targets y(k+1) of every record, rows with a
    non-finite entry left out. Shapes (n, na + 1), (n, 1)."""
    xs, ys = [], []
    for y, u in records:
        ks = np.arange(na - 1, len(y) - 1)
        x = np.column_stack([y[ks - i] for i in range(na)] + [u[ks]])
        t = y[ks + 1]
        ok = np.all(np.isfinite(x), axis=1) & np.isfinite(t)
        xs.append(x[ok])
        ys.append(t[ok, None])
    return np.vstack(xs), np.vstack(ys)


def _normalized(x, low, high):
    return 2.0 * (x - low) / (high - low) - 1.0


def _fit(name: str, kind: str, inputs: list, outputs: list, x, t, *, hidden: int, seed: int,
         record: dict) -> dict:
    """One MLP file's content, fitted to rows ``x`` -> ``t`` (physical units)."""
    x_min, x_max = x.min(axis=0), x.max(axis=0)
    t_min, t_max = t.min(axis=0), t.max(axis=0)
    weights, biases, info = fit_mlp(_normalized(x, x_min, x_max), _normalized(t, t_min, t_max),
                                    hidden, seed=seed, optimizer=OPTIMIZER)
    config = {'kind': kind, 'layers': [x.shape[1], hidden, t.shape[1]], 'inputs': inputs,
              'outputs': outputs}
    fit = {k: float(v) if isinstance(v, (float, np.floating)) else v for k, v in info.items()}
    training = {**record, 'optimizer': {**OPTIMIZER, **fit}, 'samples': int(len(x)),
                'seed': int(seed)}
    return artifact(name, config, weights, biases, x_min, x_max, t_min, t_max, training)


def fit_nn_model(fit_records, na: int, *, hidden: int = HIDDEN, seed: int = 0,
                 name: str = 'identified_nominal_model') -> dict:
    """The NN nominal model (4.12) of the fit parts ``fit_records`` ((y, u) pairs): its file
    content."""
    x, t = model_rows(fit_records, na)
    return _fit(name, 'nominal_model', lag_names(na) + ['u(k)'], ['y(k+1)'], x, t,
                hidden=hidden, seed=seed,
                record={'description': 'identified from recorded runs (identify.sh --model nn)'})


def free_run(model, y: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The NN ``model`` driven by the recorded inputs alone from the first ``na`` outputs."""
    na = model.n_inputs - 1
    u = held(u)
    out = np.array(y, dtype=float)
    for k in range(na - 1, len(y) - 1):
        out[k + 1] = model.predict(np.concatenate([out[k - na + 1:k + 1][::-1], [u[k]]]))[0]
    return out


def fit_nn_controller(model_data: dict, fit_records, *, hidden: int = HIDDEN, seed: int = 0,
                      name: str = 'identified_nominal_controller') -> dict:
    """The NN nominal controller (§4.3.1) inverting the model ``model_data``: its file content.

    Rows: the recorded (y(k) ... y(k-na+1)) with a u drawn uniformly (seeded) over the model's
    input domain, and the target the model gives for it, y*(k+1) = N(y(k) ..., u): the
    controller learns (y(k) ..., y*(k+1)) -> u, the exact inverse of the model over the
    states the plant visited and the inputs it took. (Perturbing the recorded y(k+1) instead
    asks mostly for targets no admissible u reaches: a sample's own motion is many times what
    the input moves it by.)
    """
    model = model_from_dict(model_data, source=model_data['name'])
    na = model.n_inputs - 1
    x, _ = model_rows(fit_records, na)
    rng = np.random.default_rng(seed)
    low, high = model.input_min[-1], model.input_max[-1]
    x[:, na] = rng.uniform(low, high, len(x))
    targets = model.predict_batch(x)
    rows = np.column_stack([x[:, :na], targets[:, 0]])
    return _fit(name, 'nominal_controller', lag_names(na) + ['y*(k+1)'], ['u(k)'], rows,
                x[:, na:], hidden=hidden, seed=seed + 1,
                record={'description': 'inverts the identified NN model (identify.sh --model '
                        'nn, section 4.3.1)', 'model': model_data['name'],
                        'kept': int(len(rows))})


class NnPredictor:
    """An NN nominal model with the face of :class:`fda_experiments.arx.ArxModel` that the
    identification's threshold, validation and plots use: ``na``, ``lag``, ``predict(y, u)``
    (one step ahead for k = lag-1 ... N-2, NaN where a regressor is missing) and
    ``free_run(y, u)``."""

    def __init__(self, data: dict) -> None:
        self.data = data
        self.model = model_from_dict(data, source=data['name'])
        self.na = self.model.n_inputs - 1
        self.lag = self.na

    def predict(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        ks = np.arange(self.na - 1, len(y) - 1)
        x = np.column_stack([y[ks - i] for i in range(self.na)] + [np.asarray(u)[ks]])
        out = np.full(len(ks), np.nan)
        ok = np.all(np.isfinite(x), axis=1)
        if ok.any():
            out[ok] = self.model.predict_batch(x[ok])[:, 0]
        return out

    def free_run(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        return free_run(self.model, y, u)
