"""Off-line trained MLPs of sections 4.3.1, 4.4.3 and 6.2.2: the NN nominal models and NN nominal
controllers, and the NN post-failure models and controllers, loaded from versioned JSON files
and evaluated with numpy (no torch here).

A model file is plain JSON and never executes anything (no pickle, no ``torch.load``)::

    {"format": "fda-nn-model", "version": 1, "name": "case3_nominal_model",
     "kind": "nominal_model" | "nominal_controller" | "post_failure_model"
             | "post_failure_controller", "layers": [3, 30, 1],
     "activation": "tanh", "inputs": ["y(k)", "y(k-1)", "u(k)"], "outputs": ["y(k+1)"],
     "input_min": [...], "input_max": [...], "output_min": [...], "output_max": [...],
     "weights": [W1, W2, ...], "biases": [b1, b2, ...], "training": {...}}

The network works on normalized signals as MATLAB's ``mapminmax`` does: each physical input x is
mapped to 2 (x - input_min) / (input_max - input_min) - 1 in [-1, 1], and the network output is
mapped back the same way with output_min/output_max. ``weights[i]`` has shape
(layers[i + 1], layers[i]) and acts as ``W @ h + b``; hidden layers use ``activation``, the output
layer is linear. ``training`` is a free-form record of how the file was made
(:mod:`fda_experiments.train_models`). The normalization is folded into the first and last layers
when the file is loaded, so every method here takes and returns physical units.
"""
from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from .errors import FdaError

FORMAT, VERSION = 'fda-nn-model', 1
# A post_failure_model is the residual f of a failure on top of a nominal model (section 6.2.2):
# plant with failure = NN nominal model + NN post-failure model; a post_failure_controller inverts
# that sum.
KINDS = ('nominal_model', 'nominal_controller', 'post_failure_model', 'post_failure_controller')
ACTIVATIONS = ('tanh',)
FIELDS = ('format', 'version', 'name', 'kind', 'layers', 'activation', 'inputs', 'outputs',
          'input_min', 'input_max', 'output_min', 'output_max', 'weights', 'biases', 'training')
MODELS_DIR = Path(__file__).resolve().parent / 'networks'
MAX_BYTES = 16 * 1024 * 1024   # refuse larger files before parsing them
MAX_NEURONS = 10000            # per layer
_NAME = re.compile(r'^[A-Za-z0-9_][A-Za-z0-9_.-]*$')


class ModelFileError(FdaError):
    """A model file is unreadable or malformed; the message names the file and the field."""

    def __init__(self, message: str, *, path: str = '<model>', field: str = '') -> None:
        self.path = path
        self.field = field
        where = f'{path}: {field}: ' if field else f'{path}: '
        super().__init__(where + message)


@dataclass(frozen=True, eq=False)
class NnModel:
    """A loaded MLP; the arrays are read-only.

    Attributes
    ----------
    name, kind : str
        Artifact name and one of :data:`KINDS`.
    layers : tuple of int
        Neurons per layer, input first, e.g. (3, 30, 1).
    activation : str
        Hidden-layer activation ('tanh'); the output layer is linear.
    inputs, outputs : tuple of str
        Signal names, e.g. ('y(k)', 'y(k-1)', 'u(k)') and ('y(k+1)',).
    input_min, input_max : ndarray, shape (n_in,)
        Normalization range of the inputs (physical units), the domain the network was
        trained on.
    output_min, output_max : ndarray, shape (n_out,)
        Normalization range of the outputs (physical units).
    weights : tuple of ndarray
        ``weights[i]`` of shape (layers[i + 1], layers[i]), on normalized signals.
    biases : tuple of ndarray
        ``biases[i]`` of shape (layers[i + 1],).
    training : dict
        The file's record of the training run (seed, data, errors, closed-loop check).
    source : str
        The file it was loaded from.
    """

    name: str
    kind: str
    layers: tuple
    activation: str
    inputs: tuple
    outputs: tuple
    input_min: np.ndarray
    input_max: np.ndarray
    output_min: np.ndarray
    output_max: np.ndarray
    weights: tuple
    biases: tuple
    training: Mapping[str, Any] = field(default_factory=dict)
    source: str = '<model>'
    # Layers in physical units (normalization folded in): hidden (W, b) pairs and the output.
    _hidden: tuple = field(init=False, repr=False)
    _w_out: np.ndarray = field(init=False, repr=False)
    _b_out: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        s_in = 2.0 / (self.input_max - self.input_min)
        o_in = -1.0 - s_in * self.input_min
        c_out = (self.output_max - self.output_min) / 2.0
        d_out = self.output_min + c_out
        ws = [np.array(w, dtype=float) for w in self.weights]
        bs = [np.array(b, dtype=float) for b in self.biases]
        # W (s x + o) + b = (W s) x + (W o + b);  c (W h + b) + d = (c W) h + (c b + d).
        bs[0] = ws[0] @ o_in + bs[0]
        ws[0] = ws[0] * s_in
        bs[-1] = c_out * bs[-1] + d_out
        ws[-1] = c_out[:, None] * ws[-1]
        for a in ws + bs:
            a.setflags(write=False)
        object.__setattr__(self, '_hidden', tuple(zip(ws[:-1], bs[:-1])))
        object.__setattr__(self, '_w_out', ws[-1])
        object.__setattr__(self, '_b_out', bs[-1])

    @property
    def n_inputs(self) -> int:
        return self.layers[0]

    @property
    def n_outputs(self) -> int:
        return self.layers[-1]

    def _check(self, x, ndim: int) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim != ndim or x.shape[-1] != self.layers[0]:
            want = f'({self.layers[0]},)' if ndim == 1 else f'(n, {self.layers[0]})'
            raise ValueError(f'{self.name}: input of shape {x.shape}, expected {want}')
        return x

    def predict(self, x) -> np.ndarray:
        """Network output for one input.

        Parameters
        ----------
        x : array_like, shape (n_in,)
            Inputs in physical units, in the order of :attr:`inputs`.

        Returns
        -------
        ndarray, shape (n_out,)
            Outputs in physical units, in the order of :attr:`outputs`.
        """
        h = self._check(x, 1)
        for w, b in self._hidden:
            h = np.tanh(w @ h + b)
        return self._w_out @ h + self._b_out

    def predict_batch(self, X) -> np.ndarray:
        """Network output for a batch: X of shape (n, n_in) -> shape (n, n_out), physical
        units."""
        h = self._check(X, 2)
        for w, b in self._hidden:
            h = np.tanh(h @ w.T + b)
        return h @ self._w_out.T + self._b_out

    def input_jacobian(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Output and its derivative with respect to the input, both in physical units.

        Parameters
        ----------
        x : array_like, shape (n_in,)

        Returns
        -------
        y : ndarray, shape (n_out,)
        dy_dx : ndarray, shape (n_out, n_in)
            dy_dx[i, j] = d y_i / d x_j (output units per input unit).
        """
        h = self._check(x, 1)
        jac = None
        for w, b in self._hidden:
            h = np.tanh(w @ h + b)
            jac = (1.0 - h * h)[:, None] * (w if jac is None else w @ jac)
        y = self._w_out @ h + self._b_out
        if jac is None:
            return y, self._w_out.copy()
        return y, self._w_out @ jac

    def input_jacobian_batch(self, X) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`input_jacobian` for a batch: X of shape (n, n_in) -> y of shape (n, n_out) and
        dy_dx of shape (n, n_out, n_in), physical units."""
        h = self._check(X, 2)
        jac = None
        for w, b in self._hidden:
            h = np.tanh(h @ w.T + b)
            d = (1.0 - h * h)[:, :, None]
            jac = d * (w[None] if jac is None else w @ jac)
        y = h @ self._w_out.T + self._b_out
        if jac is None:
            return y, np.broadcast_to(self._w_out, (len(h),) + self._w_out.shape).copy()
        return y, self._w_out @ jac


def packaged_model_names() -> list[str]:
    """Names of the model files shipped in ``fda_core/networks`` (sorted)."""
    if not MODELS_DIR.is_dir():
        return []
    return sorted(p.stem for p in MODELS_DIR.glob('*.json'))


def resolve_model_path(path_or_name) -> Path:
    """The file of ``path_or_name``: a bare name (no '/' and no '.json') is a packaged model,
    anything else a path."""
    text = os.fspath(path_or_name)
    if isinstance(path_or_name, str) and '/' not in text and not text.endswith('.json'):
        if not _NAME.match(text):
            raise ModelFileError(f'{text!r} is not a model name', path=text, field='name')
        return MODELS_DIR / f'{text}.json'
    return Path(text)


def load_model(path_or_name, *, kind: str | None = None,
               layers: Sequence[int] | None = None) -> NnModel:
    """Load and check a model file.

    Parameters
    ----------
    path_or_name : str or os.PathLike
        A path, or a bare name such as 'case3_nominal_model' for the packaged file
        ``fda_core/networks/<name>.json`` (see :func:`packaged_model_names`).
    kind : str, optional
        Refuse the file unless its kind is this one.
    layers : sequence of int, optional
        Refuse the file unless its layers are these, e.g. (3, 30, 1).

    Raises
    ------
    ModelFileError
        Unreadable, not JSON, or any field missing, extra or wrong; the message names the file
        and the field.
    """
    path = resolve_model_path(path_or_name)
    where = str(path)
    try:
        with open(path, 'rb') as handle:
            raw = handle.read(MAX_BYTES + 1)
    except FileNotFoundError:
        known = ', '.join(packaged_model_names()) or 'none'
        raise ModelFileError(f'no such file (packaged models: {known})', path=where) from None
    except OSError as err:
        raise ModelFileError(f'cannot read: {err.strerror or err}', path=where) from err
    if len(raw) > MAX_BYTES:
        raise ModelFileError(f'larger than {MAX_BYTES} bytes', path=where)
    if not raw.strip():
        raise ModelFileError('empty file', path=where)
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ModelFileError(f'not UTF-8 text (byte {err.start})', path=where) from err
    try:
        data = json.loads(text, object_pairs_hook=_unique_keys)
    except _DuplicateKey as err:
        raise ModelFileError('duplicate key', path=where, field=str(err)) from None
    except json.JSONDecodeError as err:
        raise ModelFileError(f'not JSON: {err.msg} (line {err.lineno}, column {err.colno})',
                             path=where) from err
    except RecursionError as err:
        raise ModelFileError('not JSON: nested too deeply', path=where) from err
    return model_from_dict(data, source=where, kind=kind, layers=layers)


class _DuplicateKey(ValueError):
    pass


def _unique_keys(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def model_from_dict(data: object, *, source: str = '<model>', kind: str | None = None,
                    layers: Sequence[int] | None = None) -> NnModel:
    """Check the parsed content of a model file (see :func:`load_model`) and build the model.

    ``source`` names the file in error messages.
    """
    def fail(fld: str, message: str) -> ModelFileError:
        return ModelFileError(message, path=source, field=fld)

    if not isinstance(data, dict):
        raise fail('(top level)', f'expected a JSON object, got {_json_type(data)}')
    if data.get('format') != FORMAT:
        got = repr(data['format']) if 'format' in data else 'nothing'
        raise fail('format', f'expected {FORMAT!r}, got {got}')
    version = data.get('version')
    if type(version) is not int or version != VERSION:
        raise fail('version', f'unsupported version {version!r}; this reader knows {VERSION}')
    missing = [f for f in FIELDS if f not in data]
    if missing:
        raise fail(missing[0], 'missing field' + (f' (also: {", ".join(missing[1:])})'
                                                  if len(missing) > 1 else ''))
    extra = sorted(set(data) - set(FIELDS))
    if extra:
        raise fail(extra[0], f'unknown field; the fields are {", ".join(FIELDS)}')

    name = data['name']
    if not isinstance(name, str) or not name:
        raise fail('name', 'expected a non-empty string')
    if data['kind'] not in KINDS:
        raise fail('kind', f'{data["kind"]!r} is not one of {", ".join(KINDS)}')
    if kind is not None and data['kind'] != kind:
        raise fail('kind', f'the file holds a {data["kind"]}, expected a {kind}')
    net = data['layers']
    if (not isinstance(net, list) or len(net) < 2
            or any(type(n) is not int or not 1 <= n <= MAX_NEURONS for n in net)):
        raise fail('layers', f'expected a list of at least 2 neuron counts in 1..{MAX_NEURONS}, '
                   f'got {net!r}')
    if layers is not None and list(net) != [int(n) for n in layers]:
        raise fail('layers', f'the file holds a {_dashed(net)} network, expected '
                   f'{_dashed(layers)}')
    if data['activation'] not in ACTIVATIONS:
        raise fail('activation', f'{data["activation"]!r} is not one of {", ".join(ACTIVATIONS)}')
    names = {}
    for fld, count in (('inputs', net[0]), ('outputs', net[-1])):
        value = data[fld]
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise fail(fld, 'expected a list of non-empty signal names')
        if len(value) != count:
            raise fail(fld, f'{len(value)} names for a layer of {count} neurons')
        if len(set(value)) != len(value):
            raise fail(fld, 'repeated name')
        names[fld] = tuple(value)
    ranges = {}
    for fld, count in (('input_min', net[0]), ('input_max', net[0]),
                       ('output_min', net[-1]), ('output_max', net[-1])):
        ranges[fld] = _array(data[fld], (count,), fld, fail)
    for side in ('input', 'output'):
        low, high = ranges[f'{side}_min'], ranges[f'{side}_max']
        bad = np.flatnonzero(~(low < high))
        if bad.size:
            i = int(bad[0])
            raise fail(f'{side}_min[{i}]', f'{low[i]!r} is not below {side}_max[{i}] = '
                       f'{high[i]!r}')
    weights, biases = [], []
    for fld, store, shape_of in (('weights', weights, lambda i: (net[i + 1], net[i])),
                                 ('biases', biases, lambda i: (net[i + 1],))):
        value = data[fld]
        if not isinstance(value, list) or len(value) != len(net) - 1:
            raise fail(fld, f'expected a list of {len(net) - 1} arrays, one per layer after '
                       'the input')
        for i, item in enumerate(value):
            store.append(_array(item, shape_of(i), f'{fld}[{i}]', fail))
    if not isinstance(data['training'], dict):
        raise fail('training', f'expected a JSON object, got {_json_type(data["training"])}')
    for a in list(ranges.values()) + weights + biases:
        a.setflags(write=False)
    return NnModel(name=name, kind=data['kind'], layers=tuple(net),
                   activation=data['activation'], inputs=names['inputs'],
                   outputs=names['outputs'], weights=tuple(weights), biases=tuple(biases),
                   training=data['training'], source=source, **ranges)


def _array(value: object, shape: tuple, fld: str, fail) -> np.ndarray:
    """``value`` as a float array of exactly ``shape`` (nested JSON lists of finite numbers)."""
    def walk(item: object, depth: int, where: str) -> None:
        if depth == len(shape):
            if type(item) not in (int, float):
                raise fail(where, f'expected a number, got {_json_type(item)}')
            try:
                finite = math.isfinite(item)
            except OverflowError:  # an integer literal beyond the float range
                finite = False
            if not finite:
                raise fail(where, f'non-finite number {item!r}'[:80])
            return
        if not isinstance(item, list):
            raise fail(where, f'expected a list of {shape[depth]}, got {_json_type(item)}')
        if len(item) != shape[depth]:
            want = ' x '.join(str(n) for n in shape)
            raise fail(where, f'{len(item)} entries where the layers need {shape[depth]} '
                       f'(shape {want})')
        for i, sub in enumerate(item):
            walk(sub, depth + 1, f'{where}[{i}]')

    walk(value, 0, fld)
    return np.array(value, dtype=float).reshape(shape)


def _json_type(value: object) -> str:
    if value is None:
        return 'null'
    return {bool: 'a boolean', int: 'a number', float: 'a number', str: 'a string',
            list: 'a list', dict: 'an object'}.get(type(value), type(value).__name__)


def _dashed(layers: Sequence[int]) -> str:
    return '-'.join(str(n) for n in layers)


def format_model_json(data: Mapping[str, Any]) -> str:
    """Deterministic JSON text of a model file: keys in :data:`FIELDS` order, each number list
    (a vector or a matrix row) on one line, floats in Python's shortest round-trip repr, so the
    same numbers always give the same bytes."""
    ordered = {k: data[k] for k in FIELDS if k in data}
    ordered.update({k: v for k, v in data.items() if k not in ordered})
    return _format(ordered, 0) + '\n'


def _format(value: Any, level: int) -> str:
    pad, inner = ' ' * level, ' ' * (level + 1)
    if isinstance(value, Mapping):
        if not value:
            return '{}'
        items = [f'{inner}{json.dumps(str(k))}: {_format(v, level + 1)}'
                 for k, v in value.items()]
        return '{\n' + ',\n'.join(items) + '\n' + pad + '}'
    if isinstance(value, (list, tuple)):
        if all(not isinstance(v, (Mapping, list, tuple)) for v in value):
            return '[' + ', '.join(_scalar(v) for v in value) + ']'
        return ('[\n' + ',\n'.join(inner + _format(v, level + 1) for v in value) + '\n'
                + pad + ']')
    return _scalar(value)


def _scalar(value: Any) -> str:
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f'non-finite number {value!r} cannot be written to a model file')
    return json.dumps(value, allow_nan=False)
