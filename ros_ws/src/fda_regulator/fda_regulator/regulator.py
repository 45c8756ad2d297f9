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
from .laws import CorrectiveLaw, CorrectiveParams, sliding_surface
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
    """Per-step control decision from y(k) and the alarm of step k (case 1): one estimator and
    one law per controlled output, input i steering controlled output i."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.model = make_model(scenario.plant_model, scenario.plant_params)
        self.a = scenario.sliding_a
        self.dt = scenario.dt
        self.nominal = NominalController(self.model, scenario.y_initial, law=scenario.nominal_law,
                                         a=self.a, dt=self.dt)
        self.controlled = list(self.model.controlled_outputs)
        self.y_desired = make_reference(scenario)
        self.law = scenario.law
        self.estimator_spec = scenario.estimator
        lags = [max(e.max_lag['y'], e.max_lag['u'])
                for group in scenario.estimator.inputs for e in group]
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

    def _start_estimator(self, step: int, y: np.ndarray) -> None:
        spec = self.estimator_spec
        # One estimator per controlled output, seeded by the run's seed.
        self.estimators = [OnlineMlp(layers=spec.layers, learning_rate=spec.learning_rate,
                                     steps_per_sample=spec.steps_per_sample,
                                     seed=self.scenario.seed + i,
                                     activation=spec.activation)
                           for i in range(len(self.controlled))]
        if self.law == 'corrective':
            c = self.scenario.corrective
            self.corrective = []
            for channel in self.controlled:
                # Section 4.1.3: the failure can at most drain the tank, so the level bounds it.
                eta0 = (self.a + 1.0 / self.dt) * abs(y[channel]) if c.eta0_from_output \
                    else c.eta0
                params = CorrectiveParams(eta0=eta0, epsilon=c.epsilon, delta=c.delta,
                                          window=c.window, d_estimate=c.d_estimate,
                                          d_low=c.d_range[0], d_high=c.d_range[1])
                self.corrective.append(CorrectiveLaw(params, a=self.a, dt=self.dt))
        self.estimator_start_step = step

    def _inputs(self, group: int, offset: int) -> np.ndarray:
        sample = self.history.sampler(offset)
        return np.array([e(0, sample) for e in self.estimator_spec.inputs[group]])

    def skip(self, step: int, y) -> None:
        """Take y(step) without deciding (real time: its fault status came too late). The
        plant holds the last command over this step, and the histories say so."""
        y = np.asarray(y, dtype=float)
        self.nominal.observe(y)
        self.history.y.appendleft(y.copy())
        held = self.history.u[0].copy()
        self.history.u.appendleft(held)
        free, gain = self.nominal.free_and_gain()
        self._predicted = free + gain @ held

    def decide(self, step: int, y, alarm: bool) -> Decision:
        start = time.perf_counter()
        y = np.asarray(y, dtype=float)
        self.nominal.observe(y)
        self.history.y.appendleft(y.copy())
        k = step
        yd = self.y_desired[k]
        yd_prev = self.y_desired[k - 1] if k > 0 else self.y_desired[0]
        yd_next = self.y_desired[k + 1]
        y_prev = self.history.y[1]  # y(k-1): the history's y(0), y(-1), ... rows
        surface = [sliding_surface(y_desired=yd[c], y_desired_prev=yd_prev[c], y=y[c],
                                   y_prev=y_prev[c], a=self.a, dt=self.dt)
                   for c in self.controlled]
        if alarm and self.law != 'nominal' and self.estimators is None:
            self._start_estimator(k, y)

        free, gain = self.nominal.free_and_gain()
        decision = Decision(step=k, u=np.zeros(self.model.n_inputs), y_desired_next=yd_next,
                            source=NOMINAL, law='nominal', compute_time=0.0,
                            sliding_surface=surface)
        if self.estimators is None:
            u = self.nominal.command(yd_next, yd, free_gain=(free, gain))
        else:
            u = self._accommodate(k, y, yd, yd_next, surface, free, gain, decision)
        # The actuator limits bind the command here already: the plant would clip it anyway, and
        # the nominal prediction behind fy(k+1) must use the u the plant really applies, or the
        # estimator learns the clipping as a failure.
        u = np.asarray(u, dtype=float)
        decision.u = np.clip(u, *self.u_limits)
        self._watch_controllability(k, surface, decision, raw=u)
        self.history.u.appendleft(decision.u.copy())
        self._predicted = free + gain @ decision.u
        decision.compute_time = time.perf_counter() - start
        return decision

    def _watch_controllability(self, k: int, surface, decision: Decision, *, raw) -> None:
        """Latch an emergency when the plant leaves the controllable region (Fig. 3.2): |S|
        past its bound, or the law asking beyond an actuator limit ``saturation_steps`` steps in
        a row."""
        low, high = self.u_limits
        # plain floats: a few numpy calls here would cost more than the nominal law itself
        at_limit = any(not low <= v <= high for v in raw.tolist())  # NaN counts as beyond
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
        # fy(k) = y(k) - nominal prediction, the failure output that entered y(k); its inputs are
        # those of step k-1, hence offset 1.
        errors = []
        if self._predicted is not None:
            fy = y - self._predicted
            for i, (net, c) in enumerate(zip(self.estimators, self.controlled)):
                errors.append(float(net.train(self._inputs(i, 1), [fy[c]])[0]))  # fy - nfy
        estimates = [float(net.predict(self._inputs(i, 0))[0])
                     for i, net in enumerate(self.estimators)]
        if not all(map(math.isfinite, estimates + errors)):
            # A diverged estimator must not reach the actuator: the nominal law takes over.
            self.estimator_diverged_step = k if self.estimator_diverged_step < 0 else \
                self.estimator_diverged_step
            return self.nominal.command(yd_next, yd, free_gain=(free, gain))
        decision.estimator_output = estimates
        decision.estimator_error = errors
        decision.source = REGULATOR
        decision.law = self.law
        controlled = self.controlled
        if self.law == 'first':  # (3.30), with the first-law target whatever the nominal law
            targets = self.nominal.targets(yd_next, yd, law='sliding')
            return self.nominal.solve(targets - free[controlled] - np.array(estimates), gain)
        u = self.nominal.command(yd_next, yd, free_gain=(free, gain))  # u1
        g = gain[controlled]
        for i, (law, c) in enumerate(zip(self.corrective, controlled)):
            if errors:
                law.observe(k, surface=surface[i], tracking_error=yd[c] - y[c],
                            identification_error=errors[i])
            # u2 of (3.51); input i drives controlled output i (the models' diagonal G)
            u[i] += law.corrective_input(surface=surface[i], estimate=estimates[i],
                                         gain_g=g[i, i])
        decision.boundary_layer = [law.boundary_layer for law in self.corrective]
        decision.convergence_step = self.corrective[0].convergence_step
        decision.converged = decision.convergence_step >= 0
        return u
