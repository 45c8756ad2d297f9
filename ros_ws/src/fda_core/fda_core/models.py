"""Nominal plant models of the text.

The "linear in control" models (case 1 and 2) advance one sample as
y(k+1) = F(Y_k) + G(Y_k) u(k), where Y_k is the output history (Y_k[0] = y(k), Y_k[1] = y(k-1),
...); the regulator inverts the same F, G for its nominal controller, so both share this module.
:class:`ExpressionModel` is the general nominal plant of cases 3 and 4, y(k+1) = f(y, u) written
as safe expressions ((4.12)-(4.14)); its regulator knows it only through an off-line NN model.
The plant adds the failure terms of (4.5) on top of either.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Mapping, Sequence

import numpy as np

from .delegate import delegate


@dataclass(frozen=True)
class Structure:
    """The sizes of a model that the plant, the detector and the regulator size themselves by.

    Parameters
    ----------
    n_outputs, n_inputs : int
        Numbers of outputs y and inputs u.
    output_lags : int
        How many outputs y(k), y(k-1), ... the model reads.
    controlled_outputs : tuple of int
        The outputs u steers, one per input.
    state_bounds : tuple of float
        (low, high) of every output; the plant clips to it (tank levels, m).
    """

    n_outputs: int
    n_inputs: int
    output_lags: int
    controlled_outputs: tuple
    state_bounds: tuple = (-np.inf, np.inf)


class LinearInControl:
    """A model y(k+1) = F(Y_k) + G(Y_k) u(k) of fixed structure: a subclass states its
    :class:`Structure` once and defines ``free_response`` (F) and ``input_gain`` (G)."""

    structure: ClassVar[Structure]
    n_outputs = delegate('structure.n_outputs')
    n_inputs = delegate('structure.n_inputs')
    output_lags = delegate('structure.output_lags')
    controlled_outputs = delegate('structure.controlled_outputs')
    state_bounds = delegate('structure.state_bounds')


@dataclass(frozen=True)
class NarmaPlant(LinearInControl):
    """SISO NARMA plant (4.1): y(k+1) = y(k) - dt/m (c y(k)^3 + k1 y(k-1)) + dt/m u(k).

    Parameters
    ----------
    dt : float
        Sampling period Delta t (s).
    c, k1, m : float
        Plant parameters of (4.1) (c: cubic stiffness, k1: linear stiffness, m: mass).
    """

    dt: float = 0.01
    c: float = 5.0
    k1: float = 100.0
    m: float = 1.0
    structure: ClassVar[Structure] = Structure(
        n_outputs=1, n_inputs=1, output_lags=2, controlled_outputs=(0,))  # y(k), y(k-1)

    def free_response(self, y_hist: Sequence[float]) -> np.ndarray:
        """F(Y_k) of (4.1): the next output with u(k) = 0. Shape (1,)."""
        y0, y1 = y_hist[0], y_hist[1]
        return np.array([y0 - self.dt / self.m * (self.c * y0 ** 3 + self.k1 * y1)])

    def input_gain(self, y_hist: Sequence[float]) -> np.ndarray:
        """G(Y_k) of (4.1): dy(k+1)/du(k). Shape (1, 1)."""
        return np.array([[self.dt / self.m]])


@dataclass(frozen=True)
class ThreeTank(LinearInControl):
    """Three-tank benchmark (4.6), forward Euler (4.7): levels x1, x2, x3 (m), pump flows u1, u2
    (m^3/s) into tanks 1 and 2, outflow from tank 2.

    Tank 2's outflow is taken once, as c2 Sp sqrt(2 g x2) inside the 1/A bracket; (4.6) also
    writes a "- q20" with c1 and no 1/A, read here as the same outflow written twice.

    Parameters
    ----------
    dt : float
        Sampling period (s), 0.1 in section 4.1.3.
    A, Sp : float
        Tank and connecting-pipe cross sections (m^2).
    c1, c2, c3 : float
        Outflow coefficients (tank 1-3 pipe, tank 2 outlet, tank 3-2 pipe).
    g : float
        Gravity (m/s^2).
    """

    dt: float = 0.1
    A: float = 0.0154
    Sp: float = 5e-5
    c1: float = 1.0
    c2: float = 0.8
    c3: float = 1.0
    g: float = 9.81
    structure: ClassVar[Structure] = Structure(
        n_outputs=3, n_inputs=2, output_lags=1, controlled_outputs=(0, 1),
        state_bounds=(0.0, 0.69))  # levels (m)

    def _flow(self, c: float, dh: float) -> float:
        return c * self.Sp * math.copysign(math.sqrt(2.0 * self.g * abs(dh)), dh)

    def free_response(self, y_hist) -> np.ndarray:
        """F(x(k)): the levels at k+1 with the pumps off. Shape (3,)."""
        x1, x2, x3 = (float(v) for v in y_hist[0])
        q13 = self._flow(self.c1, x1 - x3)
        q32 = self._flow(self.c3, x3 - x2)
        q20 = self.c2 * self.Sp * math.sqrt(2.0 * self.g * max(x2, 0.0))
        k = self.dt / self.A
        return np.array([x1 - k * q13, x2 + k * (q32 - q20), x3 + k * (q13 - q32)])

    def input_gain(self, y_hist) -> np.ndarray:
        """G: d x(k+1) / d u(k). Shape (3, 2)."""
        k = self.dt / self.A
        return np.array([[k, 0.0], [0.0, k], [0.0, 0.0]])


@dataclass(frozen=True)
class ExpressionModel:
    """A nominal plant y_i(k+1) = equations[i](y(k), y(k-1), ..., u(k), ..., k), not linear in
    control: the case-3 and case-4 plants (4.12), (4.13) and the MIMO plant (4.14).

    Parameters
    ----------
    equations : tuple of :class:`fda_core.expr.Expression`
        One per output, e.g. ``0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 20*u(k)``.
    n_inputs : int
        Number of inputs u1 ... (at least the highest one the equations use).
    dt : float
        Sampling period (s); the text's cases 3 and 4 give none, the sliding surface uses it.
    """

    equations: tuple = ()
    n_inputs: int = 1
    dt: float = 0.01
    state_bounds: tuple = field(default=(-np.inf, np.inf), init=False)

    @property
    def n_outputs(self) -> int:
        return len(self.equations)

    @property
    def output_lags(self) -> int:
        return 1 + max([0] + [e.max_lag['y'] for e in self.equations])

    @property
    def input_lags(self) -> int:
        return max([0] + [e.max_lag['u'] for e in self.equations])

    @property
    def controlled_outputs(self) -> tuple:
        return tuple(range(min(self.n_outputs, self.n_inputs)))

    def next_output(self, k: int, sample) -> np.ndarray:
        """y(k+1) from the sample accessor of :mod:`fda_core.expr` (y(k), u(k) at lag 0).
        Shape (n_outputs,)."""
        return np.array([e(k, sample) for e in self.equations])


@dataclass(frozen=True)
class DcMotorModel(LinearInControl):
    """The identified nominal model (5.3) of the DC motor of chapter V:
    w(k+1) = f_linear w(k) + g_linear V(k), w in rpm, V in V. The plant itself is the simulated
    motor (:class:`fda_plant.motor.MotorPlant`) or the real one behind the motor bridge; this
    is what the regulator knows of it.

    Parameters
    ----------
    dt : float
        Sampling period (s), the DSP's 0.01.
    f_linear : float
        Pole of (5.3) (dimensionless); the default is the simulated motor's true value
        (:meth:`fda_plant.motor.DcMotorParams.discrete_model`), which identification recovers.
    g_linear : float
        Input gain of (5.3) (rpm/V).
    """

    dt: float = 0.01
    f_linear: float = 0.7126606
    g_linear: float = 6.0750315
    structure: ClassVar[Structure] = Structure(
        n_outputs=1, n_inputs=1, output_lags=1, controlled_outputs=(0,))

    def free_response(self, y_hist: Sequence[float]) -> np.ndarray:
        """F = f_linear w(k) (rpm). Shape (1,)."""
        return np.array([self.f_linear * y_hist[0]])

    def input_gain(self, y_hist: Sequence[float]) -> np.ndarray:
        """G = g_linear (rpm/V). Shape (1, 1)."""
        return np.array([[self.g_linear]])


ARX_MAX_LAGS = 4   # output lags an 'arx' model may have (fda_experiments.arx selects up to 4)


@dataclass(frozen=True)
class ArxPlant(LinearInControl):
    """An identified ARX nominal model, linear in control:
    y(k+1) = a1 y(k) + a2 y(k-1) + a3 y(k-2) + a4 y(k-3) + b u(k) + c.

    What ``scripts/identify.sh --model arx`` fits to a recorded plant the project does not
    model (:mod:`fda_experiments.arx`); the regulator inverts F = a . Y_k + c, G = b like any
    case-1 model. Unused lags keep a coefficient of 0.

    Parameters
    ----------
    dt : float
        Sampling period (s).
    a1, a2, a3, a4 : float
        Coefficients of y(k), y(k-1), y(k-2), y(k-3) (dimensionless).
    b : float
        Input gain dy(k+1)/du(k) (output units per input unit), non-zero.
    c : float
        Constant term (output units).
    """

    dt: float = 0.01
    a1: float = 0.0
    a2: float = 0.0
    a3: float = 0.0
    a4: float = 0.0
    b: float = 1.0
    c: float = 0.0
    structure: ClassVar[Structure] = Structure(
        n_outputs=1, n_inputs=1, output_lags=ARX_MAX_LAGS, controlled_outputs=(0,))
    # the coefficients may take either sign (the dt must be positive)
    signed_params: ClassVar[tuple] = ('a1', 'a2', 'a3', 'a4', 'b', 'c')

    def __post_init__(self) -> None:
        if self.b == 0:
            raise ValueError('b must be non-zero: the input must reach the output')

    def free_response(self, y_hist: Sequence[float]) -> np.ndarray:
        """F = a1 y(k) + ... + a4 y(k-3) + c (output units). Shape (1,)."""
        a = (self.a1, self.a2, self.a3, self.a4)
        return np.array([sum(ai * yi for ai, yi in zip(a, y_hist)) + self.c])

    def input_gain(self, y_hist: Sequence[float]) -> np.ndarray:
        """G = b. Shape (1, 1)."""
        return np.array([[self.b]])


MODELS = {'narma': NarmaPlant, 'three_tank': ThreeTank, 'expression': ExpressionModel,
          'dc_motor': DcMotorModel, 'arx': ArxPlant}
# models with F, G: the case-1 laws invert them
LINEAR_IN_CONTROL = ('narma', 'three_tank', 'dc_motor', 'arx')


def history_rows(values, n_outputs: int) -> np.ndarray:
    """Initial output history as rows [y(0), y(-1), ...], shape (history, n_outputs).

    A SISO plant takes a flat list of samples; a MIMO plant a list of per-sample lists.
    """
    rows = np.asarray(values, dtype=float)
    if rows.size == 0:
        return np.zeros((0, n_outputs))
    if rows.ndim == 1:
        rows = rows.reshape(-1, 1) if n_outputs == 1 else rows.reshape(1, -1)
    if rows.ndim != 2 or rows.shape[1] != n_outputs:
        raise ValueError(f'initial history must have {n_outputs} value(s) per sample')
    return rows


def make_model(name: str, params: Mapping[str, float], *, equations: Sequence = (),
               n_inputs: int = 1):
    """Build the nominal model ``name`` with ``params`` (and, for 'expression', its compiled
    ``equations`` and ``n_inputs``); raise KeyError/TypeError on bad input."""
    if name == 'expression':
        return ExpressionModel(equations=tuple(equations), n_inputs=n_inputs, **params)
    return MODELS[name](**params)
