"""Nominal controllers: one-step inversion of the nominal model for the controlled outputs."""
from __future__ import annotations

import re
from collections import deque
from dataclasses import dataclass

import numpy as np

from .config import Fields
from .errors import FdaError, ScenarioError
from .expr import compile_expression
from .history import SignalHistory
from .input_map import InputMap
from .models import LINEAR_IN_CONTROL, history_rows
from .nn_models import load_model
from .sliding import first_law_target

# the laws NominalController computes from an analytic model (regulator.nominal 'nn' is
# NnNominalController's)
ANALYTIC_NOMINAL_LAWS = ('deadbeat', 'sliding')
# NN controller inputs that take Desire(k): y*(k+1), or y1*(k+1), y2*(k+1) ... per output
_TARGET = re.compile(r'^y([1-9][0-9]?)?\*\(k\+1\)$')


NOMINAL_LAWS = ANALYTIC_NOMINAL_LAWS + ('nn',)
# the regulator block's keys read here (the regulator package adds its own)
NOMINAL_DEFAULTS = {'nominal': 'deadbeat', 'a': 10.0, 'nominal_model': 'analytic',
                    'nominal_controller': None}


@dataclass(frozen=True)
class NominalSpec:
    """The nominal controller and the nominal model N^y of a run: the keys ``nominal``, ``a``,
    ``nominal_model`` and ``nominal_controller`` of the scenario's ``regulator`` block. The
    regulator controls with them; the detector's ny(k) (6.1) and the diagnosis predict with
    the same N^y."""

    law: str          # 'deadbeat' (4.3), 'sliding' ((3.30) without estimator, (4.9)), 'nn'
    a: float          # slope of the sliding surface (3.1) (1/s)
    model: str        # 'analytic' (the plant's F, G) or an NN model file/name (cases 3, 4)
    controller: str   # NN controller file/name of law 'nn'; '' otherwise

    @classmethod
    def from_mapping(cls, block: dict | None, f: Fields, *, plant_model: str) -> 'NominalSpec':
        """From the scenario's ``regulator`` block (its other keys are the regulator
        package's), for a plant of model ``plant_model``."""
        block = {**NOMINAL_DEFAULTS, **f.part(block, 'regulator')}
        law = f.choice(block['nominal'], 'regulator.nominal', NOMINAL_LAWS)
        a = f.number(block['a'], 'regulator.a', positive=True)
        linear = plant_model in LINEAR_IN_CONTROL
        model = f.string(block['nominal_model'], 'regulator.nominal_model')
        controller = block['nominal_controller']
        if law == 'nn':
            if controller is None:
                raise f.error('regulator.nominal_controller', "nominal 'nn' needs an NN "
                              'controller file or packaged name')
            f.string(controller, 'regulator.nominal_controller')
        elif controller is not None:
            raise f.error('regulator.nominal_controller', "used only with nominal: nn")
        if not linear and law != 'nn':
            raise f.error('regulator.nominal', f"a {plant_model!r} plant is not linear in "
                          "control: its nominal controller must be 'nn' (an off-line NN "
                          'controller)')
        if law == 'nn' and model == 'analytic':
            raise f.error('regulator.nominal_model', "nominal: nn needs an NN nominal model too "
                          '(the analytic F, G belong to the analytic controllers)')
        if not linear and model == 'analytic':
            raise f.error('regulator.nominal_model', f"a {plant_model!r} plant needs an NN "
                          'nominal model (a file or packaged name); analytic F, G exist for '
                          'linear-in-control models only')
        return cls(law=law, a=a, model=model, controller=controller or '')


class NominalController:
    """u(k) from G_c(Y_k) u = target - F_c(Y_k) over the controlled outputs c.

    ``deadbeat``: target = y_d(k+1), which for (4.1) is (4.3),
    u1(k) = m/dt (-(y(k) - dt/m (c y(k)^3 + k1 y(k-1))) + y_d(k+1)).
    ``sliding``: target = Ybar(k) (a + 1/dt)^-1, i.e. (3.30) without the estimator, the nominal
    controllers (4.9) of the three tanks.

    Parameters
    ----------
    model : nominal model of :mod:`fda_core.models` (F, G, controlled_outputs, output_lags)
    y_initial : array_like
        y(0), y(-1), ... as the plant starts (y(0) itself arrives with the first sample).
    law : {'deadbeat', 'sliding'}
    a, dt : float
        Sliding-surface slope (1/s) and sampling period (s) of the 'sliding' target.
    """

    def __init__(self, model, y_initial=(), *, law: str = 'deadbeat', a: float = 10.0,
                 dt: float = 0.01) -> None:
        if law not in ANALYTIC_NOMINAL_LAWS:
            raise ValueError(f'unknown nominal law {law!r}; one of {ANALYTIC_NOMINAL_LAWS}')
        self.model = model
        self.law = law
        self.a = a
        self.dt = dt
        self.controlled = list(model.controlled_outputs)
        lags = model.output_lags
        self._y = deque([np.zeros(model.n_outputs) for _ in range(lags)], maxlen=lags)
        # y_initial[0] is y(0), which arrives as the first measurement; keep y(-1) ... here.
        for i, row in enumerate(history_rows(y_initial, model.n_outputs)[1:lags + 1]):
            self._y[i] = row.copy()

    def observe(self, y) -> None:
        """Take the measurement y(k), shape (n_outputs,)."""
        self._y.appendleft(np.asarray(y, dtype=float).reshape(self.model.n_outputs))

    @property
    def y(self) -> np.ndarray:
        """The last observed y(k), shape (n_outputs,)."""
        return self._y[0]

    def free_and_gain(self) -> tuple[np.ndarray, np.ndarray]:
        """F(Y_k), shape (n_outputs,), and G(Y_k), shape (n_outputs, n_inputs), at the last
        observed y(k)."""
        y_hist = [row[0] for row in self._y] if self.model.n_outputs == 1 else list(self._y)
        return self.model.free_response(y_hist), self.model.input_gain(y_hist)

    def targets(self, y_desired_next, y_desired, *, law: str | None = None) -> np.ndarray:
        """The y(k+1) the law (this controller's, or ``law``) aims at, for the controlled
        outputs. Shape (n_controlled,)."""
        c = self.controlled
        yd_next = np.asarray(y_desired_next, dtype=float).reshape(-1)
        if (law or self.law) == 'deadbeat':
            return yd_next[c]
        yd = np.asarray(y_desired, dtype=float).reshape(-1)
        return np.array([first_law_target(y_desired_next=yd_next[i], y_desired=yd[i],
                                          y=self._y[0][i], a=self.a, dt=self.dt) for i in c])

    def solve(self, rhs, gain) -> np.ndarray:
        """u with G_c u = rhs (rhs over the controlled outputs). Shape (n_inputs,)."""
        g = gain[self.controlled]
        if g.shape == (1, 1):
            return np.asarray(rhs, dtype=float) / g[0, 0]  # np.linalg.solve costs ~40 us here
        if g.shape[0] == g.shape[1]:
            return np.linalg.solve(g, rhs)
        return np.linalg.lstsq(g, rhs, rcond=None)[0]

    def command(self, y_desired_next, y_desired=None, *, free_gain=None) -> np.ndarray:
        """u(k); call after :meth:`observe` of y(k). ``free_gain``: F and G of this step if the
        caller has them already. Shape (n_inputs,)."""
        return self.command_for(self.targets(y_desired_next, y_desired), free_gain=free_gain)

    def command_for(self, targets, *, free_gain=None) -> np.ndarray:
        """The u(k) that puts the nominal model's y(k+1) on ``targets`` (controlled outputs)."""
        free, gain = free_gain if free_gain is not None else self.free_and_gain()
        return self.solve(np.asarray(targets) - free[self.controlled], gain)


class AnalyticNominalModel:
    """N^y(k+1) = F(Y_k) + G(Y_k) u(k) of a linear-in-control model (cases 1 and 2), read from
    the nominal controller's output history.

    Call :meth:`begin` once per step after the controller has observed y(k).
    """

    input_expressions: tuple = ()

    def __init__(self, controller: NominalController) -> None:
        self.controller = controller
        self.free_gain = controller.free_and_gain()

    def begin(self, k: int, sampler) -> None:
        self.free_gain = self.controller.free_and_gain()

    def predict(self, u) -> tuple[np.ndarray, np.ndarray]:
        """(N^y(k+1), shape (n_outputs,); dN^y/du(k) = G, shape (n_outputs, n_inputs))."""
        free, gain = self.free_gain
        return free + gain @ u, gain


class NnNominalModel:
    """N^y(k+1) of an off-line NN nominal model (cases 3 and 4, section 4.3.1), its inputs
    named as expressions (``y(k)``, ``y(k-1)``, ``u(k)``) over the regulator's history.

    Parameters
    ----------
    net : :class:`fda_core.nn_models.NnModel`
        Kind 'nominal_model', one output per plant output.
    n_inputs : int
        Plant inputs.
    """

    def __init__(self, net, n_inputs: int) -> None:

        self.net = net
        self.input_expressions = tuple(compile_expression(name) for name in net.inputs)
        self.inputs = InputMap(self.input_expressions, n_inputs)

    @classmethod
    def load(cls, name: str, *, n_outputs: int, n_inputs: int) -> 'NnNominalModel':
        """Load the model file or packaged model ``name``; refuse one whose outputs do not
        match the plant."""
        net = load_model(name, kind='nominal_model')
        if net.layers[-1] != n_outputs:
            raise ValueError(f'{name}: the model has {net.layers[-1]} outputs, the plant '
                             f'{n_outputs}')
        return cls(net, n_inputs)

    def begin(self, k: int, sampler) -> None:
        self.inputs.begin(k, sampler)

    def predict(self, u) -> tuple[np.ndarray, np.ndarray]:
        """(N^y(k+1), shape (n_outputs,); dN^y/du(k), shape (n_outputs, n_inputs))."""
        u = np.asarray(u, dtype=float)
        y, dx = self.net.input_jacobian(self.inputs.values(u))
        return y, dx @ self.inputs.u_jacobian(u)


class NnNominalController:
    """An off-line NN nominal controller (section 4.3.1): u(k) = C(y(k), y(k-1), ...,
    Desire(k)), where Desire(k) = Ybar(k) (a + 1/dt)^-1 of (3.10) is the y(k+1) that puts
    S(k+1) = 0; its inputs named ``y*(k+1)`` (``y1*(k+1)``, ``y2*(k+1)``, ... with several
    outputs) take Desire, the others are expressions of the past outputs.

    Parameters
    ----------
    net : :class:`fda_core.nn_models.NnModel`
        Kind 'nominal_controller', one output per plant input.
    n_outputs : int
        Plant outputs (all controlled).
    y_initial : array_like
        y(0), y(-1), ... as the plant starts.
    a, dt : float
        Sliding-surface slope (1/s) and sampling period (s) of Desire(k).
    """

    def __init__(self, net, *, n_outputs: int, y_initial=(), a: float = 10.0,
                 dt: float = 0.01) -> None:
        self.net = net
        self.a, self.dt = a, dt
        self.controlled = list(range(n_outputs))
        self._targets = []     # (position, output)
        expressions = []
        for i, name in enumerate(net.inputs):
            match = _TARGET.match(name)
            if match:
                self._targets.append((i, int(match.group(1) or 1) - 1))
            else:
                expressions.append((i, compile_expression(name)))
        self._expressions = expressions
        self.input_expressions = tuple(e for _, e in expressions)
        lags = 1 + max([1] + [e.max_lag['y'] for e in self.input_expressions])
        self._y = deque([np.zeros(n_outputs) for _ in range(lags)], maxlen=lags)
        for i, row in enumerate(history_rows(y_initial, n_outputs)[1:lags]):
            self._y[i] = row.copy()
        self._x = np.zeros(len(net.inputs))

    @classmethod
    def load(cls, name: str, *, n_outputs: int, n_inputs: int, y_initial=(), a: float = 10.0,
             dt: float = 0.01, kind: str = 'nominal_controller') -> 'NnNominalController':
        """Load the controller file or packaged controller ``name`` (of ``kind``); refuse one
        that does not match the plant."""
        net = load_model(name, kind=kind)
        if net.layers[-1] != n_inputs:
            raise ValueError(f'{name}: the controller has {net.layers[-1]} outputs, the plant '
                             f'{n_inputs} inputs')
        for name_ in net.inputs:
            if not _TARGET.match(name_) and compile_expression(name_).max_lag['u'] >= 0:
                raise ValueError(f'{name}: controller input {name_!r}: only past outputs and '
                                 'the targets y*(k+1) are supported as NN controller inputs')
        found = sorted(out for name_ in net.inputs if (m := _TARGET.match(name_))
                       for out in [int(m.group(1) or 1) - 1])
        if found != list(range(n_outputs)):
            raise ValueError(f'{name}: controller inputs {list(net.inputs)} must name one target '
                             f'per plant output ({n_outputs})')
        return cls(net, n_outputs=n_outputs, y_initial=y_initial, a=a, dt=dt)

    def observe(self, y) -> None:
        """Take the measurement y(k), shape (n_outputs,)."""
        self._y.appendleft(np.asarray(y, dtype=float).reshape(-1))

    def targets(self, y_desired_next, y_desired, *, law: str | None = None) -> np.ndarray:
        """Desire(k) of (3.10) per output, shape (n_outputs,)."""
        yd_next = np.asarray(y_desired_next, dtype=float).reshape(-1)
        yd = np.asarray(y_desired, dtype=float).reshape(-1)
        return np.array([first_law_target(y_desired_next=yd_next[i], y_desired=yd[i],
                                          y=self._y[0][i], a=self.a, dt=self.dt)
                         for i in self.controlled])

    def command(self, y_desired_next, y_desired=None, *, free_gain=None) -> np.ndarray:
        """u(k) = C(..., Desire(k)); call after :meth:`observe` of y(k). Shape (n_inputs,)."""
        return self.command_for(self.targets(y_desired_next, y_desired))

    def command_for(self, targets, *, free_gain=None) -> np.ndarray:
        """u(k) = C(..., targets): the controller asked for y(k+1) = targets."""
        history = self._y

        def sample(kind: str, channel: int, lag: int) -> float:
            return float(history[lag][channel])
        x = self._x
        for i, e in self._expressions:
            x[i] = e(0, sample)
        for i, out in self._targets:
            x[i] = targets[out]
        return self.net.predict(x)


def make_nominal(nominal: NominalSpec, *, model, y_initial, dt: float, path: str):
    """The nominal controller and nominal model N^y of ``nominal``: analytic for a
    linear-in-control plant, or the off-line NN files it names.

    Parameters
    ----------
    nominal : NominalSpec
    model : the plant's nominal model (:mod:`fda_core.models`)
    y_initial : array_like
        y(0), y(-1), ... as the plant starts (plant units).
    dt : float
        Sampling period (s).
    path : str
        The scenario file, named by the error of a model file that does not fit
        (:class:`fda_core.errors.ScenarioError`, with the field).
    """
    nu, ny = model.n_inputs, model.n_outputs
    try:
        if nominal.law == 'nn':
            controller = NnNominalController.load(nominal.controller, n_outputs=ny, n_inputs=nu,
                                                  y_initial=y_initial, a=nominal.a, dt=dt)
        else:
            controller = NominalController(model, y_initial, law=nominal.law, a=nominal.a,
                                           dt=dt)
    except (OSError, ValueError, FdaError) as err:
        raise ScenarioError(str(err), path=path, field='regulator.nominal_controller') from err
    try:
        if nominal.model == 'analytic':
            nominal_model = AnalyticNominalModel(controller)
        else:
            nominal_model = NnNominalModel.load(nominal.model, n_outputs=ny, n_inputs=nu)
    except (OSError, ValueError, FdaError) as err:
        raise ScenarioError(str(err), path=path, field='regulator.nominal_model') from err
    return controller, nominal_model


class NominalPredictor:
    """ny(k): the nominal model's prediction of y(k) from y(k-1), ... and the applied u(k-1),
    so that y(k) - ny(k) is the failure output the detector (6.1) and the diagnosis (6.2)
    compare; the same N^y the regulator uses.

    Parameters are those of :func:`make_nominal`.
    """

    def __init__(self, nominal: NominalSpec, *, model, y_initial, dt: float, path: str) -> None:
        self.controller, self.model = make_nominal(nominal, model=model, y_initial=y_initial,
                                                   dt=dt, path=path)
        lags = [max(e.max_lag['y'], e.max_lag['u'])
                for e in getattr(self.model, 'input_expressions', ())]
        self.history = SignalHistory(2 + max([model.output_lags] + lags), model.n_outputs,
                                     model.n_inputs, y_initial)
        self._started = False

    def update(self, y, u_previous, *, usable: bool = True) -> np.ndarray:
        """Take y(k) and the u(k-1) the plant applied; return ny(k), shape (n_outputs,)
        (y(0) itself at k = 0: no prediction exists). ``usable`` False: y(k) is a sensor
        fault; the history takes ny(k) in its place (or keeps y(k-1)), so that later
        predictions are not made from it."""
        y = np.asarray(y, dtype=float)
        if self._started:
            u_previous = np.asarray(u_previous, dtype=float)
            self.model.begin(0, self.history.sampler(0))   # history holds y(k-1) here
            predicted = self.model.predict(u_previous)[0]
            self.history.push_input(u_previous)
        else:
            predicted = y.copy()
        if not usable:
            y = predicted if np.all(np.isfinite(predicted)) else self.history.y[0].copy()
            predicted = np.full_like(predicted, np.nan)  # nothing to compare y(k) with
        self.controller.observe(y)
        self.history.push_output(y)
        self._started = True
        return predicted
