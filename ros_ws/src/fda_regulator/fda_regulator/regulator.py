"""The regulator's decision for each step (Fig. 3.2): which source drives the plant, with what
u(k), and the state of the on-line estimator and control law behind it.

Healthy plant: the nominal controller ((4.3), (4.9) or an off-line NN controller). From the
first alarm on, with ``law`` 'first', 'corrective' or 'search', an on-line estimator NF is
initialized and trained every step on fy(k) = y(k) - (nominal-model prediction of y(k)), and u(k)
comes from (3.30), (3.51)-(3.56) (case 1), or the gradient search (3.10)-(3.15) through the
nominal model and the estimator (cases 2-4, steps 6-10 at the end of chapter III).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from fda_plant.build import make_reference
from fda_core.codes import MEASUREMENT_OK, SOURCE_NOMINAL, SOURCE_POST_FAILURE, SOURCE_REGULATOR
from fda_core.history import SignalHistory
from fda_plant.scenario import Scenario
from fda_plant.sensors import measurement_status

from .emergency import EmergencyMonitor
from .estimator import OnlineMlp
from .laws import CorrectiveLaw, CorrectiveParams
from .lmbr import LmbrOptions, WindowEstimator

from fda_core.nominal import make_nominal
from fda_core.input_map import InputMap
from .post_failure import PostFailureBank
from .search import search_control
from .source_selection import SourceSelection
from fda_core.sliding import first_law_target, sliding_surface
from .supervisor import (RESTART_SEED_STRIDE, EstimatorSupervisor, PatternWindow)

# ControlCommand source constants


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
    inequality_held: bool = False   # (3.8)/(3.9) held at the searched u(k)
    emergency: bool = False
    emergency_reason: str = ''
    sensor_fault: bool = False       # y(k) unusable: the last command held, nothing trained
    estimator_fallback: bool = False  # the estimator diverged: the nominal controller drives
    fallback_reason: str = ''
    estimator_restarts: int = 0      # restarts of the on-line estimator so far (count)
    restart_reason: str = ''         # why and at which step the last one came


class Regulator:
    """Per-step control decision from y(k) and the alarm of step k.

    Case 1 ('first', 'corrective'): one estimator and one law per controlled output, input i
    steering controlled output i. Cases 2-4 ('search'): estimators (one per controlled output,
    or one shared network) trained by back-propagation or by LM with Bayesian regularization on
    a time-shifting window, and u(k) searched through the nominal model plus the estimator.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.model = scenario.model()
        self.a = scenario.sliding_a
        self.dt = scenario.dt
        self.controlled = list(self.model.controlled_outputs)
        ny, nu = self.model.n_outputs, self.model.n_inputs
        self.nominal, self.nominal_model = self._nominal_parts(scenario)
        self.y_desired = make_reference(scenario)
        self.law = scenario.law
        self.estimator_spec = spec = scenario.estimator
        lags = [max(e.max_lag['y'], e.max_lag['u'])
                for group in spec.inputs for e in group]
        lags += [max(e.max_lag['y'], e.max_lag['u']) for e in self._model_inputs()]
        depth = 2 + max([0] + lags)
        self.history = SignalHistory(depth, ny, nu, scenario.y_initial)
        self.depth = depth
        # sensor faults: a bad y(k) never enters the histories, and the estimator trains again
        # only once every sample of its training pattern is a real measurement
        self.output_range = scenario.output_range
        self.sensor_fault_steps = 0
        self._clean_steps = depth
        # estimator divergence (non-finite numbers, u(k) beyond the actuator limits
        # divergence_steps steps in a row, the innovation test): a restart on the recent
        # window; with no restart left, the nominal controller (latched)
        self.supervisor = EstimatorSupervisor(scenario.supervisor,
                                              divergence_steps=spec.divergence_steps,
                                              u_limits=scenario.u_limits)
        self._patterns: list = []   # back-propagation: each network's recent patterns
        self.fallback_reason = ''
        self.fallback_step = -1
        self.blocked_commands = 0   # non-finite commands replaced before leaving the regulator
        # estimator inputs: at offset 0 for nfy(k+1) (u(k) the candidate), offset 1 to train
        self.estimator_inputs = [InputMap(group, nu) for group in spec.inputs]
        self.estimators: list | None = None
        self.corrective = None
        self.estimator_start_step = -1     # the last (re)start
        self.first_estimator_step = -1     # the first start
        self.estimator_diverged_step = -1
        self.samples_seen = 0
        self._target_block: list = []   # fy samples of the current target_average block
        self._block_target = None       # the last block's mean fy, the training target
        self._first_block = True        # the first block is not full yet: the mean so far
        self._zero_jacobian = np.zeros((len(self.controlled), nu))
        self.u_limits = scenario.u_limits
        self.emergency = EmergencyMonitor(surface_bound=scenario.emergency_surface_bound,
                                          saturation_steps=scenario.emergency_saturation_steps,
                                          u_limits=scenario.u_limits)
        self._predicted = None      # nominal-model prediction of y(k) made at k-1
        self.post_failure_bank = PostFailureBank(scenario, n_outputs=ny, n_inputs=nu,
                                                 nominal=self.nominal, history=self.history,
                                                 free_gain=self._free_gain)
        self.sources = SourceSelection(self.post_failure_bank)
        self._warm_up()

    def _warm_up(self) -> None:
        """Exercise the estimator's code once at start-up on a throwaway network (its own
        seed, nothing kept): the first use in a process costs about 10 ms (lazy imports, first
        calls), which in real time would land on the step of the alarm, when it matters most."""
        if self.law == 'nominal':
            return
        spec = self.estimator_spec
        x = np.zeros(spec.layers[0])
        target = np.zeros(spec.layers[-1])
        if spec.type == 'lmbr':
            net = WindowEstimator(layers=spec.layers, window=2, seed=0, min_samples=1)
            net.add(x, target)
            net.fit()
        else:
            net = OnlineMlp(layers=spec.layers, learning_rate=spec.learning_rate,
                            steps_per_sample=1, seed=0, activation=spec.activation)
            net.train(x, target)
        net.predict(x)

    def _nominal_parts(self, scenario: Scenario):
        return make_nominal(scenario, self.model)

    def _model_inputs(self):
        return getattr(self.nominal_model, 'input_expressions', ()) + getattr(
            self.nominal, 'input_expressions', ())

    def _new_estimators(self, seed: int) -> list:
        """Fresh networks, one per controlled output (or one shared), network i seeded by
        ``seed + i``."""
        spec = self.estimator_spec
        n_nets = 1 if spec.shared else len(self.controlled)
        if spec.type == 'lmbr':
            options = LmbrOptions(max_iterations=spec.max_iterations,
                                  regularization=spec.regularization,
                                  min_gradient=spec.min_gradient,
                                  objective_tolerance=spec.objective_tolerance,
                                  damping=spec.damping,
                                  initial_beta=spec.initial_beta,
                                  challenge_collapsed=spec.challenge_collapsed)
            # fitted from its first sample on (the window fills while it learns); it drives
            # u(k) once ``warmup`` samples are in
            return [WindowEstimator(layers=spec.layers, window=spec.window, seed=seed + i,
                                    options=options, min_samples=1) for i in range(n_nets)]
        # An error beyond twice the output bound says nothing about a failure the plant
        # survives, and back-propagated it overflows the weights: the step is clipped there.
        return [OnlineMlp(layers=spec.layers, learning_rate=spec.learning_rate,
                          steps_per_sample=spec.steps_per_sample, seed=seed + i,
                          activation=spec.activation,
                          error_limit=2.0 * self.scenario.output_limit)
                for i in range(n_nets)]

    def _start_estimator(self, step: int, y: np.ndarray) -> None:
        spec = self.estimator_spec
        self.estimators = self._new_estimators(self.scenario.seed)
        self._patterns = ([PatternWindow(spec.window) for _ in self.estimators]
                          if spec.type == 'backprop' else [])
        self.supervisor.start()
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
        self._target_block, self._block_target, self._first_block = [], None, True
        self.fallback_reason = ''   # a fresh estimator
        if self.first_estimator_step < 0:
            self.first_estimator_step = step
        self.samples_seen = 0

    def _take_applied(self, step: int, u_applied) -> None:
        if u_applied is None or self._predicted is None:
            return
        applied = np.asarray(u_applied, dtype=float)
        if applied.shape != self.history.u[0].shape or not _all_finite(applied):
            return  # not what a plant applies: keep the command the regulator sent
        if applied.tolist() == self.history.u[0].tolist():
            return
        # y(k-1) is still the newest sample: redo N^y(k) with what the plant really applied, as
        # at step k-1 (before u(k-1) entered the history)
        self.history.u.popleft()
        self.nominal_model.begin(step - 1, self.history.sampler(0))
        self._predicted = self.nominal_model.predict(applied)[0]
        self.history.u.appendleft(applied.copy())

    def skip(self, step: int, y, u_applied=None) -> None:
        """Take y(step) without deciding (real time: its fault status came too late). The
        plant holds the last command over this step, and the histories say so."""
        self._take_applied(step, u_applied)
        if self._measurement(y) != MEASUREMENT_OK:
            y = self._substitute()
            self._clean_steps = 0
        else:
            self._clean_steps += 1
        self._observe(y)
        held = self.history.u[0].copy()
        self._predicted = self._predict_nominal(step, held)
        self.history.u.appendleft(held)

    def _measurement(self, y) -> int:
        return measurement_status(y, self.output_range, n_outputs=self.model.n_outputs)

    def _substitute(self) -> np.ndarray:
        """What stands in the histories for an unusable y(k): the nominal model's prediction
        of it, else y(k-1). It keeps the histories one row per step; the estimator is not
        trained on any pattern holding it (see :attr:`depth`)."""
        predicted = self._predicted
        if predicted is not None and np.all(np.isfinite(predicted)):
            return np.array(predicted, dtype=float)
        return self.history.y[0].copy()

    def _hold(self, step: int, u_applied, start: float) -> Decision:
        """y(k) is a sensor fault (NaN, infinite, out of the sensor's range): hold the last
        command, train nothing, and keep the bad sample out of every history."""
        self._take_applied(step, u_applied)
        self._observe(self._substitute())
        self._step = step
        self._clean_steps = 0
        self.sensor_fault_steps += 1
        held = self.history.u[0].copy()
        if not np.all(np.isfinite(held)):
            held = np.zeros_like(held)
        held = np.minimum(np.maximum(held, self.u_limits[0]), self.u_limits[1])
        self._predicted = self._predict_nominal(step, held)
        self.history.u.appendleft(held.copy())
        decision = Decision(step=step, u=held, y_desired_next=self._reference(step + 1),
                            source=self.sources.last_source, law='hold', compute_time=0.0,
                            sensor_fault=True, estimator_fallback=bool(self.fallback_reason),
                            fallback_reason=self.fallback_reason,
                            emergency=self.emergency.active,
                            emergency_reason=self.emergency.reason)
        decision.compute_time = time.perf_counter() - start
        return decision

    def _reference(self, k: int) -> np.ndarray:
        return self.y_desired[min(max(k, 0), len(self.y_desired) - 1)]

    def _diverge(self, k: int, why: str) -> None:
        """The estimator diverged with no restart left: the nominal controller takes over
        (latched until a fresh estimator starts), and the emergency says so."""
        if not self.fallback_reason:
            self.fallback_reason, self.fallback_step = f'{why} at step {k}', k
        if self.estimator_diverged_step < 0:
            self.estimator_diverged_step = k

    def _restart_estimators(self, k: int, why: str) -> bool:
        """Replace the diverged estimator by fresh networks fitted on the recent window
        (:mod:`fda_regulator.supervisor`); False (and the nominal fallback) when no restart
        is left."""
        supervisor = self.supervisor
        if supervisor.exhausted:
            self._diverge(k, why)
            return False
        supervisor.restarted(k, why)
        fresh = self._new_estimators(self.scenario.seed
                                     + RESTART_SEED_STRIDE * supervisor.restarts)
        fits = supervisor.spec.restart_fits
        for i, net in enumerate(fresh):
            if isinstance(net, WindowEstimator):
                xs, ts = self.estimators[i].samples()
                for x, t in zip(xs.copy(), ts.copy()):
                    net.add(x, t)
                for _ in range(fits):
                    net.fit()
            else:
                for _ in range(fits):
                    for x, t in self._patterns[i]:
                        net.train(x, t)
        self.estimators = fresh
        return True

    def _observe(self, y) -> np.ndarray:
        """Take y(k) into every history: the nominal controller's, the post-failure
        controllers' and the regulator's own. Returns y as an array."""
        y = np.asarray(y, dtype=float)
        self.nominal.observe(y)
        self.post_failure_bank.observe(y)
        self.history.y.appendleft(y.copy())
        return y

    def _predict_nominal(self, k: int, u: np.ndarray) -> np.ndarray:
        """N^y(k+1) at u(k) (all outputs); call with y(k) in the history, u(k) not yet."""
        self.nominal_model.begin(k, self.history.sampler(0))
        return self.nominal_model.predict(u)[0]

    def decide(self, step: int, y, alarm: bool, *, status: int | None = None,
               matched: str = '', u_applied=None) -> Decision:
        """u(k) from y(k) and the health of step k: the alarm (Fig. 3.2), or with the
        multiple-model FDA of chapter VI the diagnosis ``status`` and ``matched`` bank model,
        which pick the one source that drives the plant (Fig. 6.1). ``u_applied``: the u(k-1)
        the plant reports it applied (in real time it holds the last command over a missed
        deadline), so the estimator never trains on a command that did not act."""
        start = time.perf_counter()
        if self._measurement(y) != MEASUREMENT_OK:
            return self._hold(step, u_applied, start)
        self._clean_steps += 1
        self._take_applied(step, u_applied)
        y = self._observe(y)
        k = self._step = step
        yd = self._reference(k)
        yd_prev = self._reference(k - 1)
        yd_next = self._reference(k + 1)
        y_prev = self.history.y[1]  # y(k-1): the history's y(0), y(-1), ... rows
        surface = [sliding_surface(y_desired=yd[c], y_desired_prev=yd_prev[c], y=y[c],
                                   y_prev=y_prev[c], a=self.a, dt=self.dt)
                   for c in self.controlled]
        selection = self.sources.select(alarm=alarm, status=status, matched=matched)
        if not selection.keep_estimator:
            self.estimators = self.corrective = None  # a fresh one on the next entry
        if selection.unanticipated and self.law != 'nominal' and self.estimators is None:
            self._start_estimator(k, y)

        self.nominal_model.begin(k, self.history.sampler(0))
        decision = Decision(step=k, u=np.zeros(self.model.n_inputs), y_desired_next=yd_next,
                            source=SOURCE_NOMINAL, law='nominal', compute_time=0.0,
                            sliding_surface=surface)
        source = self.sources.source(selection, regulator_running=(
            self.estimators is not None and not self.fallback_reason))
        if source == SOURCE_POST_FAILURE:
            u = selection.action(k, yd_next, yd)
            decision.source, decision.law = SOURCE_POST_FAILURE, selection.law
        elif source == SOURCE_NOMINAL:
            u = self.nominal.command(yd_next, yd, free_gain=self._free_gain())
        else:
            u = self._accommodate(k, y, yd, yd_next, surface, decision)
        u = np.asarray(u, dtype=float)
        if decision.source == SOURCE_REGULATOR:
            why = self.supervisor.check_command(u)
            if why:
                self._restart_estimators(k, why)
        if not _all_finite(u):
            # No NaN or inf ever leaves the regulator: the nominal law, else the last command.
            self.blocked_commands += 1
            u = np.asarray(self.nominal.command(yd_next, yd, free_gain=self._free_gain()),
                           dtype=float)
            if not _all_finite(u):
                u = self.history.u[0].copy()
            decision.source, decision.law = SOURCE_NOMINAL, 'nominal'
        decision.estimator_fallback = bool(self.fallback_reason)
        decision.fallback_reason = self.fallback_reason
        decision.estimator_restarts = self.supervisor.restarts
        decision.restart_reason = self.supervisor.last_reason
        # The actuator limits bind the command here already: the plant would clip it anyway, and
        # the nominal prediction behind fy(k+1) must use the u the plant really applies, or the
        # estimator learns the clipping as a failure.
        decision.u = np.minimum(np.maximum(u, self.u_limits[0]), self.u_limits[1])
        self.sources.last_source = decision.source
        self.emergency.update(k, surface, u, diverged_step=self.estimator_diverged_step)
        decision.emergency = self.emergency.active
        decision.emergency_reason = self.emergency.reason
        self._predicted = self.nominal_model.predict(decision.u)[0]
        self.history.u.appendleft(decision.u.copy())
        decision.compute_time = time.perf_counter() - start
        return decision

    @property
    def emergency_reason(self) -> str:
        """Why and at which step the emergency came ('' none; :class:`EmergencyMonitor`)."""
        return self.emergency.reason

    @property
    def emergency_step(self) -> int:
        """The step of the emergency (-1 none)."""
        return self.emergency.step

    def _free_gain(self):
        return getattr(self.nominal_model, 'free_gain', None)

    def _train(self, y: np.ndarray, k: int) -> list:
        """One training step on fy(k) = y(k) - N^y(k): the failure output that entered y(k),
        with the inputs of step k-1 (offset 1). Returns fy - nfy per controlled output, from
        the estimator before this update."""
        if self._predicted is None:
            return []
        fy = (y - self._predicted)[self.controlled]
        if self.estimator_spec.target_average > 1:
            fy = self._averaged_target(fy)
        sampler = self.history.sampler(1)
        errors = []
        for i, net in enumerate(self.estimators):
            inputs = self.estimator_inputs[i]
            inputs.begin(k - 1, sampler)
            x = inputs.values(self.history.u[0])  # u(k-1): the u(k) of that pattern
            target = fy if self.estimator_spec.shared else fy[i:i + 1]
            if isinstance(net, WindowEstimator):
                errors.extend((target - net.predict(x)).tolist())
                net.add(x, target)
                if net.ready:
                    net.fit()
            else:
                errors.extend(net.train(x, target).tolist())
                self._patterns[i].add(x, target)
        self.samples_seen += 1
        return errors

    def _averaged_target(self, fy: np.ndarray) -> np.ndarray:
        """Chapter V: the target is the mean of fy over every ``target_average`` steps, which
        quiets the measurement noise. A block's mean is the target until the next block is
        full ("computed ... every 10 time steps"); before the first block is full, the mean
        of the samples so far."""
        block = self._target_block
        block.append(fy)
        full = len(block) == self.estimator_spec.target_average
        if self._first_block or full:
            self._block_target = np.mean(block, axis=0)
        if full:
            self._target_block = []
            self._first_block = False
        return self._block_target

    def _estimate(self, k: int, u: np.ndarray, *, jacobian: bool = False):
        """nfy(k+1) at the candidate u(k) for the controlled outputs, shape (n_c,), and its
        derivative d nfy / d u(k), shape (n_c, n_u), if asked (else None)."""
        if len(self.estimators) == 1:  # the common case, without the stacking below
            net, inputs = self.estimators[0], self.estimator_inputs[0]
            x = inputs.values(u)
            if not jacobian:
                return net.predict(x), None
            if not inputs.depends_on_u:
                return net.predict(x), self._zero_jacobian
            out, dx = net.input_jacobian(x)
            return out, dx @ inputs.u_jacobian(u)
        values, jacs = [], []
        for net, inputs in zip(self.estimators, self.estimator_inputs):
            x = inputs.values(u)
            if jacobian and inputs.depends_on_u:
                out, dx = net.input_jacobian(x)
                jacs.append(dx @ inputs.u_jacobian(u))
            else:
                out = net.predict(x)
                jacs.append(np.zeros((out.shape[0], self.model.n_inputs)))
            values.append(out)
        return np.concatenate(values), np.vstack(jacs) if jacobian else None

    def _accommodate(self, k, y, yd, yd_next, surface, decision) -> np.ndarray:
        # after a sensor fault, train only on patterns made of real measurements
        errors = self._train(y, k) if self._clean_steps >= self.depth else []
        sampler = self.history.sampler(0)
        for inputs in self.estimator_inputs:
            inputs.begin(k, sampler)
        u_nominal = self.nominal.command(yd_next, yd, free_gain=self._free_gain())
        if self.samples_seen < self.estimator_spec.warmup:
            # Section 4.2.1: the search starts once the window holds its j samples.
            decision.estimator_error = errors
            return self._warm_up_command(k, yd_next, yd, u_nominal, decision)
        held_estimate = self._supervised_estimate(k, errors)
        if held_estimate is None:
            # A diverged estimator must not reach the actuator: the nominal law takes over.
            decision.estimator_fallback = True
            return u_nominal
        estimates = held_estimate.tolist()
        decision.estimator_error = errors
        decision.source = SOURCE_REGULATOR
        decision.law = self.law
        controlled = self.controlled
        if self.law == 'search':
            return self._search(k, y, yd, yd_next, surface, u_nominal, held_estimate, decision)
        decision.estimator_output = estimates
        free, gain = self.nominal_model.free_gain
        if self.law == 'first':  # (3.30), with the first-law target whatever the nominal law
            targets = self.nominal.targets(yd_next, yd, law='sliding')
            return self.nominal.solve(targets - free[controlled] - np.array(estimates), gain)
        u = u_nominal  # u1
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

    def _warm_up_command(self, k, yd_next, yd, u_nominal, decision) -> np.ndarray:
        """What drives the plant while the estimator collects its first samples
        (:meth:`SourceSelection.while_warming_up`): a post-failure action, else the nominal
        controller's ``u_nominal``."""
        selection = self.sources.while_warming_up()
        if selection is None:
            return u_nominal
        decision.source, decision.law = SOURCE_POST_FAILURE, selection.law
        return selection.action(k, yd_next, yd)

    def _supervised_estimate(self, k: int, errors: list):
        """nfy(k+1) at u(k-1), shape (n_c,), from an estimator the supervisor passed: one
        that diverged (non-finite numbers, the innovation test on ``errors``) is first
        restarted on its window. None when it diverged with no restart left."""
        held_estimate, _ = self._estimate(k, self._held_u())
        why = self.supervisor.check_numbers(held_estimate.tolist() + errors, self.estimators)
        if not why and errors:
            why = self.supervisor.trained(errors)
        if not why:
            return held_estimate
        if not self._restart_estimators(k, why):
            return None
        held_estimate, _ = self._estimate(k, self._held_u())
        if self.supervisor.check_numbers(held_estimate.tolist(), self.estimators):
            self._diverge(k, why)   # not even a fresh fit on the window is finite
            return None
        return held_estimate

    def _held_u(self) -> np.ndarray:
        return self.history.u[0]

    def _search(self, k, y, yd, yd_next, surface, u_nominal, held_estimate,
                decision) -> np.ndarray:
        """Steps 8-9: search u(k) until (3.8)/(3.9) holds, u converges or the limit is hit.
        ``held_estimate``: nfy(k+1) at u(k-1), shape (n_c,)."""
        controlled = self.controlled
        gain = self.a + 1.0 / self.dt
        desire = np.array([first_law_target(y_desired_next=yd_next[c], y_desired=yd[c],
                                            y=y[c], a=self.a, dt=self.dt)
                           for c in controlled])                        # (3.10)
        band = np.abs(np.asarray(surface)) / gain
        model = self.nominal_model
        everything = controlled == list(range(self.model.n_outputs))

        tried = []   # (u, nfy) of every candidate: the one kept is reported without recomputing

        def predict(u):
            n_hat, dn = model.predict(u)
            nfy, dnf = self._estimate(k, u, jacobian=True)
            tried.append((u, nfy))
            if everything:
                return n_hat + nfy, dn + dnf                            # (3.14), (3.15)
            return n_hat[controlled] + nfy, dn[controlled] + dnf

        spec = self.scenario.search
        if spec.start == 'compensated':
            # the nominal controller aimed at Desire(k) - nfy(k+1), nfy taken at u(k-1): the
            # case-1 law (3.30) as a starting point; the search corrects for nfy's u-dependence
            u0 = self.nominal.command_for(desire - held_estimate, free_gain=self._free_gain())
        elif spec.start == 'nominal':
            u0 = u_nominal
        else:
            u0 = self._held_u()
        result = search_control(predict, u0, desire=desire, band=band, spec=spec,
                                u_limits=self.u_limits)
        # result.u is one of the arrays the search passed to predict (search_control)
        estimates = next(nfy for u, nfy in reversed(tried) if u is result.u)
        decision.estimator_output = estimates.tolist()
        decision.search_iterations = result.iterations
        decision.inequality_held = result.held
        return result.u


def _all_finite(values: np.ndarray) -> bool:
    """No NaN or inf in a small 1-d array (a tenth of np.all(np.isfinite()) at this size)."""
    return all(map(math.isfinite, values.tolist()))
