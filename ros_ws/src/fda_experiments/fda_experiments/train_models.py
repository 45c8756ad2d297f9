"""Off-line training of the NN nominal models and NN nominal controllers (sections 4.3.1 and
4.4.3) and of the NN post-failure models and controllers (section 6.2.2), with torch, into the
JSON files :mod:`fda_core.nn_models` reads.

Usage::

    python -m fda_experiments.train_models [--out DIR] [--seed N] [--only NAME ...] [--check]

Every artifact is described in ``training.yaml`` (the data, the network, the optimizer,
the controller search and the closed-loop check; its comments give the choices made where the
text is silent). Controllers are trained after their model: their data are searched through the
trained NN model. A post-failure model is the residual of a failure on top of a trained NN
nominal model, and a post-failure controller is searched through the sum of the two (section
6.2.2). The files are byte-reproducible from the seed on a given machine and software stack:
data from numpy's PCG64, initial weights from a seeded torch generator, float64, one thread,
deterministic algorithms, floats written in their shortest round-trip repr.
``--check`` retrains into a temporary folder and compares with the files in ``--out``.
"""
from __future__ import annotations

import argparse
import copy
import hashlib
import math
import os
import re
import sys
import tempfile
import time
import zlib
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch
import yaml
from fda_core.errors import FdaError
from fda_core.expr import compile_expression
from fda_core.progress import Progress
from fda_plant.reference import filtered_reference

from fda_core.sliding import first_law_target
from fda_core.nn_models import (FORMAT, KINDS, MODELS_DIR, VERSION, NnModel, format_model_json,
                                load_model, model_from_dict)

SPEC_PATH = Path(__file__).resolve().parent / 'training.yaml'
SPEC_FORMAT, SPEC_VERSION = 'fda-nn-training', 1
METHODS = ('levenberg_marquardt', 'lbfgs')
SAMPLINGS = ('box', 'trajectory')
_SIGNAL = re.compile(r'^(y|u)([1-9][0-9]?)?\(k(?:-([0-9]+))?\)$')   # y(k), u2(k-1) ...
_TARGET = re.compile(r'^y([1-9][0-9]?)?\*\(k\+1\)$')                 # y*(k+1), y2*(k+1)
_ARTIFACT_KEYS = {'kind', 'description', 'layers', 'inputs', 'outputs', 'equations', 'model',
                  'sampling', 'box', 'samples', 'test_samples', 'regions', 'optimizer',
                  'search', 'closed_loop', 'failure_model'}


class TrainingSpecError(FdaError):
    """training.yaml (or an override) is malformed; names the file and the field."""

    def __init__(self, message: str, *, path: str = '<training spec>', field: str = '') -> None:
        where = f'{path}: {field}: ' if field else f'{path}: '
        super().__init__(where + message)


# --------------------------------------------------------------------------------------------
# Specification

def load_spec(path=SPEC_PATH) -> dict:
    """Read training.yaml: ``{'seed': int, 'artifacts': {name: resolved config}}``, each config
    being ``defaults`` deep-merged with the artifact's own entries."""
    where = str(path)
    try:
        with open(path, encoding='utf-8') as handle:
            raw = yaml.safe_load(handle)
    except (OSError, yaml.YAMLError) as err:
        raise TrainingSpecError(f'cannot read: {err}', path=where) from err
    if not isinstance(raw, dict) or raw.get('format') != SPEC_FORMAT:
        raise TrainingSpecError(f'expected format: {SPEC_FORMAT}', path=where, field='format')
    if raw.get('version') != SPEC_VERSION:
        raise TrainingSpecError(f'unsupported version {raw.get("version")!r}', path=where,
                                field='version')
    seed = raw.get('seed', 0)
    if type(seed) is not int or seed < 0:
        raise TrainingSpecError('expected a non-negative integer', path=where, field='seed')
    defaults = raw.get('defaults') or {}
    artifacts = raw.get('artifacts')
    if not isinstance(defaults, dict) or not isinstance(artifacts, dict) or not artifacts:
        raise TrainingSpecError('expected mappings defaults and artifacts', path=where,
                                field='artifacts')
    resolved = {}
    for name, entry in artifacts.items():
        if not isinstance(entry, dict):
            raise TrainingSpecError('expected a mapping', path=where, field=f'artifacts.{name}')
        unknown = sorted(set(entry) - _ARTIFACT_KEYS)
        if unknown:
            raise TrainingSpecError('unknown key', path=where,
                                    field=f'artifacts.{name}.{unknown[0]}')
        resolved[str(name)] = _merge(defaults, entry)
    _check_all(resolved, where)
    return {'seed': seed, 'artifacts': resolved, 'path': where}


def _check_all(configs: Mapping[str, dict], where: str) -> None:
    # Models first: a controller's checks read its model's inputs.
    for kind in KINDS:
        for name, config in configs.items():
            if config.get('kind') == kind or kind == KINDS[0] and config.get('kind') not in KINDS:
                _check_artifact(name, config, configs, where)


def _merge(base: Mapping, top: Mapping) -> dict:
    out = copy.deepcopy(dict(base))
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _check_artifact(name: str, c: dict, every: Mapping, where: str) -> None:
    def fail(fld: str, message: str) -> TrainingSpecError:
        return TrainingSpecError(message, path=where, field=f'artifacts.{name}.{fld}')

    if c.get('kind') not in KINDS:
        raise fail('kind', f'expected one of {", ".join(KINDS)}')
    layers = c.get('layers')
    if (not isinstance(layers, list) or len(layers) != 3
            or any(type(n) is not int or n < 1 for n in layers)):
        raise fail('layers', 'expected [n_in, n_hidden, n_out] (one hidden layer)')
    for fld, count in (('inputs', layers[0]), ('outputs', layers[-1])):
        names = c.get(fld)
        if not isinstance(names, list) or len(names) != count:
            raise fail(fld, f'expected {count} names')
    if c.get('sampling') not in SAMPLINGS:
        raise fail('sampling', f'expected one of {", ".join(SAMPLINGS)}')
    _box(c, layers[0], fail)
    for fld in ('samples', 'test_samples'):
        if type(c.get(fld)) is not int or c[fld] < 10:
            raise fail(fld, 'expected an integer of at least 10')
    if not isinstance(c.get('regions', []), list):
        raise fail('regions', 'expected a list of bounds')
    opt = c.get('optimizer', {})
    if opt.get('method') not in METHODS:
        raise fail('optimizer.method', f'expected one of {", ".join(METHODS)}')
    if 'failure_model' in c and c['kind'] != 'post_failure_controller':
        raise fail('failure_model', 'only a post_failure_controller names a failure_model')
    if c['kind'] in ('nominal_model', 'post_failure_model'):
        signals = [_signal(n) for n in c['inputs']]
        if None in signals:
            raise fail('inputs', 'model inputs are signals such as y(k), y(k-1), u1(k)')
        eqs = c.get('equations')
        if not isinstance(eqs, list) or len(eqs) != layers[-1]:
            raise fail('equations', f'expected {layers[-1]} equation(s), one per output')
        for i, text in enumerate(eqs):
            try:
                compile_expression(text)
            except FdaError as err:
                raise fail(f'equations[{i}]', str(err)) from None
    if c['kind'] == 'nominal_model':
        if c['sampling'] == 'trajectory' and any(s[2] > 0 for s in signals if s[0] == 'u'):
            raise fail('inputs', 'trajectory sampling takes u(k) only, no past inputs')
        return
    model = c.get('model')
    if model not in every or every[model]['kind'] != 'nominal_model':
        raise fail('model', f'{model!r} is not a nominal_model of this file')
    m = every[model]
    if c['kind'] == 'post_failure_model':
        # The residual is sampled over the nominal model's inputs; the network sees a subset.
        if not set(c['inputs']) <= set(m['inputs']):
            raise fail('inputs', f'expected some of the nominal model\'s inputs {m["inputs"]}')
        if layers[-1] != len(m['outputs']):
            raise fail('outputs', f'expected one output per output of {model}: '
                       f'{len(m["outputs"])}')
        return
    y_in = [n for n in m['inputs'] if _signal(n)[0] == 'y']
    u_in = [n for n in m['inputs'] if _signal(n)[0] == 'u']
    targets = [f'y{i + 1 if len(m["outputs"]) > 1 else ""}*(k+1)'
               for i in range(len(m['outputs']))]
    if c['inputs'] != y_in + targets:
        raise fail('inputs', f'expected the model\'s outputs history then the targets: '
                   f'{y_in + targets}')
    if c['outputs'] != u_in or len(u_in) != len(m['outputs']):
        raise fail('outputs', f'expected the model\'s inputs {u_in} (as many as its outputs)')
    refs = c.get('closed_loop', {}).get('references')
    if not isinstance(refs, list) or len(refs) != len(m['outputs']):
        raise fail('closed_loop.references', 'expected one reference per model output')
    if c['kind'] == 'post_failure_controller':
        pf = c.get('failure_model')
        if (pf not in every or every[pf]['kind'] != 'post_failure_model'
                or every[pf].get('model') != model):
            raise fail('failure_model', f'{pf!r} is not a post_failure_model of {model} in this '
                       'file')


def _dependencies(c: Mapping) -> list:
    """Names of the artifacts an artifact is trained through (none for a nominal model)."""
    if c['kind'] == 'nominal_model':
        return []
    return [c['model']] + ([c['failure_model']] if 'failure_model' in c else [])


def _signal(name: str):
    """'y2(k-1)' -> ('y', 1, 1): kind, 0-based channel, lag; None when not a signal."""
    match = _SIGNAL.match(name)
    if not match:
        return None
    return match.group(1), int(match.group(2) or 1) - 1, int(match.group(3) or 0)


def _box(c: Mapping, n_in: int, fail=None) -> np.ndarray:
    """The sampling box of an artifact, shape (n_in, 2)."""
    try:
        box = np.asarray(c.get('box'), dtype=float)
    except (TypeError, ValueError):
        box = np.empty(0)
    if box.shape == (2,):
        box = np.tile(box, (n_in, 1))
    if box.shape != (n_in, 2) or not np.all(np.isfinite(box)) or np.any(box[:, 0] >= box[:, 1]):
        if fail is None:
            raise ValueError('bad box')
        raise fail('box', 'expected [low, high] or one [low, high] per input, low < high')
    return box


# --------------------------------------------------------------------------------------------
# Plant equations

def _equations(texts: Sequence[str]) -> list:
    return [compile_expression(t) for t in texts]


def evaluate_equations(texts_or_exprs, names: Sequence[str], X) -> np.ndarray:
    """Nominal equations on rows of signal values.

    Parameters
    ----------
    texts_or_exprs : sequence of str or Expression
        One equation per output, e.g. '0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 20*u(k)'.
    names : sequence of str
        Signal of each column of X, e.g. ('y(k)', 'y(k-1)', 'u(k)').
    X : array_like, shape (n, len(names))

    Returns
    -------
    ndarray, shape (n, n_equations)
    """
    exprs = [compile_expression(e) if isinstance(e, str) else e for e in texts_or_exprs]
    index = {_signal(n): j for j, n in enumerate(names)}
    X = np.asarray(X, dtype=float)
    out = np.empty((len(X), len(exprs)))
    for i, row in enumerate(X.tolist()):
        def sample(kind: str, channel: int, lag: int, row=row) -> float:
            try:
                return row[index[(kind, channel, lag)]]
            except KeyError:
                raise TrainingSpecError(f'the equation uses {kind}{channel + 1}(k-{lag}), '
                                        f'which is not among the inputs {list(names)}') from None
        for j, expr in enumerate(exprs):
            out[i, j] = expr(0, sample)
    return out


# --------------------------------------------------------------------------------------------
# Fitting

def _normalize(x: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    return 2.0 * (x - low) / (high - low) - 1.0


def fit_mlp(xn: np.ndarray, yn: np.ndarray, hidden: int, *, seed: int,
            optimizer: Mapping[str, Any],
            on_epoch: Callable[[int], None] | None = None) -> tuple[list, list, dict]:
    """Fit a 1-hidden-layer tanh MLP to normalized data in float64 with torch.

    Parameters
    ----------
    xn : ndarray, shape (n, n_in)
    yn : ndarray, shape (n, n_out)
        Normalized inputs and targets (in [-1, 1]).
    hidden : int
        Hidden neurons.
    seed : int
        Seed of the torch generator drawing the initial weights (uniform in +-1/sqrt(fan_in)).
    optimizer : mapping
        method ('levenberg_marquardt' or 'lbfgs'), iterations, weight_decay, mu, mu_max.
    on_epoch : callable, optional
        Called with the iterations done so far as they advance (each one a pass over the whole
        batch: an epoch); for a progress display, it changes nothing of the fit.

    Returns
    -------
    weights, biases : list of ndarray
        [W1 (hidden, n_in), W2 (n_out, hidden)] and [b1 (hidden,), b2 (n_out,)], on normalized
        signals.
    info : dict
        iterations run, final objective (sum of squared normalized errors + weight term).
    """
    n, n_in = xn.shape
    n_out = yn.shape[1]
    gen = torch.Generator().manual_seed(int(seed))
    f64 = torch.float64

    def uniform(shape, bound):
        return (torch.rand(shape, generator=gen, dtype=f64) * 2.0 - 1.0) * bound

    # theta = [A, V]: A = [W1 | b1] of shape (hidden, n_in + 1), V = [W2 | b2] of shape
    # (n_out, hidden + 1), both flattened row by row.
    theta = torch.cat([uniform((hidden * (n_in + 1),), 1.0 / math.sqrt(n_in)),
                       uniform((n_out * (hidden + 1),), 1.0 / math.sqrt(hidden))])
    x1 = torch.from_numpy(np.hstack([xn, np.ones((n, 1))]))
    y = torch.from_numpy(np.ascontiguousarray(yn, dtype=float))
    net = _Net(x1, y, hidden)
    wd = float(optimizer.get('weight_decay', 0.0))
    iterations = int(optimizer['iterations'])
    if optimizer['method'] == 'lbfgs':
        theta, info = _lbfgs(theta, net, wd, iterations, on_epoch)
    else:
        theta, info = _levenberg_marquardt(theta, net, wd, iterations,
                                           float(optimizer.get('mu', 1e-3)),
                                           float(optimizer.get('mu_max', 1e10)), on_epoch)
    a, v = (t.numpy().copy() for t in net.parts(theta))
    return [a[:, :-1], v[:, :-1]], [a[:, -1], v[:, -1]], info


class _Net:
    """Residuals and Gauss-Newton normal equations of a 1-hidden-layer tanh MLP on a fixed
    batch (torch float64). x1: inputs with a column of ones, shape (n, n_in + 1); y: targets,
    shape (n, n_out)."""

    def __init__(self, x1: torch.Tensor, y: torch.Tensor, hidden: int) -> None:
        self.x1, self.y, self.hidden = x1, y, hidden
        self.n, self.n_out = y.shape
        self.n_a = hidden * x1.shape[1]
        self.ones = torch.ones((self.n, 1), dtype=torch.float64)

    def parts(self, theta):
        return (theta[:self.n_a].reshape(self.hidden, -1),
                theta[self.n_a:].reshape(self.n_out, self.hidden + 1))

    def _hidden(self, theta):
        a, v = self.parts(theta)
        h = torch.tanh(self.x1 @ a.T)
        return a, v, h, torch.cat([h, self.ones], dim=1)

    def residual(self, theta):
        """Network output minus target, shape (n, n_out)."""
        _, v, _, h1 = self._hidden(theta)
        return h1 @ v.T - self.y

    def normal_equations(self, theta, r):
        """J^T J and J^T r of the residuals r(theta), from the layer structure instead of the
        (n n_out) x p Jacobian: with s = 1 - h^2 and M_i = s_i (x) x1_i (row-wise Kronecker),
        the hidden block is (W2^T W2)_jj' (M^T M)_(jm)(j'm'), the cross block
        W2_oj (M^T h1)_(jm)j', the output block block-diagonal h1^T h1."""
        _, v, h, h1 = self._hidden(theta)
        hidden, m = self.hidden, self.x1.shape[1]
        w2 = v[:, :hidden]
        s = 1.0 - h * h
        big = (s[:, :, None] * self.x1[:, None, :]).reshape(self.n, self.n_a)
        hh = ((big.T @ big).reshape(hidden, m, hidden, m)
              * (w2.T @ w2)[:, None, :, None]).reshape(self.n_a, self.n_a)
        ho = ((big.T @ h1).reshape(1, hidden, m, hidden + 1)
              * w2[:, :, None, None]).permute(1, 2, 0, 3).reshape(self.n_a, -1)
        oo = torch.block_diag(*([h1.T @ h1] * self.n_out))
        normal = torch.cat([torch.cat([hh, ho], dim=1), torch.cat([ho.T, oo], dim=1)], dim=0)
        grad = torch.cat([(((r @ w2) * s).T @ self.x1).reshape(-1), (r.T @ h1).reshape(-1)])
        return normal, grad


def _levenberg_marquardt(theta, net, wd, iterations, mu, mu_max, on_epoch=None):
    """Minimize |r(theta)|^2 + wd |theta|^2 by Levenberg-Marquardt: the damping mu is
    multiplied by 10 on a rejected step and divided by 10 on an accepted one; stops after
    ``iterations`` accepted steps or when mu exceeds mu_max. ``on_epoch(done)`` after each
    accepted step."""
    r = net.residual(theta)
    cost = (r * r).sum() + wd * (theta @ theta)
    done = 0
    for done in range(1, iterations + 1):
        normal, grad = net.normal_equations(theta, r)
        grad = grad + wd * theta
        normal.diagonal().add_(wd)
        accepted = False
        while mu <= mu_max:
            damped = normal.clone()
            damped.diagonal().add_(mu)
            chol, info = torch.linalg.cholesky_ex(damped)
            if int(info) == 0:
                step = torch.cholesky_solve(-grad[:, None], chol)[:, 0]
            else:
                step = torch.linalg.solve(damped, -grad)
            trial = theta + step
            r_trial = net.residual(trial)
            cost_trial = (r_trial * r_trial).sum() + wd * (trial @ trial)
            if cost_trial < cost:
                theta, r, cost = trial, r_trial, cost_trial
                mu = max(mu / 10.0, 1e-20)
                accepted = True
                break
            mu *= 10.0
        if not accepted:
            break
        if on_epoch is not None:
            on_epoch(done)
    return theta, {'iterations_run': done, 'objective': float(cost), 'final_mu': mu}


def _lbfgs(theta, net, wd, iterations, on_epoch=None):
    """Minimize the mean of the squared residuals plus the weight term by torch's L-BFGS
    (strong Wolfe line search); ``on_epoch(done)`` at each evaluation, with the iterations
    done so far."""
    theta = theta.clone().requires_grad_(True)
    opt = torch.optim.LBFGS([theta], lr=1.0, max_iter=iterations, max_eval=2 * iterations,
                            history_size=50, tolerance_grad=0.0, tolerance_change=0.0,
                            line_search_fn='strong_wolfe')
    count = net.n * net.n_out

    def closure():
        opt.zero_grad()
        r = net.residual(theta)
        loss = ((r * r).sum() + wd * (theta @ theta)) / count
        loss.backward()
        if on_epoch is not None:
            on_epoch(int(opt.state[theta].get('n_iter', 0)))
        return loss

    opt.step(closure)
    with torch.no_grad():
        r = net.residual(theta)
        cost = float((r * r).sum() + wd * (theta @ theta))
    done = int(opt.state[theta].get('n_iter', 0))
    return theta.detach(), {'iterations_run': done, 'objective': cost}


# --------------------------------------------------------------------------------------------
# Data

def _uniform(rng: np.random.Generator, box: np.ndarray, n: int) -> np.ndarray:
    return box[:, 0] + (box[:, 1] - box[:, 0]) * rng.random((n, len(box)))


def _region_box(box: np.ndarray, bound: float) -> np.ndarray:
    return np.stack([np.maximum(box[:, 0], -bound), np.minimum(box[:, 1], bound)], axis=1)


def _trajectory(rng, config, n):
    """Inputs and next outputs along one run of the nominal equations from rest, u(k) uniform in
    the box of the u inputs."""
    names = config['inputs']
    signals = [_signal(s) for s in names]
    exprs = _equations(config['equations'])
    box = _box(config, len(names))
    u_cols = [j for j, s in enumerate(signals) if s[0] == 'u']
    lags = max(s[2] for s in signals) + 1
    n_y = len(exprs)
    y_hist = np.zeros((lags + 1, n_y))
    X = np.empty((n, len(names)))
    Y = np.empty((n, n_y))
    for k in range(n):
        u = _uniform(rng, box[u_cols], 1)[0]
        u_now = {signals[j][1]: u[i] for i, j in enumerate(u_cols)}

        def sample(kind, channel, lag):
            return u_now[channel] if kind == 'u' else y_hist[lag, channel]
        X[k] = [sample(*s) for s in signals]
        nxt = [e(k, sample) for e in exprs]
        y_hist[1:] = y_hist[:-1]
        y_hist[0] = nxt
        Y[k] = nxt
        if not np.all(np.isfinite(nxt)):
            raise TrainingSpecError(f'the trajectory diverged at k={k}', field='sampling')
    return X, Y


# --------------------------------------------------------------------------------------------
# Controller data: inversion of the NN model

def search_inputs(model: NnModel, y_part: np.ndarray, targets: np.ndarray, *,
                  margin: float = 1.0, iterations: int = 50, tolerance: float = 1e-10,
                  failure: NnModel | None = None) -> tuple[np.ndarray, np.ndarray]:
    """u such that the NN model's output is the target, by Newton's method through the model's
    input Jacobian (damped by step halving), for a batch.

    Parameters
    ----------
    model : NnModel
        A nominal model; its inputs named u... are searched, the others are given.
    y_part : ndarray, shape (n, n_y)
        The non-u inputs (y(k), y(k-1) ...) in the model's order.
    targets : ndarray, shape (n, n_out)
        Wanted model outputs y*(k+1).
    margin : float
        u is kept in the model's u domain [input_min, input_max] scaled by margin about its
        centre.
    failure : NnModel, optional
        A post-failure model of ``model`` (its inputs some of the model's): the search then
        goes through the plant with failure NN(y, u) + NN_f(its inputs), within both domains.

    Returns
    -------
    u : ndarray, shape (n, n_u)
    ok : ndarray of bool, shape (n,)
        Whether |target - NN(y, u)| <= tolerance (else no u in the domain reaches the target).
    """
    kinds = [_signal(n)[0] for n in model.inputs]
    u_cols = [j for j, k in enumerate(kinds) if k == 'u']
    y_cols = [j for j, k in enumerate(kinds) if k == 'y']
    predict, jacobian, dom_min, dom_max = _through(model, failure)
    centre = (dom_min[u_cols] + dom_max[u_cols]) / 2.0
    half = (dom_max[u_cols] - dom_min[u_cols]) / 2.0 * margin
    low, high = centre - half, centre + half
    n = len(targets)
    X = np.empty((n, model.n_inputs))
    X[:, y_cols] = y_part
    X[:, u_cols] = centre
    eye = np.eye(len(u_cols)) * 1e-12
    # A row no step halving improves stays where it is, and the same u gives the same step: it
    # is left out of the later iterations (typically an unreachable target, u on its bound).
    stuck = np.zeros(n, dtype=bool)
    for _ in range(iterations):
        out, jac = jacobian(X)
        res = targets - out
        norm = np.sqrt(np.sum(res * res, axis=1))
        active = (norm > tolerance) & ~stuck
        if not np.any(active):
            break
        ju = jac[:, :, u_cols]
        # Gauss-Newton on |res|^2 (Newton for a square, regular ju).
        jt = np.swapaxes(ju, 1, 2)
        step = np.linalg.solve(jt @ ju + eye, (jt @ res[:, :, None]))[:, :, 0]
        scale = np.ones(n)
        for _ in range(40):
            trial = X.copy()
            trial[:, u_cols] = np.clip(X[:, u_cols] + scale[:, None] * step, low, high)
            res_t = targets - predict(trial)
            better = np.sqrt(np.sum(res_t * res_t, axis=1)) < norm
            if np.all(better | ~active):
                break
            scale = np.where(better | ~active, scale, scale / 2.0)
        move = active & better
        X[move] = trial[move]
        stuck |= active & ~better
    res = targets - predict(X)
    ok = np.sqrt(np.sum(res * res, axis=1)) <= tolerance
    return X[:, u_cols], ok


def _through(model: NnModel, failure: NnModel | None):
    """Output, input Jacobian (batch functions) and input domain of ``model``, or of the plant
    with failure ``model + failure`` (the failure model reading its inputs among the model's)."""
    if failure is None:
        return model.predict_batch, model.input_jacobian_batch, model.input_min, model.input_max
    cols = [model.inputs.index(n) for n in failure.inputs]

    def predict(X):
        return model.predict_batch(X) + failure.predict_batch(X[:, cols])

    def jacobian(X):
        out, jac = model.input_jacobian_batch(X)
        out_f, jac_f = failure.input_jacobian_batch(X[:, cols])
        jac = jac.copy()
        jac[:, :, cols] += jac_f
        return out + out_f, jac

    dom_min, dom_max = model.input_min.copy(), model.input_max.copy()
    dom_min[cols] = np.maximum(dom_min[cols], failure.input_min)
    dom_max[cols] = np.minimum(dom_max[cols], failure.input_max)
    return predict, jacobian, dom_min, dom_max


# --------------------------------------------------------------------------------------------
# Closed-loop check

def closed_loop(controller: NnModel, equations: Sequence[str], config: Mapping[str, Any]) -> dict:
    """The nominal equations driven by the NN controller tracking the reference model.

    target_c(k) = Desire(k) = (y_d(k+1) - y_d(k) + y(k) + a dt y_d(k+1)) / (1 + a dt) for each
    output c, from rest (y = u = y_d = 0 before k = 1).

    Returns
    -------
    dict
        Per output: rms_error, max_abs_error, max_window_mse (largest mean of e^2 over
        ``window`` consecutive samples, e(k) = y(k) - y_d(k), k = 1 ... steps), plus the largest
        |u| and |y| and the steps where a controller input left its training domain.
    """
    steps, a, dt = int(config['steps']), float(config['a']), float(config['dt'])
    window = int(config['window'])
    exprs = _equations(equations)
    refs = np.array([filtered_reference(compile_expression(ref['r'], allow_signals=False),
                                        [float(v) for v in ref['a']], steps)
                     for ref in config['references']])          # (n_y, steps + 2): y_d(0..)
    sig_in = [_signal(n) for n in controller.inputs]
    sig_out = [_signal(n) for n in controller.outputs]
    lags = max([s[2] for s in sig_in if s] + [m.max_lag['y'] for m in exprs]) + 1
    u_lags = max([0] + [m.max_lag['u'] for m in exprs]) + 1
    n_y = len(exprs)
    y_hist = np.zeros((lags + 1, n_y))
    u_hist = np.zeros((u_lags, len(sig_out)))
    ys = np.zeros((steps + 1, n_y))
    max_u = 0.0
    outside = 0
    for k in range(steps):
        desire = [first_law_target(y_desired_next=refs[c, k + 1], y_desired=refs[c, k],
                                   y=y_hist[0, c], a=a, dt=dt) for c in range(n_y)]
        x = np.array([y_hist[s[2], s[1]] if s else 0.0 for s in sig_in])
        x[[i for i, s in enumerate(sig_in) if not s]] = desire
        outside += int(np.any(x < controller.input_min) or np.any(x > controller.input_max))
        u = controller.predict(x)
        max_u = max(max_u, float(np.max(np.abs(u))))
        u_hist[1:] = u_hist[:-1]
        u_hist[0, [s[1] for s in sig_out]] = u

        def sample(kind, channel, lag):
            return u_hist[lag, channel] if kind == 'u' else y_hist[lag, channel]
        nxt = [e(k, sample) for e in exprs]
        y_hist[1:] = y_hist[:-1]
        y_hist[0] = nxt
        ys[k + 1] = nxt
    err = ys[1:] - refs[:, 1:steps + 1].T                           # (steps, n_y)
    sq = err * err
    kernel = np.ones(window) / window
    wmse = [float(np.max(np.convolve(sq[:, c], kernel, mode='valid'))) for c in range(n_y)]
    return {'steps': steps, 'a': a, 'dt': dt, 'window': window,
            'references': [dict(ref) for ref in config['references']],
            'rms_error': _sig(np.sqrt(np.mean(sq, axis=0))),
            'max_abs_error': _sig(np.max(np.abs(err), axis=0)),
            'max_window_mse': _sig(wmse),
            'max_abs_y': _sig(np.max(np.abs(ys), axis=0)),
            'max_abs_u': _sig(max_u),
            'steps_outside_domain': outside}


# --------------------------------------------------------------------------------------------
# Artifacts

def _sig(values, digits: int = 4):
    """Round figures to ``digits`` significant digits for the record (plain floats)."""
    if np.ndim(values) == 0:
        v = float(values)
        return float(f'{v:.{digits}g}') if math.isfinite(v) else v
    return [_sig(v, digits) for v in np.asarray(values, dtype=float).tolist()]


def _errors(pred: np.ndarray, true: np.ndarray) -> tuple[list, list]:
    e = pred - true
    return _sig(np.sqrt(np.mean(e * e, axis=0))), _sig(np.max(np.abs(e), axis=0))


def _rngs(seed: int, name: str, count: int) -> list:
    children = np.random.SeedSequence([seed, zlib.crc32(name.encode())]).spawn(count)
    return [np.random.Generator(np.random.PCG64(c)) for c in children]


def artifact(name, c, weights, biases, x_min, x_max, y_min, y_max, training) -> dict:
    """The content of a model file (:mod:`fda_core.nn_models`): ``c`` gives its kind, layers,
    inputs and outputs; the weights act on signals normalized by the min/max vectors."""
    return {'format': FORMAT, 'version': VERSION, 'name': name, 'kind': c['kind'],
            'layers': list(c['layers']), 'activation': 'tanh', 'inputs': list(c['inputs']),
            'outputs': list(c['outputs']), 'input_min': [float(v) for v in x_min],
            'input_max': [float(v) for v in x_max], 'output_min': [float(v) for v in y_min],
            'output_max': [float(v) for v in y_max],
            'weights': [w.tolist() for w in weights], 'biases': [b.tolist() for b in biases],
            'training': training}


def _common_record(c, seed, box, info) -> dict:
    opt = dict(c['optimizer'])
    opt.update(info)
    opt['objective'] = _sig(opt['objective'])
    if 'final_mu' in opt:
        opt['final_mu'] = _sig(opt['final_mu'])
    return {'description': c.get('description', ''), 'seed': seed,
            'samples': c['samples'], 'test_samples': c['test_samples'],
            'sampling': c['sampling'], 'box': box.tolist(), 'optimizer': opt,
            'torch': torch.__version__, 'numpy': np.__version__}


def train_model(name: str, c: Mapping[str, Any], seed: int,
                on_epoch: Callable[[int], None] | None = None) -> dict:
    """Train one nominal model; returns the content of its file (``on_epoch``: see
    :func:`fit_mlp`)."""
    rng_train, rng_test, *rng_regions = _rngs(seed, name, 2 + len(c['regions']) + 1)
    torch_seed = int(rng_regions.pop().integers(2 ** 62))
    box = _box(c, len(c['inputs']))
    if c['sampling'] == 'box':
        X = _uniform(rng_train, box, c['samples'])
        Y = evaluate_equations(c['equations'], c['inputs'], X)
        x_min, x_max = box[:, 0], box[:, 1]
    else:
        X, Y = _trajectory(rng_train, c, c['samples'])
        x_min, x_max = X.min(axis=0), X.max(axis=0)
    y_min, y_max = Y.min(axis=0), Y.max(axis=0)
    weights, biases, info = fit_mlp(_normalize(X, x_min, x_max), _normalize(Y, y_min, y_max),
                                    c['layers'][1], seed=torch_seed, optimizer=c['optimizer'],
                                    on_epoch=on_epoch)
    record = _common_record(c, seed, box, info)
    record['equations'] = list(c['equations'])
    data = artifact(name, c, weights, biases, x_min, x_max, y_min, y_max, record)
    model = model_from_dict(data, source=name)
    record['train_rmse'], record['train_max_abs'] = _errors(model.predict_batch(X), Y)
    X_test = _uniform(rng_test, box, c['test_samples'])
    Y_test = evaluate_equations(c['equations'], c['inputs'], X_test)
    record['test_rmse'], record['test_max_abs'] = _errors(model.predict_batch(X_test), Y_test)
    record['regions'] = []
    for bound, rng in zip(c['regions'], rng_regions):
        Xr = _uniform(rng, _region_box(box, float(bound)), c['test_samples'])
        rmse, worst = _errors(model.predict_batch(Xr), evaluate_equations(
            c['equations'], c['inputs'], Xr))
        record['regions'].append({'bound': float(bound), 'rmse': rmse, 'max_abs': worst})
    return data


def train_post_failure_model(name: str, c: Mapping[str, Any], seed: int, model: NnModel,
                             model_config: Mapping[str, Any], model_sha256: str,
                             on_epoch: Callable[[int], None] | None = None) -> dict:
    """Train one post-failure model, the residual of a failure on top of the trained NN nominal
    ``model`` (section 6.2.2); returns the content of its file (``on_epoch``: see
    :func:`fit_mlp`).

    The operating point [y(k), y(k-1), u(k)] (the nominal model's inputs) is drawn uniformly,
    the post-failure model's own inputs in its box, the others in the nominal model's domain.
    The target is the plant under failure minus the NN nominal model, nominal(x) + f(x) -
    NN(x) (step 3 of the text: "the differences between the system outputs and the outputs
    from the NN nominal model"), so the NN nominal model's error enters the target; the
    figures are given against both the target and the failure equations f alone.
    """
    rng_train, rng_test, *rng_regions = _rngs(seed, name, 2 + len(c['regions']) + 1)
    torch_seed = int(rng_regions.pop().integers(2 ** 62))
    box = _box(c, len(c['inputs']))
    m_inputs = list(model_config['inputs'])
    cols = [m_inputs.index(n) for n in c['inputs']]
    full_box = np.column_stack([model.input_min, model.input_max])
    full_box[cols] = box

    def dataset(rng, sample_box, n):
        X = _uniform(rng, sample_box, n)
        nominal_error = evaluate_equations(model_config['equations'], m_inputs, X) - \
            model.predict_batch(X)
        failure = evaluate_equations(c['equations'], c['inputs'], X[:, cols])
        return X[:, cols], failure, failure + nominal_error, nominal_error

    Xf, _, target, _ = dataset(rng_train, full_box, c['samples'])
    x_min, x_max = box[:, 0], box[:, 1]
    y_min, y_max = target.min(axis=0), target.max(axis=0)
    weights, biases, info = fit_mlp(_normalize(Xf, x_min, x_max),
                                    _normalize(target, y_min, y_max), c['layers'][1],
                                    seed=torch_seed, optimizer=c['optimizer'], on_epoch=on_epoch)
    record = _common_record(c, seed, box, info)
    record['sampling'] = 'box'      # post-failure models always sample the box
    record['sampled_inputs'] = m_inputs
    record['sampled_box'] = full_box.tolist()
    record['model'] = model.name
    record['model_sha256'] = model_sha256
    record['equations'] = list(c['equations'])
    record['nominal_equations'] = list(model_config['equations'])
    data = artifact(name, c, weights, biases, x_min, x_max, y_min, y_max, record)
    net = model_from_dict(data, source=name)
    # train_*: against the target fitted; test_*: against the failure equations; test_target_*:
    # against the target; test_nominal_error_*: the NN nominal model's own error in the target.
    record['train_rmse'], record['train_max_abs'] = _errors(net.predict_batch(Xf), target)
    X_test, f_test, t_test, e_test = dataset(rng_test, full_box, c['test_samples'])
    pred = net.predict_batch(X_test)
    record['test_rmse'], record['test_max_abs'] = _errors(pred, f_test)
    record['test_target_rmse'], record['test_target_max_abs'] = _errors(pred, t_test)
    record['test_nominal_error_rmse'], record['test_nominal_error_max_abs'] = _errors(
        e_test, np.zeros_like(e_test))
    record['regions'] = []
    for bound, rng in zip(c['regions'], rng_regions):
        Xr, fr, tr, _ = dataset(rng, _region_box(full_box, float(bound)), c['test_samples'])
        pred = net.predict_batch(Xr)
        rmse, worst = _errors(pred, fr)
        t_rmse, t_max = _errors(pred, tr)
        record['regions'].append({'bound': float(bound), 'rmse': rmse, 'max_abs': worst,
                                  'target_rmse': t_rmse, 'target_max_abs': t_max})
    return data


def train_controller(name: str, c: Mapping[str, Any], seed: int, model: NnModel,
                     model_config: Mapping[str, Any], model_sha256: str,
                     failure: tuple | None = None,
                     on_epoch: Callable[[int], None] | None = None) -> dict:
    """Train one nominal controller through the trained NN ``model``, or one post-failure
    controller through the NN plant with failure (``model`` plus the NN post-failure model);
    returns the content of its file.

    ``failure`` is (post-failure NnModel, its configuration, the sha256 of its file) for a
    post_failure_controller. Errors through the plant are over the reachable samples (those
    the search solved). ``on_epoch``: see :func:`fit_mlp`.
    """
    rng_train, rng_test, *rng_regions = _rngs(seed, name, 2 + len(c['regions']) + 1)
    torch_seed = int(rng_regions.pop().integers(2 ** 62))
    box = _box(c, len(c['inputs']))
    search = c['search']
    f_net, f_config, f_sha256 = failure if failure is not None else (None, None, None)
    if f_net is not None and f_net.training.get('model_sha256') != model_sha256:
        raise TrainingSpecError(f'{f_net.name} was trained on another {model.name} file; '
                                'retrain it', field=f'artifacts.{name}.failure_model')
    plant = ControllerPlant(model, model_config, len(c['inputs']) - model.n_outputs, search,
                            f_net, f_config)
    Xc, U, ok = plant.samples(rng_train, box, c['samples'])
    x_min, x_max = box[:, 0], box[:, 1]
    u_min, u_max = U[ok].min(axis=0), U[ok].max(axis=0)
    weights, biases, info = fit_mlp(_normalize(Xc[ok], x_min, x_max),
                                    _normalize(U[ok], u_min, u_max), c['layers'][1],
                                    seed=torch_seed, optimizer=c['optimizer'], on_epoch=on_epoch)
    record = _common_record(c, seed, box, info)
    record['sampling'] = 'box'      # controllers always sample their input box
    record['model'] = model.name
    record['model_sha256'] = model_sha256
    record['equations'] = list(model_config['equations'])
    if f_net is not None:
        record['failure_model'] = f_net.name
        record['failure_model_sha256'] = f_sha256
        record['failure_equations'] = list(f_config['equations'])
    record['search'] = dict(search)
    record['search'].update({'dropped': int(np.sum(~ok)), 'kept': int(np.sum(ok))})
    data = artifact(name, c, weights, biases, x_min, x_max, u_min, u_max, record)
    ctl = model_from_dict(data, source=name)
    record.update(_controller_errors(ctl, plant, c, box, (Xc, U, ok), rng_test, rng_regions))
    record['closed_loop'] = plant.closed_loop_figures(ctl, c['closed_loop'])
    return data


class ControllerPlant:
    """The plant an NN controller is trained through and checked on.

    The search (:func:`search_inputs`) inverts the NN ``model`` (plus the NN post-failure
    ``failure`` model for a post-failure controller); the errors are taken both through the
    equations of the true plant (the nominal equations, plus the failure equations) and through
    the NN plant. A controller's input rows are [y part (n_y columns), targets y*(k+1)].
    """

    def __init__(self, model: NnModel, model_config: Mapping[str, Any], n_y: int,
                 search: Mapping[str, Any], failure: NnModel | None = None,
                 failure_config: Mapping[str, Any] | None = None) -> None:
        self.model, self.model_config, self.n_y, self.search = model, model_config, n_y, search
        self.failure, self.failure_config = failure, failure_config
        self.m_inputs = model_config['inputs']
        self.y_cols = [j for j, n in enumerate(self.m_inputs) if _signal(n)[0] == 'y']
        self.u_cols = [j for j, n in enumerate(self.m_inputs) if _signal(n)[0] == 'u']
        self.nn_plant = _through(model, failure)[0]

    def samples(self, rng: np.random.Generator, region_box: np.ndarray, n: int):
        """``n`` controller inputs drawn uniformly in ``region_box`` (n_in, 2), the control
        inputs the search found for them (n, n_u) and whether it solved each (n,)."""
        search = self.search
        Xc = _uniform(rng, region_box, n)
        U, ok = search_inputs(self.model, Xc[:, :self.n_y], Xc[:, self.n_y:],
                              margin=float(search['margin']),
                              iterations=int(search['iterations']),
                              tolerance=float(search['tolerance']), failure=self.failure)
        return Xc, U, ok

    def errors(self, controller: NnModel, Xs: np.ndarray, Us: np.ndarray,
               oks: np.ndarray) -> tuple:
        """Over the solved samples ``oks``: rmse and max |error| of the controller's u against
        the searched ``Us``, of the true plant's output under that u against the targets, and
        of the NN plant's output against the targets (six per-output lists)."""
        n_y = self.n_y
        u_nn = controller.predict_batch(Xs)
        Xm = np.empty((len(Xs), len(self.m_inputs)))
        Xm[:, self.y_cols] = Xs[:, :n_y]
        Xm[:, self.u_cols] = u_nn
        plant = evaluate_equations(self.model_config['equations'], self.m_inputs, Xm)
        if self.failure is not None:
            plant = plant + evaluate_equations(self.failure_config['equations'], self.m_inputs,
                                               Xm)
        u_rmse, u_max = _errors(u_nn[oks], Us[oks])
        t_rmse, t_max = _errors(plant[oks], Xs[oks, n_y:])
        m_rmse, m_max = _errors(self.nn_plant(Xm)[oks], Xs[oks, n_y:])
        return u_rmse, u_max, t_rmse, t_max, m_rmse, m_max

    def closed_loop_figures(self, controller: NnModel, config: Mapping[str, Any]) -> dict:
        """:func:`closed_loop` of ``controller`` on the true plant's equations."""
        if self.failure is None:
            return closed_loop(controller, self.model_config['equations'], config)
        # The true plant under failure: the nominal equations plus the failure equations.
        plant = [f'({a}) + ({b})' for a, b in zip(self.model_config['equations'],
                                                  self.failure_config['equations'])]
        figures = closed_loop(controller, plant, config)
        figures['plant'] = plant
        return figures


def _controller_errors(ctl: NnModel, plant: ControllerPlant, c: Mapping[str, Any],
                       box: np.ndarray, train: tuple, rng_test: np.random.Generator,
                       rng_regions: Sequence[np.random.Generator]) -> dict:
    """The error figures of a controller's record: on its training samples ``train`` (Xc, U,
    ok), on fresh test samples of its box and on those of each of its regions."""
    figures = {}
    figures['train_rmse'], figures['train_max_abs'] = plant.errors(ctl, *train)[:2]
    X_test, U_test, ok_test = plant.samples(rng_test, box, c['test_samples'])
    (figures['test_rmse'], figures['test_max_abs'], figures['test_target_rmse'],
     figures['test_target_max_abs'], figures['test_model_target_rmse'],
     figures['test_model_target_max_abs']) = plant.errors(ctl, X_test, U_test, ok_test)
    figures['test_dropped'] = int(np.sum(~ok_test))
    figures['regions'] = []
    for bound, rng in zip(c['regions'], rng_regions):
        Xr, Ur, okr = plant.samples(rng, _region_box(box, float(bound)), c['test_samples'])
        u_rmse, u_max, t_rmse, t_max, _, _ = plant.errors(ctl, Xr, Ur, okr)
        figures['regions'].append({'bound': float(bound), 'rmse': u_rmse, 'max_abs': u_max,
                                   'target_rmse': t_rmse, 'target_max_abs': t_max})
    return figures


def _set_torch_state(threads: int):
    saved = (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled())
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True)
    return saved


def train_artifacts(out_dir=MODELS_DIR, *, spec_path=SPEC_PATH, seed: int | None = None,
                    only: Sequence[str] | None = None, overrides: Mapping | None = None,
                    model_dirs: Sequence = (), threads: int = 1,
                    log: Callable[[str], None] = print) -> dict:
    """Train the artifacts of training.yaml and write ``<out_dir>/<name>.json``.

    Parameters
    ----------
    out_dir : path
        Folder written (created if needed).
    spec_path : path
        The training specification.
    seed : int, optional
        Replaces the file's seed.
    only : sequence of str, optional
        Names to train (default all). A controller whose model is not selected takes the model
        file from ``out_dir`` or ``model_dirs``; when there is none the model is trained too.
    overrides : mapping, optional
        Deep-merged into every artifact's configuration, e.g. ``{'samples': 200,
        'optimizer': {'iterations': 20}}`` for a quick run.
    threads : int
        torch threads (1 keeps the files byte-reproducible).
    log : callable
        Receives one line of progress per call (each artifact's epochs are shown on stderr by
        :class:`fda_core.progress.Progress`).

    Returns
    -------
    dict
        name -> {'path': Path, 'data': file content, 'seconds': training time}.
    """
    spec = load_spec(spec_path)
    configs = spec['artifacts']
    if overrides:
        configs = {n: _merge(cfg, overrides) for n, cfg in configs.items()}
        _check_all(configs, f'{spec["path"]} + overrides')
    seed = spec['seed'] if seed is None else int(seed)
    wanted = _selection(configs, only, spec['path'])
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    search_dirs = [out_dir] + [Path(d) for d in model_dirs]
    _add_dependencies(wanted, configs, search_dirs, log)
    # Dependencies first: KINDS lists nominal models, nominal controllers, post-failure models
    # (of a nominal model) and post-failure controllers (through both).
    order = [n for kind in KINDS for n in wanted if configs[n]['kind'] == kind]
    saved = _set_torch_state(threads)
    results = {}
    try:
        for n in order:
            start = time.perf_counter()
            with Progress(int(configs[n]['optimizer']['iterations']), desc=f'train {n}',
                          unit='epoch') as progress:
                data = _train_artifact(n, configs, seed, results, search_dirs,
                                       on_epoch=progress.set)
            seconds = time.perf_counter() - start
            path = out_dir / f'{n}.json'
            _write(path, format_model_json(data))
            results[n] = {'path': path, 'data': data, 'seconds': seconds}
            for line in _summary(n, data, seconds):
                log(line)
    finally:
        torch.set_num_threads(saved[0])
        torch.use_deterministic_algorithms(saved[1])
    return results


def _selection(configs: Mapping[str, dict], only: Sequence[str] | None, where: str) -> list:
    """The names ``only`` selects (all by default, each once), checked to be artifacts."""
    wanted = list(configs) if not only else list(dict.fromkeys(only))
    unknown = [n for n in wanted if n not in configs]
    if unknown:
        raise TrainingSpecError(f'unknown artifact {unknown[0]!r}; known: '
                                f'{", ".join(configs)}', path=where)
    return wanted


def _add_dependencies(wanted: list, configs: Mapping[str, dict], search_dirs: Sequence[Path],
                      log: Callable[[str], None]) -> None:
    """Append to ``wanted`` every artifact it is trained through that has no file in
    ``search_dirs`` yet, the dependencies of those too."""
    for n in wanted:                    # grows while it is walked: dependencies of dependencies
        for dep in _dependencies(configs[n]):
            if (dep not in wanted
                    and not any((d / f'{dep}.json').is_file() for d in search_dirs)):
                log(f'[train] {n} needs {dep}, which has no file yet: training it too')
                wanted.append(dep)


def _trained(dep: str, configs: Mapping[str, dict], results: Mapping[str, dict],
             search_dirs: Sequence[Path]) -> tuple[NnModel, str]:
    """The NnModel of dependency ``dep`` and the sha256 of its file: the one trained in this
    call if any, else the first file in ``search_dirs``."""
    if dep in results:
        text = format_model_json(results[dep]['data'])
        net = model_from_dict(results[dep]['data'], source=dep)
    else:
        path = next(d / f'{dep}.json' for d in search_dirs if (d / f'{dep}.json').is_file())
        text = path.read_text(encoding='utf-8')
        net = load_model(path, kind=configs[dep]['kind'], layers=configs[dep]['layers'])
    return net, hashlib.sha256(text.encode('utf-8')).hexdigest()


def _train_artifact(name: str, configs: Mapping[str, dict], seed: int,
                    results: Mapping[str, dict], search_dirs: Sequence[Path], *,
                    on_epoch: Callable[[int], None] | None = None) -> dict:
    """Train artifact ``name`` by its kind, through the dependencies it names (see
    :func:`_trained`); returns the content of its file (``on_epoch``: see :func:`fit_mlp`)."""
    c = configs[name]
    if c['kind'] == 'nominal_model':
        return train_model(name, c, seed, on_epoch=on_epoch)
    model, sha = _trained(c['model'], configs, results, search_dirs)
    if c['kind'] == 'post_failure_model':
        return train_post_failure_model(name, c, seed, model, configs[c['model']], sha,
                                        on_epoch=on_epoch)
    failure = None
    if c['kind'] == 'post_failure_controller':
        f_net, f_sha = _trained(c['failure_model'], configs, results, search_dirs)
        failure = (f_net, configs[c['failure_model']], f_sha)
    return train_controller(name, c, seed, model, configs[c['model']], sha, failure,
                            on_epoch=on_epoch)


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    tmp.write_text(text, encoding='utf-8')
    os.replace(tmp, path)


def _fmt(values) -> str:
    return '[' + ', '.join(f'{v:.3g}' for v in np.atleast_1d(values)) + ']'


def _summary(name: str, data: Mapping, seconds: float) -> list[str]:
    t = data['training']
    opt = t['optimizer']
    controller = data['kind'].endswith('_controller')
    unit = 'u' if controller else data['outputs'][0] if len(data['outputs']) == 1 else 'y(k+1)'
    lines = [f'[train] {name} ({"-".join(map(str, data["layers"]))}, {t["samples"]} samples, '
             f'{opt["method"]} {opt["iterations_run"]} it, {seconds:.1f} s)',
             f'  {unit} error  train rmse {_fmt(t["train_rmse"])}  test rmse '
             f'{_fmt(t["test_rmse"])}  test max {_fmt(t["test_max_abs"])}']
    if data['kind'] == 'post_failure_model':
        lines[-1] = lines[-1].replace('train rmse', 'train (target) rmse').replace(
            'test rmse', 'test (failure equations) rmse')
        lines.append(f'  target (plant with failure - NN nominal): test rmse '
                     f'{_fmt(t["test_target_rmse"])} max {_fmt(t["test_target_max_abs"])}; NN '
                     f'nominal error in it: rmse {_fmt(t["test_nominal_error_rmse"])} max '
                     f'{_fmt(t["test_nominal_error_max_abs"])}')
    for region in t['regions']:
        lines.append(f'  |inputs| <= {region["bound"]:g}: rmse {_fmt(region["rmse"])}  max '
                     f'{_fmt(region["max_abs"])}' + (
                         f'  plant target rmse {_fmt(region["target_rmse"])} max '
                         f'{_fmt(region["target_max_abs"])}' if 'target_rmse' in region else ''))
    if controller:
        s = t['search']
        lines.append(f'  search: {s["dropped"]} of {s["dropped"] + s["kept"]} samples dropped '
                     f'(test set: {t["test_dropped"]}); plant(y, C(y, t)) - t: rmse '
                     f'{_fmt(t["test_target_rmse"])} max {_fmt(t["test_target_max_abs"])}')
        cl = t['closed_loop']
        lines.append(f'  closed loop {cl["steps"]} steps: rms e {_fmt(cl["rms_error"])}  max |e| '
                     f'{_fmt(cl["max_abs_error"])}  max {cl["window"]}-sample mean e^2 '
                     f'{_fmt(cl["max_window_mse"])}  max |u| {cl["max_abs_u"]:.3g}  '
                     f'outside domain {cl["steps_outside_domain"]}')
    return lines


# --------------------------------------------------------------------------------------------
# Command line

def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m fda_experiments.train_models',
        description='Train the NN nominal and post-failure models and controllers of '
                    'training.yaml into JSON model files (sections 4.3.1, 4.4.3, 6.2.2).')
    parser.add_argument('--out', type=Path, default=MODELS_DIR,
                        help='folder of the model files (default: the package\'s models folder)')
    parser.add_argument('--seed', type=int, default=None, help='replace the seed of the spec')
    parser.add_argument('--only', nargs='+', action='extend', metavar='NAME',
                        help='train these artifacts only')
    parser.add_argument('--check', action='store_true',
                        help='retrain into a temporary folder and compare with the files in '
                             '--out; exit 1 when they differ')
    parser.add_argument('--spec', type=Path, default=SPEC_PATH, help='training specification')
    parser.add_argument('--threads', type=int, default=1,
                        help='torch threads (default 1: byte-reproducible files)')
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        if not args.check:
            train_artifacts(args.out, spec_path=args.spec, seed=args.seed, only=args.only,
                            threads=args.threads)
            print(f'[train] wrote {args.out} in {time.perf_counter() - start:.1f} s')
            return 0
        with tempfile.TemporaryDirectory(prefix='fda-train-check-') as tmp:
            results = train_artifacts(tmp, spec_path=args.spec, seed=args.seed,
                                      only=args.only, model_dirs=[args.out],
                                      threads=args.threads)
            differ = []
            for name, result in results.items():
                committed = args.out / f'{name}.json'
                same = committed.is_file() and committed.read_bytes() == \
                    result['path'].read_bytes()
                print(f'[check] {committed}: {"identical" if same else "DIFFERS"}')
                if not same:
                    differ.append(name)
        print(f'[check] {len(results) - len(differ)} of {len(results)} files reproduced in '
              f'{time.perf_counter() - start:.1f} s')
        return 1 if differ else 0
    except FdaError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
