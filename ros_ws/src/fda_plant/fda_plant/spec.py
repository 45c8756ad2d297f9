"""The scenario blocks the plant consumes: ``plant``, ``failures``, ``sensor_faults``,
``noise``, ``reference`` and ``hardware`` (what stands for the plant in hardware mode), each
a typed spec with its defaults stated once, read from the resolved mapping with errors that
name the file and the dotted field (docs/scenarios.md).

:class:`PlantSetup` is what the plant node and the plant's core run on; the detector and the
regulator read the plant and reference specs too (the model, its widths, y_d(k)).
"""
from __future__ import annotations

import dataclasses
import math
import pathlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from fda_core.config import Fields, RunSpec, scenario_mapping
from fda_core.errors import ExpressionError
from fda_core.expr import Expression, evaluate_series
from fda_core.models import MODELS, history_rows, make_model

from .motor import VELOCITY_SOURCES, DcMotorParams
from .profiles import PROFILES, FailureProfile
from .sensors import KINDS as SENSOR_FAULT_KINDS
from .sensors import SensorFault

PLANT_DEFAULTS: dict[str, Any] = {
    'model': 'narma', 'params': {}, 'equations': None, 'inputs': None, 'y_initial': [],
    'u_limits': [-1e6, 1e6], 'output_limit': 10.0, 'state_limit': 1e6, 'output_range': None,
    'uncertainty': [], 'motor': None}
FAILURE_DEFAULTS: dict[str, Any] = {
    'name': None, 'T': None, 'profile': 'abrupt', 'alpha': 0.05, 'origin': None,
    'expression': None, 'channel': 0, 'bank_model': None, 'load': None}
SENSOR_FAULT_DEFAULTS: dict[str, Any] = {'step': None, 'duration': 1, 'kind': None,
                                         'value': None, 'channel': None}
NOISE_DEFAULTS: dict[str, Any] = {'std': None, 'variance': None, 'bursts': []}
BURST_DEFAULTS: dict[str, Any] = {'from': None, 'to': None, 'amplitude': None}
HARDWARE_DEFAULTS: dict[str, Any] = {'bridge': None, 'driver': None, 'driver_params': {}}
# the simulated ros2_control drivers run.sh --hardware starts in front of the bridge
DRIVERS = ('dc_motor', 'pendulum')
REFERENCE_DEFAULTS: dict[str, Any] = {'r': '0.2*sin(k*pi/100)', 'a': [0.6, 0.2],
                                      'y_initial': []}


@dataclass(frozen=True)
class PlantSpec:
    """The simulated (or bridged) plant: its nominal model, limits and initial state."""

    model: str              # a name of fda_core.models.MODELS
    params: dict            # the model's constants (plant units; dt in s)
    equations: tuple        # compiled nominal equations of an 'expression' plant
    n_inputs: int           # inputs of an 'expression' plant (1 otherwise)
    y_initial: list         # y(0), y(-1), ... (plant units)
    u_limits: tuple         # actuator limits (low, high) of every input
    output_limit: float     # |y| bound for 'bounded' (plant units)
    state_limit: float      # a diverging simulation is held at |y| <= state_limit
    output_range: tuple     # a healthy sensor's range of y (plant units)
    uncertainty: tuple      # uniform modeling-uncertainty bounds on each state derivative (4.8)
    motor: dict             # DcMotorParams overrides of a dc_motor plant

    @property
    def dt(self) -> float:
        """The sampling period (s)."""
        return float(self.params.get('dt', 0.01))

    def make_model(self):
        """The nominal plant model (see :mod:`fda_core.models`)."""
        return make_model(self.model, self.params, equations=self.equations,
                          n_inputs=self.n_inputs)

    @classmethod
    def from_mapping(cls, raw: dict, f: Fields) -> 'PlantSpec':
        """From the scenario mapping ``raw``; its resolved ``plant`` block goes back in."""
        plant = raw['plant'] = f.mapping(raw.get('plant'), 'plant', PLANT_DEFAULTS)
        model = f.choice(plant['model'], 'plant.model', tuple(MODELS))
        params = f.mapping(plant['params'], 'plant.params', _model_defaults(model))
        signed = getattr(MODELS[model], 'signed_params', ())
        params = {k: f.number(v, f'plant.params.{k}', positive=k not in signed)
                  for k, v in params.items()}
        plant['params'] = params
        equations, n_inputs = _plant_equations(plant, model, f)
        try:
            nominal = make_model(model, params, equations=equations, n_inputs=n_inputs)
        except ValueError as err:      # a model's own check (an arx b of 0)
            raise f.error('plant.params', str(err)) from err
        y_initial = _y_initial(plant['y_initial'], nominal.n_outputs, f)
        u_limits = tuple(f.numbers(plant['u_limits'], 'plant.u_limits', length=2))
        if u_limits[0] >= u_limits[1]:
            raise f.error('plant.u_limits', f'lower limit must be below upper, got '
                          f'{list(u_limits)}')
        output_limit = f.number(plant['output_limit'], 'plant.output_limit', positive=True)
        state_limit = f.number(plant['state_limit'], 'plant.state_limit', positive=True)
        return cls(model=model, params=params, equations=equations, n_inputs=n_inputs,
                   y_initial=y_initial, u_limits=u_limits, output_limit=output_limit,
                   state_limit=state_limit,
                   output_range=_output_range(plant['output_range'], state_limit, f),
                   uncertainty=_uncertainty(plant['uncertainty'], nominal.n_outputs, f),
                   motor=_motor_params(plant, model, f))


def _y_initial(y_initial: Any, n_outputs: int, f: Fields) -> list:
    if not isinstance(y_initial, list):
        raise f.error('plant.y_initial', 'expected a list of samples y(0), y(-1), ...')
    if n_outputs == 1:
        f.numbers(y_initial, 'plant.y_initial')  # rejects '1.5' and true, which numpy takes
    try:
        rows = history_rows(y_initial, n_outputs)
    except (TypeError, ValueError) as err:
        raise f.error('plant.y_initial', f'expected numbers y(0), y(-1), ...: {err}') from err
    if not np.all(np.isfinite(rows)):
        raise f.error('plant.y_initial', 'must be finite')
    return y_initial


def _output_range(value: Any, state_limit: float, f: Fields) -> tuple:
    if value is None:
        # The simulated plant is held at |y| <= state_limit; noise may carry a measurement a
        # little past it, so a sensor reads nonsense only an order of magnitude beyond.
        return (-10.0 * state_limit, 10.0 * state_limit)
    output_range = tuple(f.numbers(value, 'plant.output_range', length=2))
    if not output_range[0] < output_range[1]:
        raise f.error('plant.output_range', f'need low < high, got {list(output_range)}')
    return output_range


def _uncertainty(value: Any, n_outputs: int, f: Fields) -> tuple:
    uncertainty = tuple(f.numbers(value, 'plant.uncertainty'))
    if uncertainty and len(uncertainty) != n_outputs:
        raise f.error('plant.uncertainty', f'expected {n_outputs} bounds, one per output, '
                      f'got {len(uncertainty)}')
    if any(b < 0 for b in uncertainty):
        raise f.error('plant.uncertainty', 'bounds must be >= 0')
    return uncertainty


def _motor_params(plant: dict, model: str, f: Fields) -> dict:
    """The DcMotorParams overrides of ``plant.motor`` (a dc_motor plant only), validated."""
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
    return {fl.name: fl.default for fl in dataclasses.fields(MODELS[model])
            if fl.init and fl.name not in ('equations', 'n_inputs')}


def _plant_equations(plant: dict, model: str, f: Fields) -> tuple:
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


@dataclass(frozen=True)
class FailureSpec:
    """One injected failure: f_i added to the output from its onset T, at its time profile."""

    name: str
    onset: int             # T (samples)
    profile: str           # 'abrupt' | 'incipient'
    alpha: float           # incipient rate (1/sample)
    expression: Expression  # f_i(y(k), ..., u(k), ..., k)
    channel: int           # output index the failure adds to
    origin: int | None     # incipient exponential counted from here (None: T)
    bank_model: str        # the post-failure bank model this failure is (ground truth), or ''
    kind: str              # 'output': f_i added to y (4.5); 'brake': a dynamometer load whose
    #                        fraction of the rated load is ``expression`` (a dc_motor plant)

    def time_profile(self) -> FailureProfile:
        return FailureProfile(self.profile, self.onset, self.alpha, self.origin)


def failures_from_mapping(raw: dict, f: Fields, plant: PlantSpec, nominal) -> tuple:
    """The ``failures`` list of ``raw`` (resolved in place); ``nominal``: the plant's model."""
    items = f.items(raw.setdefault('failures', []), 'failures', 'failures')
    failures = []
    for i, item in enumerate(items):
        item = items[i] = f.mapping(item, f'failures[{i}]', FAILURE_DEFAULTS)
        if item['name'] is None:
            item['name'] = f'f{i + 1}'
        failures.append(_failure(item, f, f'failures[{i}]', plant.model, nominal))
    return tuple(failures)


def _failure(item: dict, f: Fields, where: str, model: str, nominal) -> FailureSpec:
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
    channel = f.integer(item['channel'], f'{where}.channel', low=0, high=nominal.n_outputs - 1)
    f.channels(expression, f'{where}.expression', n_outputs=nominal.n_outputs,
               n_inputs=nominal.n_inputs, what='widths')
    profile = f.choice(item['profile'], f'{where}.profile', PROFILES)
    alpha = f.number(item['alpha'], f'{where}.alpha', nonnegative=True)
    if profile == 'incipient' and alpha == 0:
        raise f.error(f'{where}.alpha', 'an incipient failure needs alpha > 0 (it never acts '
                      'with 0)')
    origin = item['origin']
    if origin is not None:
        origin = f.integer(origin, f'{where}.origin', low=0)
    return FailureSpec(
        name=f.string(item['name'], f'{where}.name'),
        onset=f.integer(item['T'], f'{where}.T', low=0),
        profile=profile, alpha=alpha, expression=expression, channel=channel, origin=origin,
        bank_model='' if item['bank_model'] is None else f.string(item['bank_model'],
                                                                  f'{where}.bank_model'),
        kind='brake' if dynamics == 'load' else 'output')


def sensor_faults_from_mapping(raw: dict, f: Fields, n_outputs: int) -> tuple:
    """The injected bad measurements of ``sensor_faults:`` (see :mod:`fda_plant.sensors`)."""
    items = f.items(raw.setdefault('sensor_faults', []), 'sensor_faults',
                    '{step, duration, kind, value, channel}')
    faults = []
    for i, item in enumerate(items):
        where = f'sensor_faults[{i}]'
        item = items[i] = f.mapping(item, where, SENSOR_FAULT_DEFAULTS)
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


@dataclass(frozen=True)
class NoiseSpec:
    """Measurement noise: white Gaussian of standard deviation ``std`` on every sample, and
    uniform bursts."""

    std: float      # plant units
    bursts: tuple   # (from, to, amplitude): uniform noise on y(from) ... y(to)

    @classmethod
    def from_mapping(cls, raw: dict, f: Fields) -> 'NoiseSpec':
        noise = raw['noise'] = f.mapping(raw.get('noise'), 'noise', NOISE_DEFAULTS)
        bursts = []
        for i, item in enumerate(f.items(noise['bursts'], 'noise.bursts',
                                         '{from, to, amplitude}')):
            where = f'noise.bursts[{i}]'
            item = noise['bursts'][i] = f.mapping(item, where, BURST_DEFAULTS)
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
            std = math.sqrt(f.number(noise['variance'], 'noise.variance', nonnegative=True))
        else:
            std = noise['std'] = f.number(0.0 if noise['std'] is None else noise['std'],
                                          'noise.std', nonnegative=True)
        return cls(std=std, bursts=tuple(bursts))


@dataclass(frozen=True)
class ReferenceSpec:
    """The reference model: y_d(k) filtered from r(k) (4.2), one r(k) per output or one for
    all."""

    r: Expression             # r(k) (the first output's, with one per output)
    r_per_output: tuple       # one r(k) per output, when the file gives a list
    a: tuple                  # the reference model's coefficients
    y_initial: list           # y_d(0), y_d(-1), ...

    @classmethod
    def from_mapping(cls, raw: dict, f: Fields, *, n_outputs: int,
                     steps: int) -> 'ReferenceSpec':
        ref = raw['reference'] = f.mapping(raw.get('reference'), 'reference', REFERENCE_DEFAULTS)
        if isinstance(ref['r'], list):  # one r(k) per output (the MIMO plant of 4.4.3)
            if len(ref['r']) != n_outputs:
                raise f.error('reference.r', f'expected {n_outputs} expressions, one per '
                              f'output, got {len(ref["r"])}')
            r_per_output = tuple(f.expression(e, f'reference.r[{i}]', allow_signals=False)
                                 for i, e in enumerate(ref['r']))
            r = r_per_output[0]
        else:
            r_per_output = ()
            r = f.expression(ref['r'], 'reference.r', allow_signals=False)
        spec = cls(r=r, r_per_output=r_per_output, a=tuple(f.numbers(ref['a'], 'reference.a')),
                   y_initial=f.numbers(ref['y_initial'], 'reference.y_initial'))
        spec.check_finite(f, steps)
        return spec

    def check_finite(self, f: Fields, steps: int) -> None:
        """r(k) is computed for the whole run by every node: a value it cannot take at some k
        is an error of the file, found here rather than by each node at start-up."""
        for i, r in enumerate(self.r_per_output or (self.r,)):
            where = f'reference.r[{i}]' if self.r_per_output else 'reference.r'
            try:
                values = evaluate_series(r, range(steps + 1))
            except ExpressionError as err:
                raise f.error(where, str(err)) from err
            bad = next((k for k, v in enumerate(values) if not math.isfinite(v)), None)
            if bad is not None:
                raise f.error(where, f'r({bad}) = {values[bad]} is not finite')


@dataclass(frozen=True)
class HardwareSpec:
    """The ``hardware`` block: what stands where the plant stands in hardware mode
    (``scripts/run.sh --hardware``).

    Attributes
    ----------
    bridge : str
        Absolute path of the bridge params file (:func:`fda_plant.bridge_channels.
        read_bridge_file`); the scenario gives it relative to its own folder. Empty: the motor
        bridge of chapter V, configured from the dc_motor plant block.
    driver : str
        The simulated driver started unless ``--no-driver``: one of :data:`DRIVERS`.
    driver_params : dict
        ROS parameters of that driver (the pendulum's constants and failure schedule,
        :mod:`fda_plant.pendulum_driver_node`).
    """

    bridge: str = ''
    driver: str = 'dc_motor'
    driver_params: dict = field(default_factory=dict)
    file: Any = field(default=None, compare=False, repr=False)   # the BridgeFile read

    @property
    def available(self) -> bool:
        """A bridge to run against: a bridge file, or the motor's own bridge."""
        return bool(self.bridge) or self.driver == 'dc_motor'

    @classmethod
    def from_mapping(cls, raw: dict, f: Fields, *, plant: PlantSpec) -> 'HardwareSpec':
        """From the scenario mapping ``raw``; the resolved block (absolute bridge path) goes
        back in."""
        block = raw['hardware'] = f.mapping(raw.get('hardware'), 'hardware', HARDWARE_DEFAULTS)
        bridge, file = '', None
        if block['bridge'] is not None:
            bridge, file = _bridge_file(block['bridge'], f)
            block['bridge'] = bridge
        driver = block['driver']
        if driver is None:     # a dc_motor plant without a bridge file: the motor's driver
            driver = 'dc_motor' if plant.model == 'dc_motor' and not bridge else ''
        elif driver not in DRIVERS:
            raise f.error('hardware.driver', f'expected one of {", ".join(DRIVERS)}, got '
                          f'{driver!r}')
        if driver == 'dc_motor' and bridge:
            raise f.error('hardware.driver', 'the dc_motor driver goes with the motor bridge '
                          'of the plant block: drop hardware.bridge')
        return cls(bridge=bridge, driver=driver,
                   driver_params=_driver_params(block['driver_params'], driver, f), file=file)


def _bridge_file(value: Any, f: Fields) -> tuple:
    """The absolute path of ``hardware.bridge`` and the file read and checked
    (:class:`fda_plant.bridge_channels.BridgeFile`; its errors name that file)."""
    from .bridge_channels import read_bridge_file   # the bridge's own reader and its errors
    name = f.string(value, 'hardware.bridge')
    path = pathlib.Path(name)
    if not path.is_absolute():
        path = (pathlib.Path(f.path).resolve().parent / path).resolve()
    if not path.is_file():
        raise f.error('hardware.bridge', f'no bridge params file {path}')
    return str(path), read_bridge_file(str(path))


def _driver_params(value: Any, driver: str, f: Fields) -> dict:
    """``hardware.driver_params``, checked against the pendulum's own bounds."""
    params = f.part(value, 'hardware.driver_params')
    if not params:
        return {}
    if driver != 'pendulum':
        raise f.error('hardware.driver_params', 'only the pendulum driver takes parameters '
                      'here (the motor driver reads the scenario itself)')
    from .pendulum import FieldValueError, PendulumFailures, PendulumParams
    fields = {fl.name: cls for cls in (PendulumParams, PendulumFailures)
              for fl in dataclasses.fields(cls) if fl.name != 'dt'}
    out = {}
    for key, item in params.items():
        name = f'hardware.driver_params.{key}'
        if key == 'initial_angle':
            out[key] = f.number(item, name)
        elif key not in fields:
            raise f.error(name, f'unknown; one of initial_angle, {", ".join(fields)}')
        else:
            out[key] = (f.integer(item, name, low=1, high=100000) if key == 'substeps'
                        else f.number(item, name))
    for cls in (PendulumParams, PendulumFailures):
        try:
            cls(**{k: v for k, v in out.items() if fields.get(k) is cls})
        except FieldValueError as err:
            raise f.error(f'hardware.driver_params.{err.field}', err.reason) from err
    return out


@dataclass(frozen=True)
class ScenarioBase:
    """What every node's setup starts from, read from one scenario file: its mapping and field
    reader, the run (period resolved), the plant, its model and the reference."""

    raw: dict
    f: Fields
    run: RunSpec
    plant: PlantSpec
    model: object          # the plant's model (fda_core.models)
    reference: ReferenceSpec

    @classmethod
    def from_mapping(cls, raw: dict, f: Fields) -> 'ScenarioBase':
        """The base of the (defaults-merged) scenario mapping ``raw``; the run's resolved
        period is written back into ``raw``."""
        run = RunSpec.from_mapping(raw, f)
        plant = PlantSpec.from_mapping(raw, f)
        model = plant.make_model()
        reference = ReferenceSpec.from_mapping(raw, f, n_outputs=model.n_outputs,
                                               steps=run.steps)
        return cls(raw=raw, f=f, run=run.with_dt(plant.dt, raw, f), plant=plant, model=model,
                   reference=reference)

    @classmethod
    def load(cls, path: str | pathlib.Path) -> 'ScenarioBase':
        """The base of the (resolved) scenario file ``path``."""
        return cls.from_mapping(*scenario_mapping(path))


@dataclass(frozen=True, kw_only=True)
class ScenarioSetup:
    """What a node runs on, read from one scenario file: the run, the plant and the reference
    every node shares, and its own blocks (a subclass adds them and defines ``from_base``)."""

    run: RunSpec
    plant: PlantSpec
    reference: ReferenceSpec
    raw: dict = field(repr=False, default_factory=dict)  # the resolved scenario mapping

    @classmethod
    def load(cls, path: str | pathlib.Path):
        """The setup's blocks of the (resolved) scenario file ``path``; its other blocks
        belong to the other nodes."""
        return cls.from_base(ScenarioBase.load(path))

    @staticmethod
    def shared(base: ScenarioBase) -> dict:
        """The fields every setup takes from ``base``, as keyword arguments."""
        return {'run': base.run, 'plant': base.plant, 'reference': base.reference,
                'raw': base.raw}


@dataclass(frozen=True, kw_only=True)
class PlantSetup(ScenarioSetup):
    """What the plant runs on: besides the run, the plant and the reference (the plant
    publishes y_d(k) with each sample's truth), its failures, sensor faults and noise."""

    failures: tuple        # FailureSpec
    sensor_faults: tuple   # fda_plant.sensors.SensorFault
    noise: NoiseSpec

    @classmethod
    def from_base(cls, base: ScenarioBase) -> 'PlantSetup':
        """The plant's blocks on top of ``base``."""
        raw, f, model = base.raw, base.f, base.model
        return cls(**cls.shared(base),
                   failures=failures_from_mapping(raw, f, base.plant, model),
                   sensor_faults=sensor_faults_from_mapping(raw, f, model.n_outputs),
                   noise=NoiseSpec.from_mapping(raw, f))
