"""Scenario files: one YAML file describes a run (plant, failures, noise, reference, law,
detector, steps, seed). Loading validates every field and names the file and the field on error.

The schema is documented field by field in docs/scenarios.md. YAML is read with the safe loader
and expressions are compiled by :mod:`fda_core.expr`: a scenario never executes code.
"""
from __future__ import annotations

import copy
import math
import pathlib
import re
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

import numpy as np
import yaml

from fda_core.errors import ExpressionError, FdaError, ScenarioError
from fda_core.expr import Expression, compile_expression, evaluate_series
from fda_core.models import LINEAR_IN_CONTROL, MODELS, history_rows, make_model
from .profiles import PROFILES, FailureProfile
from .sensors import KINDS as SENSOR_FAULT_KINDS
from .sensors import SensorFault

MODES = ('lockstep', 'realtime')
LAWS = ('nominal', 'first', 'corrective', 'search')
ESTIMATOR_TYPES = ('backprop', 'lmbr')
ACTIVATIONS = ('tanh', 'sigmoid')
D_ESTIMATES = ('finite_difference', 'analytic')
NOMINAL_LAWS = ('deadbeat', 'sliding', 'nn')
SEARCH_STARTS = ('compensated', 'nominal', 'previous')
DETECTORS = ('tracking_mse', 'residual_mse', 'tracking_abs', 'residual_abs')
ACTIONS = ('compensate', 'controller')
MAX_STEPS = 10_000_000


@dataclass(frozen=True)
class FailureSpec:
    name: str
    onset: int             # T (samples)
    profile: str           # 'abrupt' | 'incipient'
    alpha: float           # incipient rate (1/sample)
    expression: Expression  # f_i(y(k), ..., u(k), ..., k)
    channel: int           # output index the failure adds to
    origin: int | None = None  # incipient exponential counted from here (None: T)
    bank_model: str = ''   # the post-failure bank model this failure is (ground truth), or ''
    kind: str = 'output'   # 'output': f_i added to y (4.5); 'brake': a dynamometer load whose
    #                        fraction of the rated load is ``expression`` (a dc_motor plant)

    def time_profile(self) -> FailureProfile:
        return FailureProfile(self.profile, self.onset, self.alpha, self.origin)


@dataclass(frozen=True)
class EstimatorSpec:
    layers: tuple          # MLP neurons per layer, input first, e.g. (2, 30, 30, 1)
    inputs: tuple          # per network, the Expressions of y(k-i), u(k-i) fed to it
    learning_rate: float
    steps_per_sample: int
    activation: str
    type: str = 'backprop'  # 'backprop' (section 3.2.1) or 'lmbr' (LM + Bayesian reg., 4.2)
    window: int = 20       # j of (3.25): samples of the time-shifting window (lmbr)
    max_iterations: int = 5  # LM iterations per step (lmbr)
    regularization: bool = True  # Bayesian regularization on (lmbr); off: plain LM
    warmup: int = 0        # samples collected after the alarm before the estimator is used
    min_gradient: float = 1e-7    # LM stops when |dF/dw| falls below this (lmbr)
    objective_tolerance: float = 0.0  # LM stops when F decreases by less than this fraction
    damping: str = 'matlab'  # LM damping: 'matlab' (trainbr's), 'gain_ratio', 'scaled_gain_ratio'
    initial_beta: str = 'scale_free'  # first beta on a window smaller than the net (or 'trainbr')
    challenge_collapsed: bool = True  # a fresh start challenges a fit collapsed to an average
    target_average: int = 1  # fy target = mean over blocks of this many samples (chapter V: 10)
    divergence_steps: int = 0  # the regulated u beyond the actuator limits this many steps in
    #                            a row: the estimator has diverged (0: only non-finite counts)

    @property
    def shared(self) -> bool:
        """One network for every controlled output (its output layer has one neuron each)."""
        return self.layers[-1] > 1


@dataclass(frozen=True)
class SearchSpec:
    """Gradient search of u(k) (3.10)-(3.15) with the variable learning rate of section 3.1.1."""

    learning_rate: float   # initial alpha of (3.13)
    rate_min: float
    rate_max: float
    increase: float        # g, 1 < g < 2: after a better step
    decrease: float        # q, 0 < q < 1: after a worse step (the last position is restored)
    max_iterations: int
    u_tolerance: float     # |u_new - u_old| below this: the input has converged
    start: str             # 'compensated', 'nominal' (the nominal controller's u), 'previous'


@dataclass(frozen=True)
class SupervisorSpec:
    """Supervision of the on-line estimator (``fda_regulator.supervisor``): when it must
    restart from fresh weights on the recent window."""

    innovation_factor: float = 4.0  # |e(k)| beyond this x its running RMS ... (0: test off)
    innovation_steps: int = 3       # ... this many trained samples in a row: restart
    innovation_memory: int = 50     # time constant of the running mean of e(k)^2 (samples)
    settle_samples: int = 5         # samples after a start that only set that mean
    restart_fits: int = 4           # fits (LM) or passes (back-propagation) on the window
    max_restarts: int = 20          # then a divergence latches the nominal controller


@dataclass(frozen=True)
class CorrectiveSpec:
    eta0: float            # initial upper bound of the remaining uncertainty (plant units/s)
    epsilon: float         # boundary-layer margin (plant units/s)
    delta: float           # threshold of Omega (3.56)
    window: int            # l (samples)
    d_estimate: str        # 'finite_difference' (3.55) or 'analytic'
    d_range: tuple         # guard range of D(k)
    eta0_from_output: bool  # eta0 = D |y_i| at the alarm (the level bound of section 4.1.3)


@dataclass(frozen=True)
class BankEntry:
    """One post-failure model of the bank (section 6.1): its signature pf(k+1), the diagnostic
    threshold of (6.2) and the post-failure control action."""

    name: str
    signature: Expression | None  # pf(k+1) over y(k), y(k-1), u(k) ...; None: an NN model
    signature_model: str    # NN post-failure model (name or path); '' with an expression
    threshold: float        # of Psi_fdiag (6.2) (plant units^2)
    action: str             # 'compensate': the nominal controller aimed at its target - pf(k+1)
    action_controller: str  # NN post-failure controller (name or path) of action 'controller'


@dataclass(frozen=True)
class DiagnosisSpec:
    """The multiple-model FDA of chapter VI: diagnosis against the post-failure bank."""

    enabled: bool = False
    bank_path: str = ''
    bank: tuple = ()         # BankEntry, in bank order
    use_bank: bool = True    # False: every alarm is unanticipated (the cost baseline)
    window: int = 10         # omega_fdiag of (6.2) (samples)
    threshold: float = 5e-6  # the fallback of entries without their own (plant units^2)
    confirm_windows: int = 2  # quiet detector evaluations that revoke an alarm


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; ``raw`` keeps the (defaults-filled) mapping it came from."""

    name: str
    path: str
    steps: int
    seed: int
    mode: str
    period: float           # real-time sampling period (s)
    plant_model: str
    plant_params: dict
    y_initial: list
    u_limits: tuple
    output_limit: float     # |y| bound for 'bounded' (plant units)
    state_limit: float      # a diverging simulation is held at |y| <= state_limit (plant units)
    uncertainty: tuple      # uniform modeling-uncertainty bounds on each state derivative (4.8)
    failures: tuple
    noise_std: float        # measurement noise standard deviation (plant units)
    reference_r: Expression
    reference_a: tuple
    reference_y_initial: list
    law: str
    nominal_law: str        # 'deadbeat' (4.3), 'sliding' ((3.30) without estimator, (4.9)), 'nn'
    nominal_model: str      # 'analytic' (the plant's F, G) or an NN model file/name (cases 3, 4)
    nominal_controller: str  # NN controller file/name for nominal 'nn'; '' otherwise
    emergency_surface_bound: float   # |S| beyond this: the plant left the controllable region
    emergency_saturation_steps: int  # the actuator at a limit this many steps in a row: same
    sliding_a: float        # a of the sliding surface (3.1) (1/s)
    estimator: EstimatorSpec
    search: SearchSpec
    corrective: CorrectiveSpec
    detector_type: str
    detector_window: int
    detector_threshold: float
    detector_every: int
    forced_alarm_step: int   # injected false alarm (section 4.1.4); -1: none
    detector_start_step: int = 0  # the first step the detector evaluates (start-up left out)
    plant_equations: tuple = ()   # compiled nominal equations of an 'expression' plant
    plant_inputs: int = 1         # inputs of an 'expression' plant
    reference_r_per_output: tuple = ()  # one r(k) per output, when the file gives a list
    diagnosis: DiagnosisSpec = DiagnosisSpec()
    supervisor: SupervisorSpec = SupervisorSpec()
    noise_bursts: tuple = ()  # (from, to, amplitude): uniform noise on y(from) ... y(to)
    motor: dict = field(default_factory=dict)  # DcMotorParams overrides of a dc_motor plant
    output_range: tuple = (-math.inf, math.inf)  # a healthy sensor's range of y (plant units)
    sensor_faults: tuple = ()  # fda_plant.sensors.SensorFault: injected bad measurements
    raw: dict = field(repr=False, default_factory=dict)

    @property
    def dt(self) -> float:
        return float(self.plant_params.get('dt', 0.01))

    def model(self):
        """The nominal plant model (see :mod:`fda_core.models`)."""
        return make_model(self.plant_model, self.plant_params, equations=self.plant_equations,
                          n_inputs=self.plant_inputs)


DEFAULTS: dict[str, Any] = {
    'name': None,
    'section': '',
    'description': '',
    'steps': 2000,
    'seed': 0,
    'mode': 'lockstep',
    'period': None,
    'plant': {'model': 'narma', 'params': {}, 'equations': None, 'inputs': None, 'y_initial': [],
              'u_limits': [-1e6, 1e6], 'output_limit': 10.0, 'state_limit': 1e6,
              'output_range': None, 'uncertainty': [], 'motor': None},
    'failures': [],
    'sensor_faults': [],
    'noise': {'std': 0.0},
    'reference': {'r': '0.2*sin(k*pi/100)', 'a': [0.6, 0.2], 'y_initial': []},
    'regulator': {
        'law': 'nominal', 'nominal': 'deadbeat', 'a': 10.0,
        'nominal_model': 'analytic', 'nominal_controller': None,
        'estimator': {'type': 'backprop', 'layers': [2, 30, 30, 1], 'inputs': ['y(k)', 'y(k-1)'],
                      'learning_rate': 0.05, 'steps_per_sample': 1, 'activation': 'tanh',
                      'window': 20, 'max_iterations': 5, 'regularization': True,
                      'warmup': None, 'min_gradient': 1e-7, 'objective_tolerance': 0.0,
                      'damping': 'matlab', 'initial_beta': 'scale_free',
                      'challenge_collapsed': True, 'target_average': 1,
                      'divergence_steps': None},
        'search': {'learning_rate': 1.0, 'rate_min': 1e-6, 'rate_max': 1e6, 'increase': 1.5,
                   'decrease': 0.5, 'max_iterations': 20, 'u_tolerance': 1e-6,
                   'start': 'compensated'},
        'corrective': {'eta0': 0.5, 'epsilon': 0.01, 'delta': 1e-3, 'window': 10,
                       'd_estimate': 'finite_difference', 'd_range': [10.0, 220.0],
                       'eta0_from_output': False},
        'emergency': {'surface_bound': 1.0e4, 'saturation_steps': 20},
        'supervisor': asdict(SupervisorSpec()),
    },
    'detector': {'type': 'tracking_mse', 'window': 5, 'threshold': 1e-5, 'evaluate_every': 1,
                 'forced_alarm_step': None, 'start_step': 0},
    'diagnosis': {'enabled': False, 'bank': None, 'use_bank': True, 'window': 10,
                  'threshold': 5e-6, 'confirm_windows': 2},
}
BANK_ENTRY_DEFAULTS = {'name': None, 'signature': None, 'signature_model': None,
                       'threshold': None, 'action': 'compensate', 'action_controller': None}


class StrictLoader(yaml.SafeLoader):
    """The safe loader, refusing duplicate keys, and reading 1e-5 as a number (YAML 1.1 reads
    exponents without a dot, such as 1e-5, as strings)."""


def _no_duplicates(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f'duplicate key {key!r}', key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _no_duplicates)
StrictLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
    list('-+0123456789'))

NAME_PATTERN = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$')


class _Fields:
    """Typed access to a mapping that reports the file and the dotted field name on error."""

    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, field_name: str, message: str) -> ScenarioError:
        return ScenarioError(message, path=self.path, field=field_name)

    def mapping(self, value: Any, name: str, allowed: Mapping[str, Any]) -> dict:
        if value is None:
            value = {}
        if not isinstance(value, dict):
            raise self.error(name, f'expected a mapping, got {type(value).__name__}')
        unknown = sorted(set(map(str, value)) - set(allowed))
        if unknown:
            raise self.error(f'{name}.{unknown[0]}' if name else unknown[0],
                             f'unknown key; allowed: {", ".join(sorted(allowed))}')
        merged = copy.deepcopy(dict(allowed))
        merged.update(value)
        return merged

    def integer(self, value: Any, name: str, *, low: int | None = None,
                high: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f'expected an integer, got {value!r}')
        if low is not None and value < low:
            raise self.error(name, f'must be >= {low}, got {value}')
        if high is not None and value > high:
            raise self.error(name, f'must be <= {high}, got {value}')
        return value

    def number(self, value: Any, name: str, *, positive: bool = False,
               nonnegative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f'expected a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f'must be finite, got {value}')
        if positive and value <= 0:
            raise self.error(name, f'must be > 0, got {value}')
        if nonnegative and value < 0:
            raise self.error(name, f'must be >= 0, got {value}')
        return value

    def boolean(self, value: Any, name: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(name, f'expected true or false, got {value!r}')
        return value

    def choice(self, value: Any, name: str, choices: tuple) -> str:
        if value not in choices:
            raise self.error(name, f'expected one of {", ".join(choices)}, got {value!r}')
        return value

    def string(self, value: Any, name: str) -> str:
        if not isinstance(value, str):
            raise self.error(name, f'expected a string, got {value!r}')
        return value

    def numbers(self, value: Any, name: str, *, length: int | None = None) -> list:
        if not isinstance(value, list):
            raise self.error(name, f'expected a list of numbers, got {value!r}')
        if length is not None and len(value) != length:
            raise self.error(name, f'expected {length} numbers, got {len(value)}')
        return [self.number(v, f'{name}[{i}]') for i, v in enumerate(value)]

    def expression(self, value: Any, name: str, *, allow_signals: bool = True) -> Expression:
        try:
            return compile_expression(value, allow_signals=allow_signals)
        except ExpressionError as err:
            raise self.error(name, str(err)) from err


def load_scenario(path: str | pathlib.Path, *, overrides: Mapping[str, Any] | None = None,
                  override_sources: Mapping[str, str] | None = None) -> Scenario:
    """Read and validate the scenario file ``path``; ``overrides`` maps dotted fields to values.

    ``override_sources`` maps some of the dotted fields to where their value came from (e.g. a
    params file): an error in such a field names that source instead of the scenario file."""
    path = pathlib.Path(path)
    return parse_scenario(_read_text(path), path=str(path), overrides=overrides,
                          override_sources=override_sources)


def _read_text(path: pathlib.Path, what: str = '') -> str:
    """The UTF-8 text of a scenario or bank file; errors name the file."""
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ScenarioError(f'cannot read{what}: {err.strerror}', path=str(path)) from err
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ScenarioError('not a UTF-8 text file', path=str(path)) from err


def _parse_yaml(text: str, path: str):
    """YAML ``text`` by the strict safe loader: a non-empty document, or a ScenarioError."""
    try:
        raw = yaml.load(text, Loader=StrictLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark else ''
        raise ScenarioError(f'not valid YAML{where}: {getattr(err, "problem", err)}',
                            path=path) from err
    except (ValueError, RecursionError) as err:  # e.g. an integer of 5,000 digits
        raise ScenarioError(f'not a usable YAML file: {err}', path=path) from err
    if raw is None:
        raise ScenarioError('empty file', path=path)
    return raw


def parse_scenario(text: str, *, path: str = '<scenario>',
                   overrides: Mapping[str, Any] | None = None,
                   override_sources: Mapping[str, str] | None = None) -> Scenario:
    """Validate scenario YAML ``text``; see :func:`load_scenario`."""
    raw = _parse_yaml(text, path)
    f = _Fields(path)
    raw = f.mapping(raw, '', DEFAULTS)
    for dotted, value in (overrides or {}).items():
        _set_dotted(raw, dotted, value, f)
    try:
        return _build(raw, f, path)
    except ScenarioError as err:
        source = _override_source(err.field, override_sources or {})
        if source is None:
            raise
        raise ScenarioError(err.reason, path=source, field=err.field) from err


def _override_source(field_name: str, sources: Mapping[str, str]) -> str | None:
    """The source (e.g. a params file) of the override that set ``field_name`` or a field it
    lies in, or None when the scenario file itself gave it."""
    for dotted, source in sources.items():
        if field_name == dotted or field_name.startswith((dotted + '.', dotted + '[')):
            return source
    return None


def _set_dotted(raw: dict, dotted: str, value: Any, f: _Fields) -> None:
    node = raw
    parts = dotted.split('.')
    for part in parts[:-1]:
        if not isinstance(node.get(part), dict):
            node[part] = f.mapping(node.get(part), part, DEFAULTS.get(part) or {})
        node = node[part]
    node[parts[-1]] = value


def _build(raw: dict, f: _Fields, path: str) -> Scenario:
    if raw['name'] is None:  # from the file name, made safe for a folder name
        name = re.sub(r'[^A-Za-z0-9_.-]', '_', pathlib.Path(path).stem).strip('._') or 'run'
    else:
        name = raw['name']
    f.string(name, 'name')
    if not NAME_PATTERN.match(name):
        # The name becomes a folder name under runs/: no separators, no '..'.
        raise f.error('name', f'use letters, digits, _ . - only (it names the run folder), '
                      f'got {name!r}')
    f.string(raw['section'], 'section')
    f.string(raw['description'], 'description')
    steps = f.integer(raw['steps'], 'steps', low=1, high=MAX_STEPS)
    seed = f.integer(raw['seed'], 'seed', low=0, high=2 ** 32 - 1)
    mode = f.choice(raw['mode'], 'mode', MODES)

    # Every merged mapping goes back into raw, so the dumped scenario.yaml is fully resolved.
    plant = raw['plant'] = f.mapping(raw['plant'], 'plant', DEFAULTS['plant'])
    model = f.choice(plant['model'], 'plant.model', tuple(MODELS))
    params = f.mapping(plant['params'], 'plant.params', _model_defaults(model))
    params = {k: f.number(v, f'plant.params.{k}', positive=True) for k, v in params.items()}
    plant['params'] = params
    equations, n_inputs = _plant_equations(plant, model, f)
    nominal = make_model(model, params, equations=equations, n_inputs=n_inputs)
    y_initial = plant['y_initial']
    if not isinstance(y_initial, list):
        raise f.error('plant.y_initial', 'expected a list of samples y(0), y(-1), ...')
    if nominal.n_outputs == 1:
        f.numbers(y_initial, 'plant.y_initial')  # rejects '1.5' and true, which numpy takes
    try:
        rows = history_rows(y_initial, nominal.n_outputs)
    except (TypeError, ValueError) as err:
        raise f.error('plant.y_initial', f'expected numbers y(0), y(-1), ...: {err}') from err
    if not np.all(np.isfinite(rows)):
        raise f.error('plant.y_initial', 'must be finite')
    u_limits = tuple(f.numbers(plant['u_limits'], 'plant.u_limits', length=2))
    if u_limits[0] >= u_limits[1]:
        raise f.error('plant.u_limits', f'lower limit must be below upper, got {list(u_limits)}')
    output_limit = f.number(plant['output_limit'], 'plant.output_limit', positive=True)
    state_limit = f.number(plant['state_limit'], 'plant.state_limit', positive=True)
    if plant['output_range'] is None:
        # The simulated plant is held at |y| <= state_limit; noise may carry a measurement a
        # little past it, so a sensor reads nonsense only an order of magnitude beyond.
        output_range = (-10.0 * state_limit, 10.0 * state_limit)
    else:
        output_range = tuple(f.numbers(plant['output_range'], 'plant.output_range', length=2))
        if not output_range[0] < output_range[1]:
            raise f.error('plant.output_range', f'need low < high, got {list(output_range)}')
    uncertainty = tuple(f.numbers(plant['uncertainty'], 'plant.uncertainty'))
    if uncertainty and len(uncertainty) != nominal.n_outputs:
        raise f.error('plant.uncertainty', f'expected {nominal.n_outputs} bounds, one per output, '
                      f'got {len(uncertainty)}')
    if any(b < 0 for b in uncertainty):
        raise f.error('plant.uncertainty', 'bounds must be >= 0')

    if not isinstance(raw['failures'], list):
        raise f.error('failures', 'expected a list of failures')
    failures = []
    failure_defaults = {'name': None, 'T': None, 'profile': 'abrupt', 'alpha': 0.05,
                        'origin': None, 'expression': None, 'channel': 0,
                        'bank_model': None, 'load': None}
    motor = _motor_params(plant, model, f)
    for i, item in enumerate(raw['failures']):
        where = f'failures[{i}]'
        item = raw['failures'][i] = f.mapping(item, where, failure_defaults)
        if item['name'] is None:
            item['name'] = f'f{i + 1}'
        # a motor fails by its load (the dynamometer of chapter V), the other plants by f_i
        dynamics = 'load' if model == 'dc_motor' else 'expression'
        other = 'expression' if dynamics == 'load' else 'load'
        if item[other] is not None:
            raise f.error(f'{where}.{other}', f'a {model!r} plant takes {dynamics!r} failures'
                          + (' (the brake load, a fraction of the rated load over k)'
                             if dynamics == 'load' else ' (loads are for dc_motor plants)'))
        for required in ('T', dynamics):
            if item[required] is None:
                raise f.error(f'{where}.{required}', 'required')
        expression = f.expression(item[dynamics], f'{where}.{dynamics}',
                                  allow_signals=dynamics == 'expression')
        channel = f.integer(item['channel'], f'{where}.channel', low=0,
                            high=nominal.n_outputs - 1)
        for kind, width in (('y', nominal.n_outputs), ('u', nominal.n_inputs)):
            if expression.channels[kind] >= width:
                raise f.error(f'{where}.expression',
                              f'uses {kind}{expression.channels[kind] + 1} but the plant has '
                              f'{width} {"outputs" if kind == "y" else "inputs"}')
        profile = f.choice(item['profile'], f'{where}.profile', PROFILES)
        alpha = f.number(item['alpha'], f'{where}.alpha', nonnegative=True)
        if profile == 'incipient' and alpha == 0:
            raise f.error(f'{where}.alpha', 'an incipient failure needs alpha > 0 (it never acts '
                          'with 0)')
        origin = item['origin']
        if origin is not None:
            origin = f.integer(origin, f'{where}.origin', low=0)
        failures.append(FailureSpec(
            name=f.string(item['name'], f'{where}.name'),
            onset=f.integer(item['T'], f'{where}.T', low=0),
            profile=profile, alpha=alpha, expression=expression, channel=channel,
            origin=origin, bank_model='' if item['bank_model'] is None else f.string(
                item['bank_model'], f'{where}.bank_model'),
            kind='brake' if dynamics == 'load' else 'output'))

    sensor_faults = _sensor_faults(raw, f, nominal.n_outputs)
    noise = raw['noise'] = f.mapping(raw['noise'], 'noise',
                                     {'std': None, 'variance': None, 'bursts': []})
    if not isinstance(noise['bursts'], list):
        raise f.error('noise.bursts', 'expected a list of {from, to, amplitude}')
    bursts = []
    for i, item in enumerate(noise['bursts']):
        where = f'noise.bursts[{i}]'
        item = noise['bursts'][i] = f.mapping(item, where,
                                              {'from': None, 'to': None, 'amplitude': None})
        for key in ('from', 'to', 'amplitude'):
            if item[key] is None:
                raise f.error(f'{where}.{key}', 'required')
        start = f.integer(item['from'], f'{where}.from', low=0)
        end = f.integer(item['to'], f'{where}.to', low=start)
        bursts.append((start, end, f.number(item['amplitude'], f'{where}.amplitude',
                                            positive=True)))
    if noise['std'] is not None and noise['variance'] is not None:
        raise f.error('noise', 'give std or variance, not both')
    if noise['variance'] is not None:
        noise_std = math.sqrt(f.number(noise['variance'], 'noise.variance', nonnegative=True))
    else:
        noise_std = f.number(0.0 if noise['std'] is None else noise['std'], 'noise.std',
                             nonnegative=True)

    ref = raw['reference'] = f.mapping(raw['reference'], 'reference', DEFAULTS['reference'])
    if isinstance(ref['r'], list):  # one r(k) per output (the MIMO plant of 4.4.3)
        if len(ref['r']) != nominal.n_outputs:
            raise f.error('reference.r', f'expected {nominal.n_outputs} expressions, one per '
                          f'output, got {len(ref["r"])}')
        r_per_output = tuple(f.expression(e, f'reference.r[{i}]', allow_signals=False)
                             for i, e in enumerate(ref['r']))
        reference_r = r_per_output[0]
    else:
        r_per_output = ()
        reference_r = f.expression(ref['r'], 'reference.r', allow_signals=False)
    reference_a = tuple(f.numbers(ref['a'], 'reference.a'))
    reference_y_initial = f.numbers(ref['y_initial'], 'reference.y_initial')
    for i, r in enumerate(r_per_output or (reference_r,)):
        # r(k) is computed for the whole run by every node: a value it cannot take at some k
        # is an error of the file, found here rather than by each node at start-up.
        where = f'reference.r[{i}]' if r_per_output else 'reference.r'
        try:
            values = evaluate_series(r, range(steps + 1))
        except ExpressionError as err:
            raise f.error(where, str(err)) from err
        bad = next((k for k, v in enumerate(values) if not math.isfinite(v)), None)
        if bad is not None:
            raise f.error(where, f'r({bad}) = {values[bad]} is not finite')

    regulator = f.mapping(raw['regulator'], 'regulator', DEFAULTS['regulator'])
    raw['regulator'] = regulator
    law = f.choice(regulator['law'], 'regulator.law', LAWS)
    nominal_law = f.choice(regulator['nominal'], 'regulator.nominal', NOMINAL_LAWS)
    sliding_a = f.number(regulator['a'], 'regulator.a', positive=True)
    linear = model in LINEAR_IN_CONTROL
    nominal_model = f.string(regulator['nominal_model'], 'regulator.nominal_model')
    controller = regulator['nominal_controller']
    if nominal_law == 'nn':
        if controller is None:
            raise f.error('regulator.nominal_controller', "nominal 'nn' needs an NN controller "
                          'file or packaged name')
        f.string(controller, 'regulator.nominal_controller')
    elif controller is not None:
        raise f.error('regulator.nominal_controller', "used only with nominal: nn")
    if not linear and nominal_law != 'nn':
        raise f.error('regulator.nominal', f"a {model!r} plant is not linear in control: its "
                      "nominal controller must be 'nn' (an off-line NN controller)")
    if nominal_law == 'nn' and nominal_model == 'analytic':
        raise f.error('regulator.nominal_model', "nominal: nn needs an NN nominal model too "
                      '(the analytic F, G belong to the analytic controllers)')
    if not linear and nominal_model == 'analytic':
        raise f.error('regulator.nominal_model', f"a {model!r} plant needs an NN nominal model "
                      '(a file or packaged name); analytic F, G exist for linear-in-control '
                      'models only')
    if law in ('first', 'corrective') and (not linear or nominal_model != 'analytic'):
        raise f.error('regulator.law', f'{law!r} inverts the analytic F, G of a linear-in-control '
                      "model (case 1); use law 'search' with an NN nominal model")
    est = f.mapping(regulator['estimator'], 'regulator.estimator',
                    DEFAULTS['regulator']['estimator'])
    regulator['estimator'] = est
    if not isinstance(est['layers'], list) or len(est['layers']) < 2:
        raise f.error('regulator.estimator.layers', 'expected a list of at least two sizes')
    layers = tuple(f.integer(n, f'regulator.estimator.layers[{i}]', low=1, high=10_000)
                   for i, n in enumerate(est['layers']))
    if not isinstance(est['inputs'], list) or not est['inputs']:
        raise f.error('regulator.estimator.inputs', 'expected a non-empty list of expressions')
    n_controlled = len(nominal.controlled_outputs)
    # One list shared by every output's estimator, or one list per controlled output.
    per_output = all(isinstance(item, list) for item in est['inputs'])
    groups = est['inputs'] if per_output else [est['inputs']] * n_controlled
    if len(groups) != n_controlled:
        raise f.error('regulator.estimator.inputs', f'expected {n_controlled} lists, one per '
                      f'controlled output, got {len(groups)}')
    inputs = tuple(
        tuple(f.expression(e, 'regulator.estimator.inputs'
                           + (f'[{g}][{i}]' if per_output else f'[{i}]'))
              for i, e in enumerate(group)) for g, group in enumerate(groups))
    for g, group in enumerate(inputs):
        if len(group) != layers[0]:
            raise f.error('regulator.estimator.layers',
                          f'the first layer has {layers[0]} neurons but {len(group)} inputs '
                          'are named')
    if layers[-1] not in (1, n_controlled):
        raise f.error('regulator.estimator.layers', 'the output layer must have 1 neuron (one '
                      f'network per controlled output) or {n_controlled} (one shared network)')
    if layers[-1] > 1 and per_output:
        raise f.error('regulator.estimator.inputs', 'a shared network (several output neurons) '
                      'takes one list of inputs')
    if layers[-1] > 1:
        inputs = inputs[:1]
    for g, group in enumerate(inputs):
        for i, e in enumerate(group):
            for kind, width in (('y', nominal.n_outputs), ('u', nominal.n_inputs)):
                if e.channels[kind] >= width:
                    where = f'[{g}][{i}]' if per_output else f'[{i}]'
                    raise f.error(f'regulator.estimator.inputs{where}',
                                  f'uses {kind}{e.channels[kind] + 1} but the plant has {width}')
            if e.min_lag['u'] == 0 and law in ('first', 'corrective'):
                where = f'[{g}][{i}]' if per_output else f'[{i}]'
                raise f.error(f'regulator.estimator.inputs{where}',
                              'u(k) is not known when u(k) is computed; only the gradient search '
                              "(law 'search') takes u(k) as an input; use u(k-1) or older")
    estimator_type = f.choice(est['type'], 'regulator.estimator.type', ESTIMATOR_TYPES)
    window = f.integer(est['window'], 'regulator.estimator.window', low=1, high=100_000)
    warmup = (window if estimator_type == 'lmbr' else 0) if est['warmup'] is None else \
        f.integer(est['warmup'], 'regulator.estimator.warmup', low=0, high=1_000_000)
    if estimator_type == 'lmbr' and len(layers) != 3:
        raise f.error('regulator.estimator.layers', 'the LM estimator has one hidden layer, '
                      f'e.g. [3, 3, 1]; got {list(layers)}')
    if estimator_type == 'lmbr' and est['activation'] != 'tanh':
        raise f.error('regulator.estimator.activation', "the LM estimator uses 'tanh'")
    estimator = EstimatorSpec(
        layers=layers, inputs=inputs,
        learning_rate=f.number(est['learning_rate'], 'regulator.estimator.learning_rate',
                               positive=True),
        steps_per_sample=f.integer(est['steps_per_sample'],
                                   'regulator.estimator.steps_per_sample', low=1, high=1000),
        activation=f.choice(est['activation'], 'regulator.estimator.activation', ACTIVATIONS),
        type=estimator_type, window=window,
        max_iterations=f.integer(est['max_iterations'], 'regulator.estimator.max_iterations',
                                 low=1, high=1000),
        regularization=f.boolean(est['regularization'], 'regulator.estimator.regularization'),
        warmup=warmup,
        min_gradient=f.number(est['min_gradient'], 'regulator.estimator.min_gradient',
                              nonnegative=True),
        objective_tolerance=f.number(est['objective_tolerance'],
                                     'regulator.estimator.objective_tolerance',
                                     nonnegative=True),
        damping=f.choice(est['damping'], 'regulator.estimator.damping',
                         ('matlab', 'gain_ratio', 'scaled_gain_ratio')),
        initial_beta=f.choice(est['initial_beta'], 'regulator.estimator.initial_beta',
                              ('scale_free', 'trainbr')),
        challenge_collapsed=f.boolean(est['challenge_collapsed'],
                                      'regulator.estimator.challenge_collapsed'),
        target_average=f.integer(est['target_average'], 'regulator.estimator.target_average',
                                 low=1, high=100_000),
        divergence_steps=0 if est['divergence_steps'] is None else f.integer(
            est['divergence_steps'], 'regulator.estimator.divergence_steps', low=1,
            high=10_000_000))
    if estimator.target_average > 1 and estimator_type != 'backprop':
        raise f.error('regulator.estimator.target_average', 'block-averaged targets are for '
                      "the back-propagation estimator (chapter V); the LM window averages "
                      'already')
    if est['warmup'] is None:
        est['warmup'] = warmup
    sea = regulator['search'] = f.mapping(regulator['search'], 'regulator.search',
                                          DEFAULTS['regulator']['search'])
    rate_min = f.number(sea['rate_min'], 'regulator.search.rate_min', positive=True)
    rate_max = f.number(sea['rate_max'], 'regulator.search.rate_max', positive=True)
    if rate_min > rate_max:
        raise f.error('regulator.search.rate_min', f'must be <= rate_max ({rate_max:g})')
    increase = f.number(sea['increase'], 'regulator.search.increase', positive=True)
    if not 1.0 < increase < 2.0:
        raise f.error('regulator.search.increase', f'g must satisfy 1 < g < 2 (section 3.1.1), '
                      f'got {increase:g}')
    decrease = f.number(sea['decrease'], 'regulator.search.decrease', positive=True)
    if not decrease < 1.0:
        raise f.error('regulator.search.decrease', f'q must satisfy 0 < q < 1 (section 3.1.1), '
                      f'got {decrease:g}')
    search = SearchSpec(
        learning_rate=f.number(sea['learning_rate'], 'regulator.search.learning_rate',
                               positive=True),
        rate_min=rate_min, rate_max=rate_max, increase=increase, decrease=decrease,
        max_iterations=f.integer(sea['max_iterations'], 'regulator.search.max_iterations',
                                 low=0, high=100_000),
        u_tolerance=f.number(sea['u_tolerance'], 'regulator.search.u_tolerance',
                             nonnegative=True),
        start=f.choice(sea['start'], 'regulator.search.start', SEARCH_STARTS))
    emg = regulator['emergency'] = f.mapping(regulator['emergency'], 'regulator.emergency',
                                             DEFAULTS['regulator']['emergency'])
    surface_bound = f.number(emg['surface_bound'], 'regulator.emergency.surface_bound',
                             positive=True)
    saturation_steps = f.integer(emg['saturation_steps'], 'regulator.emergency.saturation_steps',
                                 low=1, high=10_000_000)
    cor = f.mapping(regulator['corrective'], 'regulator.corrective',
                    DEFAULTS['regulator']['corrective'])
    regulator['corrective'] = cor
    d_range = tuple(f.numbers(cor['d_range'], 'regulator.corrective.d_range', length=2))
    if not 0 < d_range[0] < d_range[1]:
        raise f.error('regulator.corrective.d_range', f'need 0 < low < high, got {list(d_range)}')
    corrective = CorrectiveSpec(
        eta0=f.number(cor['eta0'], 'regulator.corrective.eta0', nonnegative=True),
        epsilon=f.number(cor['epsilon'], 'regulator.corrective.epsilon', positive=True),
        delta=f.number(cor['delta'], 'regulator.corrective.delta', positive=True),
        window=f.integer(cor['window'], 'regulator.corrective.window', low=1, high=100_000),
        d_estimate=f.choice(cor['d_estimate'], 'regulator.corrective.d_estimate', D_ESTIMATES),
        d_range=d_range,
        eta0_from_output=f.boolean(cor['eta0_from_output'],
                                   'regulator.corrective.eta0_from_output'))

    supervisor = _supervisor(regulator, f)

    det = raw['detector'] = f.mapping(raw['detector'], 'detector', DEFAULTS['detector'])
    detector_type = f.choice(det['type'], 'detector.type', DETECTORS)
    window = f.integer(det['window'], 'detector.window', low=1, high=100_000)
    threshold = f.number(det['threshold'], 'detector.threshold', positive=True)
    every = f.integer(det['evaluate_every'], 'detector.evaluate_every', low=1, high=100_000)
    forced = -1 if det['forced_alarm_step'] is None else f.integer(
        det['forced_alarm_step'], 'detector.forced_alarm_step', low=0)
    detector_start = f.integer(det['start_step'], 'detector.start_step', low=0,
                               high=MAX_STEPS)

    diagnosis = _diagnosis(raw, f, path, nominal)
    known = {e.name for e in diagnosis.bank}
    for i, failure in enumerate(failures):
        if failure.bank_model and diagnosis.bank and failure.bank_model not in known:
            raise f.error(f'failures[{i}].bank_model', f'{failure.bank_model!r} is not in the '
                          f'bank ({", ".join(sorted(known))})')
    if detector_type.endswith('_abs') and nominal.n_outputs != 1:
        raise f.error('detector.type', 'the absolute-value detectors (chapter V) are SISO')
    if diagnosis.enabled and detector_type != 'residual_mse':
        raise f.error('detector.type', "the diagnosis compares y - ny: it needs the "
                      "'residual_mse' detector (6.1)")

    dt = float(params.get('dt', 0.01))
    period = dt if raw['period'] is None else f.number(raw['period'], 'period', positive=True)
    raw['name'] = name
    raw['period'] = period
    return Scenario(
        name=name, path=path, steps=steps, seed=seed, mode=mode, period=period,
        plant_model=model, plant_params=params, y_initial=y_initial, u_limits=u_limits,
        output_limit=output_limit, state_limit=state_limit, uncertainty=uncertainty,
        failures=tuple(failures),
        noise_std=noise_std, noise_bursts=tuple(bursts),
        reference_r=reference_r, reference_a=reference_a,
        reference_y_initial=reference_y_initial, law=law, nominal_law=nominal_law,
        nominal_model=nominal_model, nominal_controller=controller or '', search=search,
        plant_equations=equations, plant_inputs=n_inputs, reference_r_per_output=r_per_output,
        sliding_a=sliding_a,
        emergency_surface_bound=surface_bound, emergency_saturation_steps=saturation_steps,
        estimator=estimator, corrective=corrective, detector_type=detector_type,
        detector_window=window, detector_threshold=threshold, detector_every=every,
        forced_alarm_step=forced, detector_start_step=detector_start, diagnosis=diagnosis,
        supervisor=supervisor, motor=motor,
        output_range=output_range,
        sensor_faults=sensor_faults, raw=raw)


def _supervisor(regulator: dict, f: _Fields) -> SupervisorSpec:
    """``regulator.supervisor``: the estimator's restart rules (see SupervisorSpec)."""
    sup = regulator['supervisor'] = f.mapping(regulator['supervisor'], 'regulator.supervisor',
                                              DEFAULTS['regulator']['supervisor'])
    where = 'regulator.supervisor.'
    return SupervisorSpec(
        innovation_factor=f.number(sup['innovation_factor'], where + 'innovation_factor',
                                   nonnegative=True),
        innovation_steps=f.integer(sup['innovation_steps'], where + 'innovation_steps', low=1,
                                   high=100_000),
        innovation_memory=f.integer(sup['innovation_memory'], where + 'innovation_memory',
                                    low=1, high=10_000_000),
        settle_samples=f.integer(sup['settle_samples'], where + 'settle_samples', low=1,
                                 high=100_000),
        restart_fits=f.integer(sup['restart_fits'], where + 'restart_fits', low=1, high=1000),
        max_restarts=f.integer(sup['max_restarts'], where + 'max_restarts', low=0,
                               high=1_000_000))


def _sensor_faults(raw: dict, f: _Fields, n_outputs: int) -> tuple:
    """The injected bad measurements of ``sensor_faults:`` (see :mod:`fda_plant.sensors`)."""
    if not isinstance(raw['sensor_faults'], list):
        raise f.error('sensor_faults', 'expected a list of {step, duration, kind, value, '
                      'channel}')
    faults = []
    for i, item in enumerate(raw['sensor_faults']):
        where = f'sensor_faults[{i}]'
        item = raw['sensor_faults'][i] = f.mapping(
            item, where, {'step': None, 'duration': 1, 'kind': None, 'value': None,
                          'channel': None})
        for key in ('step', 'kind'):
            if item[key] is None:
                raise f.error(f'{where}.{key}', 'required')
        kind = f.choice(item['kind'], f'{where}.kind', SENSOR_FAULT_KINDS)
        if (kind == 'value') != (item['value'] is not None):
            raise f.error(f'{where}.value', "required with kind 'value', and only with it")
        channel = -1 if item['channel'] is None else f.integer(
            item['channel'], f'{where}.channel', low=0, high=n_outputs - 1)
        faults.append(SensorFault.make(
            step=f.integer(item['step'], f'{where}.step', low=0),
            duration=f.integer(item['duration'], f'{where}.duration', low=1),
            kind=kind, channel=channel,
            value=None if item['value'] is None else f.number(item['value'], f'{where}.value')))
    return tuple(faults)


def _diagnosis(raw: dict, f: _Fields, path: str, nominal) -> DiagnosisSpec:
    diag = raw['diagnosis'] = f.mapping(raw['diagnosis'], 'diagnosis', DEFAULTS['diagnosis'])
    enabled = f.boolean(diag['enabled'], 'diagnosis.enabled')
    use_bank = f.boolean(diag['use_bank'], 'diagnosis.use_bank')
    window = f.integer(diag['window'], 'diagnosis.window', low=1, high=100_000)
    threshold = f.number(diag['threshold'], 'diagnosis.threshold', positive=True)
    confirm = f.integer(diag['confirm_windows'], 'diagnosis.confirm_windows', low=1, high=1000)
    bank, bank_path = (), ''
    if diag['bank'] is not None:
        name = f.string(diag['bank'], 'diagnosis.bank')
        bank_file = pathlib.Path(name)
        if not bank_file.is_absolute():  # relative to the scenario file
            bank_file = pathlib.Path(path).resolve().parent / bank_file
        bank_path = str(bank_file)
        diag['bank'] = bank_path  # the dumped scenario must find it from the run folder too
        if not bank_file.is_file():
            raise f.error('diagnosis.bank', f'no bank file {bank_path}')
        bank = load_bank(bank_file, n_outputs=nominal.n_outputs,
                         n_inputs=nominal.n_inputs, default_threshold=threshold)
    if enabled and diag['bank'] is None and use_bank:
        raise f.error('diagnosis.bank', 'the diagnosis needs a bank file (or use_bank: false '
                      'for the all-unanticipated baseline)')
    return DiagnosisSpec(enabled=enabled, bank_path=bank_path, bank=bank, use_bank=use_bank,
                         window=window, threshold=threshold, confirm_windows=confirm)


def load_bank(path: str | pathlib.Path, *, n_outputs: int = 1, n_inputs: int = 1,
              default_threshold: float = 5e-6) -> tuple:
    """Read and validate the post-failure bank file ``path`` (YAML: ``bank: [entries]``);
    errors name the bank file and the field."""
    path = pathlib.Path(path)
    raw = _parse_yaml(_read_text(path, ' the bank file'), str(path))
    f = _Fields(str(path))
    raw = f.mapping(raw, '', {'bank': None, 'description': ''})
    items = raw['bank']
    if not isinstance(items, list) or not items:
        raise f.error('bank', 'expected a non-empty list of post-failure models')
    entries, names = [], set()
    for i, item in enumerate(items):
        where = f'bank[{i}]'
        item = f.mapping(item, where, BANK_ENTRY_DEFAULTS)
        name = f.string(item['name'] if item['name'] is not None else f'post_failure_{i + 1}',
                        f'{where}.name')
        if name in names:
            raise f.error(f'{where}.name', f'duplicate name {name!r}')
        names.add(name)
        has_expr, has_model = item['signature'] is not None, item['signature_model'] is not None
        if has_expr == has_model:
            raise f.error(f'{where}.signature', 'give either signature (an expression) or '
                          'signature_model (an NN post-failure model), not both')
        signature = None
        if has_expr:
            signature = f.expression(item['signature'], f'{where}.signature')
            for kind, width in (('y', n_outputs), ('u', n_inputs)):
                if signature.channels[kind] >= width:
                    used = f'{kind}{signature.channels[kind] + 1}'
                    raise f.error(f'{where}.signature', f'uses {used} but the plant has {width}')
        model = f.string(item['signature_model'], f'{where}.signature_model') if has_model \
            else ''
        threshold = default_threshold if item['threshold'] is None else f.number(
            item['threshold'], f'{where}.threshold', positive=True)
        action = f.choice(item['action'], f'{where}.action', ACTIONS)
        controller = ''
        if action == 'controller':
            if item['action_controller'] is None:
                raise f.error(f'{where}.action_controller', "action 'controller' needs an NN "
                              'post-failure controller')
            controller = f.string(item['action_controller'], f'{where}.action_controller')
        elif item['action_controller'] is not None:
            raise f.error(f'{where}.action_controller', "only with action: controller")
        if action == 'compensate' and signature is not None and signature.min_lag['u'] == 0:
            raise f.error(f'{where}.action', 'compensate needs a signature free of u(k); give '
                          'an NN controller (action: controller)')
        if action == 'compensate' and signature is None:
            raise f.error(f'{where}.action', 'compensate needs an expression signature; give an '
                          'NN controller (action: controller) with an NN signature')
        entries.append(BankEntry(name=name, signature=signature, signature_model=model,
                                 threshold=threshold, action=action, action_controller=controller))
    return tuple(entries)


def _motor_params(plant: dict, model: str, f: _Fields) -> dict:
    """The DcMotorParams overrides of ``plant.motor`` (a dc_motor plant only), validated."""
    import dataclasses

    from .motor import VELOCITY_SOURCES, DcMotorParams
    if model != 'dc_motor':
        if plant['motor'] is not None:
            raise f.error('plant.motor', "only a 'dc_motor' plant takes motor constants")
        return {}
    # the sampling period is plant.params.dt and the noise noise.std: one place each
    allowed = {fl.name: fl.default for fl in dataclasses.fields(DcMotorParams)
               if fl.name not in ('dt', 'noise_std_rpm')}
    values = plant['motor'] = f.mapping(plant['motor'], 'plant.motor', allowed)
    out = {}
    for key, value in values.items():
        name = f'plant.motor.{key}'
        if key in ('encoder_counts', 'substeps'):
            out[key] = f.integer(value, name, low=0 if key == 'substeps' else 1,
                                 high=1_000_000)
        elif key == 'velocity':
            out[key] = f.choice(value, name, VELOCITY_SOURCES)
        elif key in ('f', 'velocity_resolution_rpm'):
            out[key] = f.number(value, name, nonnegative=True)
        else:
            out[key] = f.number(value, name, positive=True)
    try:
        DcMotorParams(**out)
    except ValueError as err:
        raise f.error('plant.motor', str(err)) from err
    return out


def _model_defaults(model: str) -> dict:
    import dataclasses
    return {fl.name: fl.default for fl in dataclasses.fields(MODELS[model])
            if fl.init and fl.name not in ('equations', 'n_inputs')}


def _plant_equations(plant: dict, model: str, f: _Fields) -> tuple:
    """The compiled nominal equations and input count of an 'expression' plant."""
    if model != 'expression':
        for key in ('equations', 'inputs'):
            if plant[key] is not None:
                raise f.error(f'plant.{key}', "only an 'expression' plant takes equations")
        return (), 1
    items = plant['equations']
    if not isinstance(items, list) or not items:
        raise f.error('plant.equations', 'expected a list of expressions, one per output, e.g. '
                      "['0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 20*u(k)']")
    equations = tuple(f.expression(e, f'plant.equations[{i}]') for i, e in enumerate(items))
    used = 1 + max(e.channels['u'] for e in equations)
    n_inputs = used if plant['inputs'] is None else f.integer(plant['inputs'], 'plant.inputs',
                                                              low=max(used, 1), high=64)
    for i, e in enumerate(equations):
        if e.channels['y'] >= len(equations):
            raise f.error(f'plant.equations[{i}]', f'uses y{e.channels["y"] + 1} but the plant '
                          f'has {len(equations)} outputs')
    return equations, max(n_inputs, 1)


def dump_scenario(scenario: Scenario) -> str:
    """YAML text of the resolved scenario (defaults and overrides applied)."""
    return yaml.safe_dump(scenario.raw, sort_keys=False)


def load_params_file(path: str | pathlib.Path) -> dict:
    """A params file for ``scripts/run.sh --params``: a YAML mapping of dotted scenario fields
    to scalars, e.g. ``{detector.threshold: 7.0e-05, diagnosis.window: 10}``.

    Raises
    ------
    fda_core.errors.FdaError
        One line naming the file: unreadable, not YAML, not such a mapping, an unknown field.
    """
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise FdaError(f'{path}: cannot read the params file: '
                       f'{getattr(err, "strerror", None) or err}') from err
    try:
        data = yaml.load(text, Loader=StrictLoader)  # noqa: S506 (a SafeLoader subclass)
    except (yaml.YAMLError, ValueError, RecursionError) as err:
        raise FdaError(f'{path}: not valid YAML: '
                       f'{" ".join(str(getattr(err, "problem", err)).split())}') from err
    if data is None:
        raise FdaError(f'{path}: empty file; a params file is a mapping of dotted scenario '
                       'fields to values, e.g. "detector.threshold: 7.0e-05"')
    if not isinstance(data, dict):
        raise FdaError(f'{path}: a params file is a mapping of dotted scenario fields to '
                       f'values, e.g. "detector.threshold: 7.0e-05"')
    for key, value in data.items():
        if not isinstance(key, str) or not _known_field(key, DEFAULTS):
            raise FdaError(f'{path}: {key!r} is not a scenario field')
        if not isinstance(value, (bool, int, float, str, type(None))):
            raise FdaError(f'{path}: {key}: expected a single value, got {type(value).__name__}')
    return dict(data)


def _known_field(dotted: str, defaults: dict) -> bool:
    node = defaults
    for part in dotted.split('.'):
        if not isinstance(node, dict):
            return False
        if not node:            # a free-form mapping such as plant.params
            return bool(part)
        if part not in node:
            return False
        node = node[part]
    return not isinstance(node, dict) or not node
