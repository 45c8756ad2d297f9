"""The regulator's decision for each step (Fig. 3.2): which source drives the plant, with what
u(k), and the state of the on-line estimator and control law behind it.

Healthy plant: the nominal controller ((4.3), (4.9) or an off-line NN controller). From the
first alarm on, with ``law`` 'first', 'corrective' or 'search', an on-line estimator NF is
initialized and trained every step on fy(k) = y(k) - (nominal-model prediction of y(k)), and u(k)
comes from (3.30), (3.51)-(3.56) (case 1), or the gradient search (3.10)-(3.15) through the
nominal model and the estimator (cases 2-4, steps 6-10 at the end of chapter III). With
``law`` 'tde' or 'adrc' no NN estimator runs: a training-free estimate of the failure as a
lumped disturbance (:class:`~fda_regulator.disturbance.DisturbanceSource`: time-delay
estimation, or the extended state observer of ADRC), which observes from step 1 on, is
cancelled through the same inversions from the first alarm on. With ``law`` 'nf_tde' NF runs
and the law cancels NF's estimate plus an estimate of what NF misses from the residual
(:class:`~fda_regulator.disturbance.ResidualCorrection`).

:class:`Regulator` composes the parts, each step in this order: the measurement (a sensor
fault holds the last command), :class:`~fda_regulator.source_selection.SourceSelection` (which
source drives), NF (:class:`~fda_regulator.online_estimator.OnlineEstimator`) under
:class:`~fda_regulator.estimator_supervision.EstimatorSupervision` and the control law
(:class:`~fda_regulator.online_law.OnlineLaw`), then
:class:`~fda_regulator.emergency.EmergencyMonitor`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from fda_core.codes import MEASUREMENT_OK, SOURCE_NOMINAL, SOURCE_POST_FAILURE, SOURCE_REGULATOR
from fda_core.delegate import delegate
from fda_core.history import SignalHistory
from fda_core.nominal import make_nominal
from fda_core.sliding import sliding_surface
from fda_plant.build import make_reference
from fda_plant.sensors import measurement_status

from .disturbance import make_correction, make_disturbance_source
from .emergency import EmergencyMonitor
from .estimator_supervision import EstimatorSupervision
from .online_estimator import OnlineEstimator, warm_up_code
from .online_law import OnlineLaw
from .post_failure import PostFailureBank
from .source_selection import SourceSelection
from .spec import RegulatorSetup

# law 'nf_tde' with an analytic nominal model: a residual standard deviation below this
# fraction of the reference's peak is not measurement noise (finer than a 13-bit sensor
# resolves) but the model's rounding
NOISE_RESOLUTION = 1e-4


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
    estimator_output: list = field(default_factory=list)  # nfy(k+1), or d_hat(k) ('tde', 'adrc')
    estimator_error: list = field(default_factory=list)   # fy(k) - nfy(k), or rho(k) - d_hat(k-1)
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

    Attributes
    ----------
    history : SignalHistory
        y(k), y(k-1), ... and u(k-1), u(k-2), ... as the regulator saw and sent them,
        ``depth`` rows each.
    depth : int
        Rows of the history: enough for every estimator and nominal-model input. After a
        sensor fault NF trains again once ``depth`` clean samples are in.
    step : int
        The step of the last decision (-1 before the first).
    estimator : OnlineEstimator
        NF; ``estimator.networks`` is None while it does not run (always, under 'tde' and
        'adrc').
    disturbance : DisturbanceSource or None
        Laws 'tde', 'adrc': the lumped-disturbance estimate the law cancels (None for the
        others).
    supervision : EstimatorSupervision
        NF's warm-up, restarts and divergence.
    online_law : OnlineLaw
        The on-line regulator's control law.
    sources : SourceSelection
        Which source drives each step; ``post_failure_bank`` its actions.
    emergency : EmergencyMonitor
        The latched emergency of Fig. 3.2.
    sensor_fault_steps, blocked_commands : int
        Steps held on a sensor fault; non-finite commands replaced before they left.
    """

    def __init__(self, setup: RegulatorSetup) -> None:
        self.setup = setup
        self.model = setup.plant.make_model()
        self.a = setup.regulator.nominal.a
        self.dt = setup.plant.dt
        self.controlled = list(self.model.controlled_outputs)
        ny, nu = self.model.n_outputs, self.model.n_inputs
        self.nominal, self.nominal_model = make_nominal(
            setup.regulator.nominal, model=self.model, y_initial=setup.plant.y_initial,
            dt=setup.plant.dt, path=setup.run.path)
        self.y_desired = make_reference(setup)
        self.law = setup.regulator.law
        self.estimator_spec = spec = setup.regulator.estimator
        self.u_limits = setup.plant.u_limits
        self.depth = self._history_depth()
        self.history = SignalHistory(self.depth, ny, nu, setup.plant.y_initial)
        self.step = -1
        # Sensor faults: a bad y(k) never enters the histories, and NF trains again only once
        # every sample of its training pattern is a real measurement.
        self.output_range = setup.plant.output_range
        self.sensor_fault_steps = 0
        self._clean_steps = self.depth
        self.blocked_commands = 0
        self._predicted = None      # nominal-model prediction of y(k) made at k-1
        self.estimator = OnlineEstimator(spec, n_controlled=len(self.controlled), n_inputs=nu,
                                         seed=setup.run.seed,
                                         error_limit=2.0 * setup.plant.output_limit)
        self.disturbance = make_disturbance_source(setup.regulator,
                                                   n_channels=len(self.controlled), dt=self.dt)
        self.correction = make_correction(
            setup.regulator, n_channels=len(self.controlled), dt=self.dt,
            noise_floor=self._noise_floor())
        self._residual = None       # rho(k) of the controlled outputs (None: not usable)
        self.supervision = EstimatorSupervision(setup.regulator.supervisor, warmup=spec.warmup,
                                                divergence_steps=spec.divergence_steps,
                                                u_limits=setup.plant.u_limits)
        self.online_law = OnlineLaw(setup, nominal=self.nominal,
                                    nominal_model=self.nominal_model,
                                    controlled=self.controlled, n_outputs=ny)
        emergency = setup.regulator.emergency
        self.emergency = EmergencyMonitor(surface_bound=emergency.surface_bound,
                                          saturation_steps=emergency.saturation_steps,
                                          u_limits=setup.plant.u_limits)
        self.post_failure_bank = PostFailureBank(setup, n_outputs=ny, n_inputs=nu,
                                                 nominal=self.nominal, history=self.history,
                                                 free_gain=self._free_gain)
        self.sources = SourceSelection(self.post_failure_bank)
        if self.law != 'nominal' and self.disturbance is None:
            warm_up_code(spec)

    def _noise_floor(self) -> np.ndarray:
        """Law 'nf_tde': the least residual variance taken as measurement noise per
        controlled output, (NOISE_RESOLUTION x the reference's peak)^2 (plant units^2), with
        an analytic nominal model; 0 with an NN one, whose fit error the correction's filter
        must smooth as it does noise (case 4, 4.4.2: the filter holds 5 of 5 seeds, the
        deadbeat level 2 of 5)."""
        if self.setup.regulator.nominal.model != 'analytic':
            return np.zeros(len(self.controlled))
        peak = np.max(np.abs(self.y_desired[:, self.controlled]), axis=0)
        return (NOISE_RESOLUTION * peak) ** 2

    def _history_depth(self) -> int:
        """2 + the largest lag of any estimator or nominal-model input."""
        model_inputs = getattr(self.nominal_model, 'input_expressions', ()) + getattr(
            self.nominal, 'input_expressions', ())
        lags = [max(e.max_lag['y'], e.max_lag['u'])
                for group in self.estimator_spec.inputs for e in group]
        lags += [max(e.max_lag['y'], e.max_lag['u']) for e in model_inputs]
        return 2 + max([0] + lags)

    # -------------------------------------------------- what the node and the runs read
    @property
    def estimators(self) -> list | None:
        """NF's networks (None while it does not run)."""
        return self.estimator.networks

    @property
    def estimator_start_step(self) -> int:
        """The step of NF's last (re)start, or of the disturbance estimate's last engagement
        (-1 none)."""
        return (self.disturbance or self.estimator).start_step

    @property
    def first_estimator_step(self) -> int:
        """The step of NF's first start, or of the disturbance estimate's (-1 none)."""
        return (self.disturbance or self.estimator).first_start_step

    @property
    def online_running(self) -> bool:
        """The on-line regulator's estimate runs: NF, or the engaged disturbance source."""
        return (self.disturbance or self.estimator).running

    corrective = delegate('online_law.corrective', "Law 'corrective': the CorrectiveLaw of "
                          'each controlled output while NF runs (None otherwise).')
    supervisor = delegate('supervision.supervisor', "The supervisor's tests and restart count "
                          '(``restarts``, ``last_reason``).')
    fallback_reason = delegate('supervision.fallback_reason', "Why NF diverged with no "
                               "restart left ('' while it may drive).")
    fallback_step = delegate('supervision.fallback_step', 'The step of that divergence (-1 '
                             'none).')
    emergency_reason = delegate('emergency.reason', "Why and at which step the emergency came "
                                "('' none).")
    emergency_step = delegate('emergency.step', 'The step of the emergency (-1 none).')

    # ------------------------------------------------------------------------ the step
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
        self._observe_disturbance(y)
        k = self.step = step
        yd = self._reference(k)
        yd_prev = self._reference(k - 1)
        yd_next = self._reference(k + 1)
        y_prev = self.history.y[1]  # y(k-1): the history's y(0), y(-1), ... rows
        surface = [sliding_surface(y_desired=yd[c], y_desired_prev=yd_prev[c], y=y[c],
                                   y_prev=y_prev[c], a=self.a, dt=self.dt)
                   for c in self.controlled]
        selection = self.sources.select(alarm=alarm, status=status, matched=matched)
        self._follow(selection, k, y)

        self.nominal_model.begin(k, self.history.sampler(0))
        decision = Decision(step=k, u=np.zeros(self.model.n_inputs), y_desired_next=yd_next,
                            source=SOURCE_NOMINAL, law='nominal', compute_time=0.0,
                            sliding_surface=surface)
        source = self.sources.source(selection, regulator_running=(
            self.online_running and not self.supervision.fallen_back))
        if source == SOURCE_POST_FAILURE:
            u = selection.action(k, yd_next, yd)
            decision.source, decision.law = SOURCE_POST_FAILURE, selection.law
        elif source == SOURCE_NOMINAL:
            u = self.nominal.command(yd_next, yd, free_gain=self._free_gain())
        else:
            u = self._accommodate(k, y, yd, yd_next, surface, decision)
        u = np.asarray(u, dtype=float)
        if decision.source == SOURCE_REGULATOR:
            self.supervision.check_command(
                k, u, self.estimator if self.disturbance is None else None)
        u = self._finite_command(u, yd_next, yd, decision)
        decision.estimator_fallback = self.supervision.fallen_back
        decision.fallback_reason = self.supervision.fallback_reason
        decision.estimator_restarts = self.supervisor.restarts
        decision.restart_reason = self.supervisor.last_reason
        # The actuator limits bind the command here already: the plant would clip it anyway, and
        # the nominal prediction behind fy(k+1) must use the u the plant really applies, or the
        # estimator learns the clipping as a failure.
        decision.u = np.minimum(np.maximum(u, self.u_limits[0]), self.u_limits[1])
        self.sources.last_source = decision.source
        self.emergency.update(k, surface, u, diverged_step=self.supervision.diverged_step)
        decision.emergency = self.emergency.active
        decision.emergency_reason = self.emergency.reason
        self._predicted = self.nominal_model.predict(decision.u)[0]
        self.history.u.appendleft(decision.u.copy())
        decision.compute_time = time.perf_counter() - start
        return decision

    def skip(self, step: int, y, u_applied=None) -> None:
        """Take y(step) without deciding (real time: its fault status came too late). The
        plant holds the last command over this step, and the histories say so."""
        self._take_applied(step, u_applied)
        if self._measurement(y) != MEASUREMENT_OK:
            y = self._substitute()
            self._clean_steps = 0
        else:
            self._clean_steps += 1
        self._observe_disturbance(self._observe(y))
        held = self.history.u[0].copy()
        self._predicted = self._predict_nominal(step, held)
        self.history.u.appendleft(held)

    def _follow(self, selection, k: int, y: np.ndarray) -> None:
        """Start or stop the on-line regulator's estimate as the health of step k asks: a
        selection that drops it (the diagnosis recognized the failure) stops NF, its law and
        the disturbance source; an unanticipated one starts them if they do not run."""
        if not selection.keep_estimator:
            self.estimator.stop()   # a fresh one on the next entry
            self.online_law.stop()
            if self.disturbance is not None:
                self.disturbance.stop()
        if selection.unanticipated and self.law != 'nominal' and not self.online_running:
            self._start_estimator(k, y)

    def _start_estimator(self, step: int, y: np.ndarray) -> None:
        """A fresh NF at ``step`` (the first alarm, a new unanticipated episode), or the
        disturbance source engaged, its supervision and its control law started over."""
        if self.disturbance is not None:
            self.disturbance.start(step)
        else:
            self.estimator.start(step)
        if self.correction is not None:
            self.correction.start()
        self.supervision.start()
        self.online_law.start(y)

    def _finite_command(self, u: np.ndarray, yd_next, yd, decision: Decision) -> np.ndarray:
        """No NaN or inf ever leaves the regulator: the nominal law replaces such a u(k),
        else the last command."""
        if _all_finite(u):
            return u
        self.blocked_commands += 1
        u = np.asarray(self.nominal.command(yd_next, yd, free_gain=self._free_gain()),
                       dtype=float)
        if not _all_finite(u):
            u = self.history.u[0].copy()
        decision.source, decision.law = SOURCE_NOMINAL, 'nominal'
        return u

    # ------------------------------------------------- measurements and the histories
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
        self.step = step
        self._clean_steps = 0
        self._observe_disturbance(None)   # no residual: the estimate is held
        self.sensor_fault_steps += 1
        held = self.history.u[0].copy()
        if not np.all(np.isfinite(held)):
            held = np.zeros_like(held)
        held = np.minimum(np.maximum(held, self.u_limits[0]), self.u_limits[1])
        self._predicted = self._predict_nominal(step, held)
        self.history.u.appendleft(held.copy())
        decision = Decision(step=step, u=held, y_desired_next=self._reference(step + 1),
                            source=self.sources.last_source, law='hold', compute_time=0.0,
                            sensor_fault=True, estimator_fallback=self.supervision.fallen_back,
                            fallback_reason=self.supervision.fallback_reason,
                            emergency=self.emergency.active,
                            emergency_reason=self.emergency.reason)
        decision.compute_time = time.perf_counter() - start
        return decision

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

    def _observe(self, y) -> np.ndarray:
        """Take y(k) into every history: the nominal controller's, the post-failure
        controllers' and the regulator's own. Returns y as an array."""
        y = np.asarray(y, dtype=float)
        self.nominal.observe(y)
        self.post_failure_bank.observe(y)
        self.history.y.appendleft(y.copy())
        return y

    def _observe_disturbance(self, y: np.ndarray | None) -> None:
        """Laws 'tde', 'adrc': the residual rho(k) = y(k) - N^y(k) (the prediction made at
        k-1 with the applied u(k-1)) of the controlled outputs into the disturbance source,
        every step; held (no correction) while the history is not clean, as NF trains only on
        patterns of real measurements. Law 'nf_tde': rho(k) kept for the correction, and
        before the first alarm taken into its noise estimate."""
        source = self.disturbance
        self._residual = None
        if source is None and self.correction is None or self._predicted is None:
            return
        if y is None or self._clean_steps < self.depth:
            (source or self.correction).hold()
            return
        self._residual = (y - self._predicted)[self.controlled]
        if source is not None:
            source.observe(self._residual)
        else:
            self.correction.calibrate(self._residual)

    def _predict_nominal(self, k: int, u: np.ndarray) -> np.ndarray:
        """N^y(k+1) at u(k) (all outputs); call with y(k) in the history, u(k) not yet."""
        self.nominal_model.begin(k, self.history.sampler(0))
        return self.nominal_model.predict(u)[0]

    def _reference(self, k: int) -> np.ndarray:
        return self.y_desired[min(max(k, 0), len(self.y_desired) - 1)]

    def _free_gain(self):
        return getattr(self.nominal_model, 'free_gain', None)

    # ------------------------------------------------------------ the on-line regulator
    def _accommodate(self, k, y, yd, yd_next, surface, decision) -> np.ndarray:
        """u(k) of the on-line regulator: NF trained on fy(k), then, once it is warm and
        passed its supervision, the law ``self.law`` with its estimate; under 'tde' and
        'adrc' the disturbance estimate instead (:meth:`_cancel`)."""
        if self.disturbance is not None:
            return self._cancel(k, y, yd, yd_next, surface, decision)
        estimator = self.estimator
        # after a sensor fault, train only on patterns made of real measurements
        errors = self._train(y, k) if self._clean_steps >= self.depth else []
        estimator.begin(k, self.history.sampler(0))
        u_nominal = self.nominal.command(yd_next, yd, free_gain=self._free_gain())
        if self.supervision.warming_up(estimator):
            # Section 4.2.1: the search starts once the window holds its j samples.
            decision.estimator_error = errors
            return self._warm_up_command(k, y, yd, yd_next, surface, u_nominal, decision)
        held_estimate = self.supervision.supervised_estimate(k, errors, estimator,
                                                             self.history.u[0])
        if held_estimate is None:
            # A diverged estimator must not reach the actuator: the nominal law takes over.
            return u_nominal
        decision.estimator_error = errors
        decision.source = SOURCE_REGULATOR
        decision.law = self.law
        if self.correction is not None:
            return self.online_law.combined(
                k, y, yd, yd_next, surface, u_nominal=u_nominal, held_estimate=held_estimate,
                correction=self._correct(errors, held_estimate if self.online_law.exact(
                    estimator) else None), noisy=self.correction.noisy,
                estimator=estimator,
                u_held=self.history.u[0], decision=decision)
        return self.online_law.command(k, y, yd, yd_next, surface, u_nominal=u_nominal,
                                       held_estimate=held_estimate, errors=errors,
                                       estimator=estimator, u_held=self.history.u[0],
                                       decision=decision)

    def _cancel(self, k, y, yd, yd_next, surface, decision) -> np.ndarray:
        """u(k) of laws 'tde' and 'adrc': the nominal model inverted with the disturbance
        estimate d_hat(k) on top (:meth:`OnlineLaw.cancel`). A non-finite estimate has
        diverged: the nominal controller drives, latched until the next engagement, as after
        NF's divergence."""
        u_nominal = self.nominal.command(yd_next, yd, free_gain=self._free_gain())
        estimate = self.disturbance.estimate
        if not _all_finite(estimate):
            self.supervision.diverge(k, 'disturbance estimate not finite')
            return u_nominal
        decision.estimator_error = self.disturbance.innovation
        decision.source = SOURCE_REGULATOR
        decision.law = self.law
        return self.online_law.cancel(k, y, yd, yd_next, surface, estimate=estimate,
                                      u_nominal=u_nominal, u_held=self.history.u[0],
                                      decision=decision)

    def _train(self, y: np.ndarray, k: int) -> list:
        """One training step of NF on fy(k) = y(k) - N^y(k): the failure output that entered
        y(k), with the inputs of step k-1 (offset 1). Returns fy - nfy per controlled output,
        from the estimator before this update."""
        if self._predicted is None:
            return []
        fy = (y - self._predicted)[self.controlled]
        return self.estimator.train(k, fy, self.history.sampler(1), self.history.u[0])

    def _correct(self, errors: list | None, nf_next=None) -> np.ndarray:
        """Law 'nf_tde': the shift s of (D.5) from rho(k), NF_prev(k) = the target NF trained
        on less ``errors`` (NF's estimate of it before the update) and ``nf_next`` NF(k+1) at
        u(k-1); ``errors`` None while NF does not drive (NF_prev = 0, s = c(k)). c(k) held
        without a usable rho(k). ``nf_next`` None (the search of cases 2-4, whose LM-BR NF is
        fitted on its window, and whose u-dependence is what holds case 4): w = 1."""
        if self._residual is None:
            return self.correction.estimate
        nf_previous = None if errors is None else (
            np.asarray(self.estimator.last_target, dtype=float) - np.asarray(errors))
        return self.correction.update(self._residual, nf_previous, nf_next)

    def _warm_up_command(self, k, y, yd, yd_next, surface, u_nominal, decision) -> np.ndarray:
        """What drives the plant while the estimator collects its first samples
        (:meth:`SourceSelection.while_warming_up`): a post-failure action, else under law
        'nf_tde' the filtered time-delay estimate alone (NF = 0 in (D.3)), else the nominal
        controller's ``u_nominal``."""
        selection = self.sources.while_warming_up()
        if selection is None and self.correction is not None:
            decision.source, decision.law = SOURCE_REGULATOR, self.law
            return self.online_law.cancel(k, y, yd, yd_next, surface,
                                          estimate=self._correct(None), u_nominal=u_nominal,
                                          u_held=self.history.u[0], decision=decision)
        if selection is None:
            return u_nominal
        decision.source, decision.law = SOURCE_POST_FAILURE, selection.law
        return selection.action(k, yd_next, yd)


def _all_finite(values: np.ndarray) -> bool:
    """No NaN or inf in a small 1-d array (a tenth of np.all(np.isfinite()) at this size)."""
    return all(map(math.isfinite, values.tolist()))
