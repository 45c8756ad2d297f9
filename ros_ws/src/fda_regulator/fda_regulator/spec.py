"""The scenario block the regulator consumes: ``regulator`` (the law, the nominal controller,
the on-line estimator, the search of u(k), the corrective law, the emergency monitor and the
estimator's supervision), each part a typed spec with its defaults stated once; and
:class:`RegulatorSetup`, what the regulator node runs on."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from fda_core.bank import BankSpec
from fda_core.config import Fields
from fda_core.models import LINEAR_IN_CONTROL
from fda_core.nominal import NOMINAL_DEFAULTS, NominalSpec
from fda_plant.spec import PlantSpec, ScenarioBase, ScenarioSetup

from .disturbance import ESO_ORDERS

LAWS = ('nominal', 'first', 'corrective', 'search', 'tde', 'adrc', 'nf_tde')
# the laws that estimate the failure as a lumped disturbance, without training
# (fda_regulator.disturbance); the others learn it with the on-line NN estimator NF
DISTURBANCE_LAWS = ('tde', 'adrc')
# regulator.adrc.bandwidth null: omega_o = this / dt, observer poles at exp(-this)
ADRC_BANDWIDTH_DT = 1.0
ESTIMATOR_TYPES = ('backprop', 'lmbr')
ACTIVATIONS = ('tanh', 'sigmoid')
D_ESTIMATES = ('finite_difference', 'analytic')
SEARCH_STARTS = ('compensated', 'nominal', 'previous')
DAMPINGS = ('matlab', 'gain_ratio', 'scaled_gain_ratio')
INITIAL_BETAS = ('scale_free', 'trainbr')


@dataclass(frozen=True)
class EstimatorSpec:
    """The on-line estimator of the failure dynamics (section 3.2.1 back-propagation, or
    Levenberg-Marquardt with Bayesian regularization on a time-shifting window, 4.2)."""

    layers: tuple          # MLP neurons per layer, input first, e.g. (2, 30, 30, 1)
    inputs: tuple          # per network, the Expressions of y(k-i), u(k-i) fed to it
    learning_rate: float
    steps_per_sample: int
    activation: str
    type: str              # 'backprop' (section 3.2.1) or 'lmbr' (LM + Bayesian reg., 4.2)
    window: int            # j of (3.25): samples of the time-shifting window (lmbr)
    max_iterations: int    # LM iterations per step (lmbr)
    regularization: bool   # Bayesian regularization on (lmbr); off: plain LM
    warmup: int            # samples collected after the alarm before the estimator is used
    min_gradient: float    # LM stops when |dF/dw| falls below this (lmbr)
    objective_tolerance: float  # LM stops when F decreases by less than this fraction
    damping: str           # LM damping: 'matlab' (trainbr's), 'gain_ratio', 'scaled_gain_ratio'
    initial_beta: str      # first beta on a window smaller than the net (or 'trainbr')
    challenge_collapsed: bool  # a fresh start challenges a fit collapsed to an average
    target_average: int    # fy target = mean over blocks of this many samples (chapter V: 10)
    divergence_steps: int  # the regulated u beyond the actuator limits this many steps in a
    #                        row: the estimator has diverged (0: only non-finite counts)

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
    """The corrective sliding-mode law (3.51)-(3.56)."""

    eta0: float            # initial upper bound of the remaining uncertainty (plant units/s)
    epsilon: float         # boundary-layer margin (plant units/s)
    delta: float           # threshold of Omega (3.56)
    window: int            # l (samples)
    d_estimate: str        # 'finite_difference' (3.55) or 'analytic'
    d_range: tuple         # guard range of D(k)
    eta0_from_output: bool  # eta0 = D |y_i| at the alarm (the level bound of section 4.1.3)


@dataclass(frozen=True)
class TdeSpec:
    """Law 'tde': time-delay estimation of the failure (fda_regulator.disturbance)."""

    filter: float          # beta of the estimate's low-pass filter, 0 <= beta < 1 (0: none)


@dataclass(frozen=True)
class AdrcSpec:
    """Law 'adrc': the linear extended state observer (fda_regulator.disturbance)."""

    bandwidth: float       # omega_o (rad/s): every observer pole at exp(-omega_o dt)
    order: int             # 2 (constant disturbance) or 3 (a ramp)


@dataclass(frozen=True)
class NfTdeSpec:
    """Law 'nf_tde': NF plus the filtered time-delay estimate of what NF misses
    (fda_regulator.disturbance.ResidualCorrection)."""

    # q of the local-level model (plant units^2), >= 0; None: a tenth of the noise variance r
    change_variance: float | None
    noise_variance: float | None    # r (plant units^2), >= 0; None: estimated before the alarm


@dataclass(frozen=True)
class EmergencySpec:
    """When the plant has left the controllable region (the emergency of the regulator)."""

    surface_bound: float   # |S| beyond this (plant units/s)
    saturation_steps: int  # the actuator at a limit this many steps in a row


REGULATOR_DEFAULTS: dict[str, Any] = {
    'law': 'nominal', **NOMINAL_DEFAULTS,
    'estimator': {'type': 'backprop', 'layers': [2, 30, 30, 1], 'inputs': ['y(k)', 'y(k-1)'],
                  'learning_rate': 0.05, 'steps_per_sample': 1, 'activation': 'tanh',
                  'window': 20, 'max_iterations': 5, 'regularization': True, 'warmup': None,
                  'min_gradient': 1e-7, 'objective_tolerance': 0.0, 'damping': 'matlab',
                  'initial_beta': 'scale_free', 'challenge_collapsed': True,
                  'target_average': 1, 'divergence_steps': None},
    'search': {'learning_rate': 1.0, 'rate_min': 1e-6, 'rate_max': 1e6, 'increase': 1.5,
               'decrease': 0.5, 'max_iterations': 20, 'u_tolerance': 1e-6,
               'start': 'compensated'},
    'corrective': {'eta0': 0.5, 'epsilon': 0.01, 'delta': 1e-3, 'window': 10,
                   'd_estimate': 'finite_difference', 'd_range': [10.0, 220.0],
                   'eta0_from_output': False},
    'tde': {'filter': 0.0},
    'adrc': {'bandwidth': None, 'order': 2},
    'nf_tde': {'change_variance': None, 'noise_variance': None},
    'emergency': {'surface_bound': 1.0e4, 'saturation_steps': 20},
    'supervisor': asdict(SupervisorSpec()),
}


@dataclass(frozen=True)
class RegulatorSpec:
    """The regulator block: the law and every part it runs."""

    law: str                  # one of LAWS
    nominal: NominalSpec
    estimator: EstimatorSpec
    search: SearchSpec
    corrective: CorrectiveSpec
    emergency: EmergencySpec
    supervisor: SupervisorSpec
    tde: TdeSpec
    adrc: AdrcSpec
    nf_tde: NfTdeSpec

    @property
    def disturbance(self) -> bool:
        """The law estimates the failure as a lumped disturbance (no NN estimator)."""
        return self.law in DISTURBANCE_LAWS

    @classmethod
    def from_mapping(cls, raw: dict, f: Fields, *, plant: PlantSpec) -> 'RegulatorSpec':
        """From the scenario mapping ``raw``; its resolved ``regulator`` block goes back in."""
        block = raw['regulator'] = f.mapping(raw.get('regulator'), 'regulator',
                                             REGULATOR_DEFAULTS)
        law = f.choice(block['law'], 'regulator.law', LAWS)
        nominal = NominalSpec.from_mapping(block, f, plant_model=plant.model)
        if law in ('first', 'corrective') and (plant.model not in LINEAR_IN_CONTROL
                                               or nominal.model != 'analytic'):
            raise f.error('regulator.law', f'{law!r} inverts the analytic F, G of a '
                          "linear-in-control model (case 1); use law 'search' with an NN "
                          'nominal model')
        return cls(law=law, nominal=nominal,
                   estimator=_estimator(block, f, law=law, model=plant.make_model()),
                   search=_search(block, f), corrective=_corrective(block, f),
                   emergency=_emergency(block, f), supervisor=_supervisor(block, f),
                   tde=_tde(block, f), adrc=_adrc(block, f, dt=plant.dt),
                   nf_tde=_nf_tde(block, f))


def _part(block: dict, f: Fields, name: str) -> dict:
    """The resolved sub-block ``regulator.<name>``, put back into ``block``."""
    part = block[name] = f.mapping(block[name], f'regulator.{name}', REGULATOR_DEFAULTS[name])
    return part


def _estimator_inputs(est: dict, f: Fields, layers: tuple, *, law: str, model) -> tuple:
    """The network inputs: one list shared by every output's estimator, or one per controlled
    output; checked against the layers and the plant's widths."""
    if not isinstance(est['inputs'], list) or not est['inputs']:
        raise f.error('regulator.estimator.inputs', 'expected a non-empty list of expressions')
    n_controlled = len(model.controlled_outputs)
    per_output = all(isinstance(item, list) for item in est['inputs'])
    groups = est['inputs'] if per_output else [est['inputs']] * n_controlled
    if len(groups) != n_controlled:
        raise f.error('regulator.estimator.inputs', f'expected {n_controlled} lists, one per '
                      f'controlled output, got {len(groups)}')

    def where(g: int, i: int) -> str:
        return f'[{g}][{i}]' if per_output else f'[{i}]'
    inputs = tuple(tuple(f.expression(e, 'regulator.estimator.inputs' + where(g, i))
                         for i, e in enumerate(group)) for g, group in enumerate(groups))
    for group in inputs:
        if len(group) != layers[0]:
            raise f.error('regulator.estimator.layers', f'the first layer has {layers[0]} '
                          f'neurons but {len(group)} inputs are named')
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
            name = 'regulator.estimator.inputs' + where(g, i)
            f.channels(e, name, n_outputs=model.n_outputs, n_inputs=model.n_inputs)
            if e.min_lag['u'] == 0 and law in ('first', 'corrective'):
                raise f.error(name, 'u(k) is not known when u(k) is computed; only the gradient '
                              "search (law 'search') takes u(k) as an input; use u(k-1) or "
                              'older')
    return inputs


def _estimator(block: dict, f: Fields, *, law: str, model) -> EstimatorSpec:
    est = _part(block, f, 'estimator')
    where = 'regulator.estimator.'
    if not isinstance(est['layers'], list) or len(est['layers']) < 2:
        raise f.error(where + 'layers', 'expected a list of at least two sizes')
    layers = tuple(f.integer(n, f'{where}layers[{i}]', low=1, high=10_000)
                   for i, n in enumerate(est['layers']))
    inputs = _estimator_inputs(est, f, layers, law=law, model=model)
    estimator_type = f.choice(est['type'], where + 'type', ESTIMATOR_TYPES)
    window = f.integer(est['window'], where + 'window', low=1, high=100_000)
    warmup = (window if estimator_type == 'lmbr' else 0) if est['warmup'] is None else \
        f.integer(est['warmup'], where + 'warmup', low=0, high=1_000_000)
    if estimator_type == 'lmbr' and len(layers) != 3:
        raise f.error(where + 'layers', 'the LM estimator has one hidden layer, e.g. '
                      f'[3, 3, 1]; got {list(layers)}')
    if estimator_type == 'lmbr' and est['activation'] != 'tanh':
        raise f.error(where + 'activation', "the LM estimator uses 'tanh'")
    spec = EstimatorSpec(
        layers=layers, inputs=inputs,
        learning_rate=f.number(est['learning_rate'], where + 'learning_rate', positive=True),
        steps_per_sample=f.integer(est['steps_per_sample'], where + 'steps_per_sample', low=1,
                                   high=1000),
        activation=f.choice(est['activation'], where + 'activation', ACTIVATIONS),
        type=estimator_type, window=window,
        max_iterations=f.integer(est['max_iterations'], where + 'max_iterations', low=1,
                                 high=1000),
        regularization=f.boolean(est['regularization'], where + 'regularization'),
        warmup=warmup,
        min_gradient=f.number(est['min_gradient'], where + 'min_gradient', nonnegative=True),
        objective_tolerance=f.number(est['objective_tolerance'], where + 'objective_tolerance',
                                     nonnegative=True),
        damping=f.choice(est['damping'], where + 'damping', DAMPINGS),
        initial_beta=f.choice(est['initial_beta'], where + 'initial_beta', INITIAL_BETAS),
        challenge_collapsed=f.boolean(est['challenge_collapsed'],
                                      where + 'challenge_collapsed'),
        target_average=f.integer(est['target_average'], where + 'target_average', low=1,
                                 high=100_000),
        divergence_steps=0 if est['divergence_steps'] is None else f.integer(
            est['divergence_steps'], where + 'divergence_steps', low=1, high=10_000_000))
    if spec.target_average > 1 and estimator_type != 'backprop':
        raise f.error(where + 'target_average', 'block-averaged targets are for the '
                      "back-propagation estimator (chapter V); the LM window averages already")
    if est['warmup'] is None:
        est['warmup'] = warmup
    return spec


def _search(block: dict, f: Fields) -> SearchSpec:
    sea = _part(block, f, 'search')
    where = 'regulator.search.'
    rate_min = f.number(sea['rate_min'], where + 'rate_min', positive=True)
    rate_max = f.number(sea['rate_max'], where + 'rate_max', positive=True)
    if rate_min > rate_max:
        raise f.error(where + 'rate_min', f'must be <= rate_max ({rate_max:g})')
    increase = f.number(sea['increase'], where + 'increase', positive=True)
    if not 1.0 < increase < 2.0:
        raise f.error(where + 'increase', f'g must satisfy 1 < g < 2 (section 3.1.1), got '
                      f'{increase:g}')
    decrease = f.number(sea['decrease'], where + 'decrease', positive=True)
    if not decrease < 1.0:
        raise f.error(where + 'decrease', f'q must satisfy 0 < q < 1 (section 3.1.1), got '
                      f'{decrease:g}')
    return SearchSpec(
        learning_rate=f.number(sea['learning_rate'], where + 'learning_rate', positive=True),
        rate_min=rate_min, rate_max=rate_max, increase=increase, decrease=decrease,
        max_iterations=f.integer(sea['max_iterations'], where + 'max_iterations', low=0,
                                 high=100_000),
        u_tolerance=f.number(sea['u_tolerance'], where + 'u_tolerance', nonnegative=True),
        start=f.choice(sea['start'], where + 'start', SEARCH_STARTS))


def _emergency(block: dict, f: Fields) -> EmergencySpec:
    emg = _part(block, f, 'emergency')
    return EmergencySpec(
        surface_bound=f.number(emg['surface_bound'], 'regulator.emergency.surface_bound',
                               positive=True),
        saturation_steps=f.integer(emg['saturation_steps'],
                                   'regulator.emergency.saturation_steps', low=1,
                                   high=10_000_000))


def _corrective(block: dict, f: Fields) -> CorrectiveSpec:
    cor = _part(block, f, 'corrective')
    where = 'regulator.corrective.'
    d_range = tuple(f.numbers(cor['d_range'], where + 'd_range', length=2))
    if not 0 < d_range[0] < d_range[1]:
        raise f.error(where + 'd_range', f'need 0 < low < high, got {list(d_range)}')
    return CorrectiveSpec(
        eta0=f.number(cor['eta0'], where + 'eta0', nonnegative=True),
        epsilon=f.number(cor['epsilon'], where + 'epsilon', positive=True),
        delta=f.number(cor['delta'], where + 'delta', positive=True),
        window=f.integer(cor['window'], where + 'window', low=1, high=100_000),
        d_estimate=f.choice(cor['d_estimate'], where + 'd_estimate', D_ESTIMATES),
        d_range=d_range,
        eta0_from_output=f.boolean(cor['eta0_from_output'], where + 'eta0_from_output'))


def _tde(block: dict, f: Fields) -> TdeSpec:
    """``regulator.tde``: the filter of the time-delay estimate."""
    tde = _part(block, f, 'tde')
    beta = f.number(tde['filter'], 'regulator.tde.filter', nonnegative=True)
    if not beta < 1.0:
        raise f.error('regulator.tde.filter', f'the filter pole beta must satisfy '
                      f'0 <= beta < 1, got {beta:g}')
    return TdeSpec(filter=beta)


def _adrc(block: dict, f: Fields, *, dt: float) -> AdrcSpec:
    """``regulator.adrc``: the ESO's bandwidth (null: ADRC_BANDWIDTH_DT / dt, written back
    into the resolved block) and order."""
    adrc = _part(block, f, 'adrc')
    where = 'regulator.adrc.'
    if adrc['bandwidth'] is None:
        adrc['bandwidth'] = ADRC_BANDWIDTH_DT / dt
    bandwidth = f.number(adrc['bandwidth'], where + 'bandwidth', positive=True)
    if not bandwidth * dt < math.pi:
        raise f.error(where + 'bandwidth', f'omega_o must lie below the Nyquist limit '
                      f'pi/dt = {math.pi / dt:g} rad/s, got {bandwidth:g}')
    order = f.integer(adrc['order'], where + 'order', low=min(ESO_ORDERS),
                      high=max(ESO_ORDERS))
    return AdrcSpec(bandwidth=bandwidth, order=order)


def _nf_tde(block: dict, f: Fields) -> NfTdeSpec:
    """``regulator.nf_tde``: the local-level model behind the correction's filter gain."""
    part = _part(block, f, 'nf_tde')
    where = 'regulator.nf_tde.'
    noise, change = part['noise_variance'], part['change_variance']
    return NfTdeSpec(
        change_variance=None if change is None else f.number(
            change, where + 'change_variance', nonnegative=True),
        noise_variance=None if noise is None else f.number(noise, where + 'noise_variance',
                                                           nonnegative=True))


def _supervisor(block: dict, f: Fields) -> SupervisorSpec:
    """``regulator.supervisor``: the estimator's restart rules (see SupervisorSpec)."""
    sup = _part(block, f, 'supervisor')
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


@dataclass(frozen=True, kw_only=True)
class RegulatorSetup(ScenarioSetup):
    """What the regulator runs on: besides the run, the plant and the reference y_d(k), the
    regulator block and the post-failure bank's actions (chapter VI)."""

    regulator: RegulatorSpec
    bank: BankSpec

    @classmethod
    def from_base(cls, base: ScenarioBase) -> 'RegulatorSetup':
        """The regulator's blocks on top of ``base``."""
        raw, f, model = base.raw, base.f, base.model
        regulator = RegulatorSpec.from_mapping(raw, f, plant=base.plant)
        bank = BankSpec.from_mapping(raw.get('diagnosis'), f, n_outputs=model.n_outputs,
                                     n_inputs=model.n_inputs)
        return cls(**cls.shared(base), regulator=regulator, bank=bank)
