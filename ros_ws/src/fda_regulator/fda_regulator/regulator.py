"""The regulator's decision for each step (Fig. 3.2): which source drives the plant, with what
u(k), and the state of the on-line estimator and control law behind it.

Healthy plant: the nominal controller (4.3). From the first alarm on, with ``law`` 'first' or
'corrective', an on-line estimator NF is initialized and trained every step on
fy(k) = y(k) - (nominal-model prediction of y(k)), and u(k) comes from (3.30) or (3.51)-(3.56).
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from fda_plant.build import make_reference
from fda_plant.models import history_rows, make_model
from fda_plant.scenario import Scenario

from .estimator import OnlineMlp
from .laws import CorrectiveLaw, CorrectiveParams, first_law_target, sliding_surface
from .nominal import NominalController

NOMINAL, POST_FAILURE, REGULATOR = 0, 1, 2  # ControlCommand source constants


@dataclass
class Decision:
    """Command and regulator state for step k."""

    step: int
    u: np.ndarray
    y_desired_next: np.ndarray
    source: int
    law: str
    compute_time: float  # s
    sliding_surface: list = field(default_factory=list)
    boundary_layer: list = field(default_factory=list)
    estimator_output: list = field(default_factory=list)
    estimator_error: list = field(default_factory=list)
    converged: bool = False
    convergence_step: int = -1
    search_iterations: int = 0
    emergency: bool = False
    emergency_reason: str = ''


class _History:
    """Past outputs and inputs, newest first, for the estimator's input expressions."""

    def __init__(self, depth: int, n_outputs: int, n_inputs: int, y_initial) -> None:
        self.y = deque([np.zeros(n_outputs) for _ in range(depth)], maxlen=depth)
        self.u = deque([np.zeros(n_inputs) for _ in range(depth)], maxlen=depth)
        for i, row in enumerate(history_rows(y_initial, n_outputs)[1:depth]):
            self.y[i] = row.copy()

    def sampler(self, offset: int):
        """Sample accessor of :mod:`fda_plant.expr` as seen ``offset`` steps ago."""
        y, u = self.y, self.u

        def sample(kind: str, channel: int, lag: int) -> float:
            history = y if kind == 'y' else u
            return float(history[lag + offset][channel])
        return sample


class Regulator:
    """Per-step control decision from y(k) and the alarm of step k (case 1, SISO channels)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.model = make_model(scenario.plant_model, scenario.plant_params)
        self.nominal = NominalController(self.model, scenario.y_initial)
        self.y_desired = make_reference(scenario)
        self.law = scenario.law
        self.a = scenario.sliding_a
        self.dt = scenario.dt
        self.estimator_spec = scenario.estimator
        lags = [max(e.max_lag['y'], e.max_lag['u']) for e in scenario.estimator.inputs]
        depth = 2 + max([0] + lags)
        ny, nu = self.model.n_outputs, self.model.n_inputs
        self.history = _History(depth, ny, nu, scenario.y_initial)
        self.estimators: list[OnlineMlp] | None = None
        self.corrective = None
        self.estimator_start_step = -1
        self.estimator_diverged_step = -1
        self.u_limits = scenario.u_limits
        self.surface_bound = scenario.emergency_surface_bound
        self.saturation_steps = scenario.emergency_saturation_steps
        self._saturated_run = 0
        self.emergency_reason = ''      # latched once set
        self.emergency_step = -1
        self._predicted = None      # nominal-model prediction of y(k) made at k-1
        self._estimate = None       # NF made at k-1 for y(k)
        self._y_prev = history_rows(scenario.y_initial, ny)[1] if len(
            scenario.y_initial) > 1 else np.zeros(ny)

    def _start_estimator(self, step: int) -> None:
        spec = self.estimator_spec
        n_out = self.model.n_outputs
        self.estimators = [OnlineMlp(layers=spec.layers, learning_rate=spec.learning_rate,
                                     steps_per_sample=spec.steps_per_sample,
                                     seed=self.scenario.seed + channel,
                                     activation=spec.activation) for channel in range(n_out)]
        if self.law == 'corrective':
            c = self.scenario.corrective
            params = CorrectiveParams(eta0=c.eta0, epsilon=c.epsilon, delta=c.delta,
                                      window=c.window, d_estimate=c.d_estimate,
                                      d_low=c.d_range[0], d_high=c.d_range[1])
            self.corrective = [CorrectiveLaw(params, a=self.a, dt=self.dt)
                               for _ in range(n_out)]
        self.estimator_start_step = step

    def _inputs(self, offset: int) -> np.ndarray:
        sample = self.history.sampler(offset)
        return np.array([e(0, sample) for e in self.estimator_spec.inputs])

    def skip(self, step: int, y) -> None:
        """Take y(step) without deciding (real time: its fault status came too late). The
        plant holds the last command over this step, and the histories say so."""
        y = np.asarray(y, dtype=float)
        self.nominal.observe(y)
        self.history.y.appendleft(y.copy())
        held = self.history.u[0].copy()
        self.history.u.appendleft(held)
        self._y_prev = y
        free, gain = self.nominal.free_and_gain()
        self._predicted = free + gain @ held

    def decide(self, step: int, y, alarm: bool) -> Decision:
        start = time.perf_counter()
        y = np.asarray(y, dtype=float)
        self.nominal.observe(y)
        self.history.y.appendleft(y.copy())
        k = step
        yd, yd_prev = self.y_desired[k], self.y_desired[k - 1] if k > 0 else self.y_desired[0]
        yd_next = self.y_desired[k + 1]
        n_out = self.model.n_outputs
        surface = [sliding_surface(y_desired=yd, y_desired_prev=yd_prev, y=y[i],
                                   y_prev=self._y_prev[i], a=self.a, dt=self.dt)
                   for i in range(n_out)]
        self._y_prev = y
        if alarm and self.law != 'nominal' and self.estimators is None:
            self._start_estimator(k)

        free, gain = self.nominal.free_and_gain()
        decision = Decision(step=k, u=np.zeros(self.model.n_inputs),
                            y_desired_next=np.array([yd_next]), source=NOMINAL, law='nominal',
                            compute_time=0.0, sliding_surface=surface)
        if self.estimators is None:
            u = self.nominal.command([yd_next])
        else:
            u = self._accommodate(k, y, yd, yd_next, surface, free, gain, decision)
        decision.u = np.asarray(u, dtype=float)
        self._watch_controllability(k, surface, decision)
        self.history.u.appendleft(decision.u.copy())
        self._predicted = free + gain @ decision.u
        decision.compute_time = time.perf_counter() - start
        return decision

    def _watch_controllability(self, k: int, surface, decision: Decision) -> None:
        """Latch an emergency when the plant leaves the controllable region (Fig. 3.2): |S|
        past its bound, or the actuator at a limit for ``saturation_steps`` steps in a row."""
        low, high = self.u_limits
        u = decision.u
        at_limit = bool(np.any((u <= low) | (u >= high)) or not np.all(np.isfinite(u)))
        self._saturated_run = self._saturated_run + 1 if at_limit else 0
        if not self.emergency_reason:
            reason = ''
            if any(not abs(s) <= self.surface_bound for s in surface):
                reason = f'|S| exceeded {self.surface_bound:g} at step {k}'
            elif self._saturated_run >= self.saturation_steps:
                reason = f'actuator at its limit for {self._saturated_run} steps at step {k}'
            elif self.estimator_diverged_step >= 0:
                reason = f'estimator diverged at step {self.estimator_diverged_step}'
            if reason:
                self.emergency_reason, self.emergency_step = reason, k
        decision.emergency = bool(self.emergency_reason)
        decision.emergency_reason = self.emergency_reason

    def _accommodate(self, k, y, yd, yd_next, surface, free, gain, decision) -> np.ndarray:
        n_out = self.model.n_outputs
        # fy(k) = y(k) - nominal prediction, the failure output that entered y(k); its inputs are
        # those of step k-1, hence offset 1.
        errors, estimates = [], []
        if self._predicted is not None:
            fy = y - self._predicted
            x_prev = self._inputs(1)
            for i, net in enumerate(self.estimators):
                errors.append(float(net.train(x_prev, [fy[i]])[0]))  # fy - nfy before update
        x_now = self._inputs(0)
        estimates = [float(net.predict(x_now)[0]) for net in self.estimators]
        if not all(map(math.isfinite, estimates + errors)):
            # A diverged estimator must not reach the actuator: the nominal law takes over.
            self.estimator_diverged_step = k if self.estimator_diverged_step < 0 else \
                self.estimator_diverged_step
            return self.nominal.command([yd_next])
        decision.estimator_output = estimates
        decision.estimator_error = errors
        decision.source = REGULATOR
        decision.law = self.law
        g = np.diag(gain) if gain.shape[0] == gain.shape[1] else gain[:, 0]
        u = np.zeros(self.model.n_inputs)
        if self.law == 'first':  # (3.30)
            for i in range(n_out):
                target = first_law_target(y_desired_next=yd_next, y_desired=yd, y=y[i],
                                          a=self.a, dt=self.dt)
                u[i] = (target - free[i] - estimates[i]) / g[i]
            return u
        u1 = self.nominal.command([yd_next])  # (4.3)
        for i, law in enumerate(self.corrective):
            if errors:
                law.observe(k, surface=surface[i], tracking_error=yd - y[i],
                            identification_error=errors[i])
            u[i] = u1[i] + law.corrective_input(surface=surface[i], estimate=estimates[i],
                                                gain_g=g[i])
        decision.boundary_layer = [law.boundary_layer for law in self.corrective]
        decision.convergence_step = self.corrective[0].convergence_step
        decision.converged = decision.convergence_step >= 0
        return u
