"""Failure diagnosis against the post-failure model bank (chapter VI): signature matching (6.2)
and the system status of Fig. 6.2 (nominal, anticipated, unanticipated, false alarm)."""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from fda_core.codes import (MEASUREMENT_OK, STATUS_ANTICIPATED, STATUS_FALSE_ALARM, STATUS_NOMINAL,
                            STATUS_UNANTICIPATED)
from fda_core.errors import ExpressionError, FdaError, ScenarioError
from fda_core.expr import compile_expression
from fda_core.history import SignalHistory
from fda_core.nn_models import load_model

from .spec import DetectionSetup


def status_changes(status, matched) -> list:
    """(step, status, matched model) at step 0 and at every change of a recorded status
    sequence (``status`` and ``matched`` per step)."""
    changes = [(0, int(status[0]), matched[0])]
    for k in range(1, len(status)):
        if status[k] != status[k - 1] or matched[k] != matched[k - 1]:
            changes.append((k, int(status[k]), matched[k]))
    return changes


def evaluation_due(step: int, *, window: int, every: int) -> bool:
    """True at the steps a windowed detector evaluates: the first full window (k = omega - 1),
    then every ``every`` steps (chapter VI's (6.1): every omega steps)."""
    return step >= window - 1 and (step - window + 1) % every == 0


def evaluation_steps(n: int, window: int, every: int, forced: int = -1) -> np.ndarray:
    """The steps < n at which :func:`evaluation_due` holds, and the injected alarm's step
    ``forced`` (if in range): where :class:`DiagnosisCore` decides the status."""
    steps = np.arange(window - 1, n, every, dtype=np.int64)
    if 0 <= forced < n:
        steps = np.union1d(steps, [forced])
    return steps


def signature_errors(residual, signatures) -> np.ndarray:
    """(r(k) - pf_i(k))^2 of every bank model, inf where not finite: one row of the window of
    (6.2)."""
    sq = (residual - np.asarray(signatures, dtype=float)) ** 2
    return np.where(np.isfinite(sq), sq, np.inf)


@dataclass(frozen=True)
class Diagnosis:
    """Status of step k and the signature mismatch of every bank model (6.2)."""

    step: int
    status: int
    matched: str            # the bank model while ANTICIPATED, else ''
    scores: list = field(default_factory=list)   # Psi_fdiag_i (plant units^2), bank order
    evaluated: bool = False  # the status was (re)decided at this step


class Signatures:
    """pf_i(k) of every bank model: the failure output each would have put into y(k), from
    y(k-1), y(k-2), ... and u(k-1) (its expression or NN model at offset 1 of the history).

    Parameters
    ----------
    entries : sequence of :class:`fda_core.bank.BankEntry`
    n_inputs : int
        Plant inputs.
    """

    def __init__(self, entries, n_inputs: int, *, n_outputs: int = 1,
                 bank_path: str = '<bank>') -> None:
        self.names = [e.name for e in entries]
        self._models = []
        self.input_expressions = []
        for i, e in enumerate(entries):
            if e.signature is not None:
                self._models.append(('expr', e.signature, None))
                self.input_expressions.append(e.signature)
                continue
            field_name = f'bank[{i}].signature_model'
            try:
                net = load_model(e.signature_model, kind='post_failure_model')
                inputs = [compile_expression(name) for name in net.inputs]
            except (OSError, ValueError, FdaError) as err:
                raise ScenarioError(str(err), path=bank_path, field=field_name) from err
            for x in inputs:
                for kind, width in (('y', n_outputs), ('u', n_inputs)):
                    if x.channels[kind] >= width:
                        raise ScenarioError(f'input {x.source!r} of {e.signature_model} uses '
                                            f'{kind}{x.channels[kind] + 1}; the plant has '
                                            f'{width}', path=bank_path, field=field_name)
            if net.layers[-1] != 1:
                raise ScenarioError(f'{e.signature_model} has {net.layers[-1]} outputs; a '
                                    'signature has one', path=bank_path, field=field_name)
            self._models.append(('nn', net, inputs))
            self.input_expressions.extend(inputs)
        self.n_inputs = n_inputs
        self._domain_errors = (ExpressionError, ArithmeticError, ValueError)

    def evaluate(self, sampler, *, k: int = 0) -> np.ndarray:
        """pf_i for the sample accessor ``sampler(kind, channel, lag)`` already shifted to the
        step whose output the signature predicts, and that step's index ``k`` (the signature
        pf(k) predicts y(k) from step k-1: pass k-1). Shape (n_models,)."""
        values = np.empty(len(self._models))
        for i, (kind, model, inputs) in enumerate(self._models):
            try:
                if kind == 'expr':
                    values[i] = model(k, sampler)
                else:
                    values[i] = model.predict(np.array([e(k, sampler) for e in inputs]))[0]
            except self._domain_errors:   # a signature outside its domain matches nothing
                values[i] = np.nan
        return values


class Diagnoser:
    """The status logic of Fig. 6.2, decided at each detector evaluation.

    Alarm: compare the last ``window`` samples of the residual y - ny with each signature,
    Psi_i = sum (r - pf_i)^2 (6.2); the best match under its threshold is ANTICIPATED with that
    model, no match is UNANTICIPATED (the on-line regulator takes over). No alarm while a failure
    status holds: after ``confirm_windows`` quiet evaluations in a row (the text's "double
    check") the alarm was false: FALSE_ALARM for one evaluation period, then NOMINAL; while
    ANTICIPATED, only if the matched model no longer explains the residual either.

    Parameters
    ----------
    names : sequence of str
        Bank models, in bank order.
    thresholds : sequence of float
        Each model's threshold of Psi_i (plant units^2).
    window : int
        omega_fdiag (samples).
    confirm_windows : int
        Quiet evaluations that revoke an alarm.
    use_bank : bool
        False: every alarm is unanticipated (the baseline of the cost comparison).
    """

    def __init__(self, *, names, thresholds, window: int, confirm_windows: int = 2,
                 use_bank: bool = True) -> None:
        self.names = list(names)
        self.thresholds = np.asarray(thresholds, dtype=float)
        self.window = int(window)
        self.confirm_windows = int(confirm_windows)
        self.use_bank = use_bank and bool(self.names)
        self._sq = deque(maxlen=self.window)   # (r - pf_i)^2 per step, shape (n_models,)
        self.status = STATUS_NOMINAL
        self.matched = ''
        self._quiet = 0

    def update(self, step: int, *, residual: float, signatures, evaluate: bool,
               alarm: bool) -> Diagnosis:
        """Take the residual r(k) = y(k) - ny(k) and the signatures pf_i(k) of step k; decide
        the status when ``evaluate`` (the detector evaluated at k, with ``alarm``)."""
        self._sq.append(signature_errors(residual, signatures))
        scores = np.sum(self._sq, axis=0) if self._sq else np.zeros(len(self.names))
        if evaluate:
            self._decide(alarm, scores)
        return Diagnosis(step=step, status=self.status, matched=self.matched,
                         scores=scores.tolist(), evaluated=evaluate)

    def hold(self, step: int) -> Diagnosis:
        """Step k without a usable sample (a sensor fault): the status holds, the window is
        not touched."""
        scores = np.sum(self._sq, axis=0) if self._sq else np.zeros(len(self.names))
        return Diagnosis(step=step, status=self.status, matched=self.matched,
                         scores=scores.tolist(), evaluated=False)

    def _explains(self, name: str, scores: np.ndarray) -> bool:
        i = self.names.index(name)
        return bool(scores[i] < self.thresholds[i])

    def _decide(self, alarm: bool, scores: np.ndarray) -> None:
        if alarm:
            self._quiet = 0
            match = -1
            if self.use_bank and len(self._sq) == self.window:
                under = np.flatnonzero(scores < self.thresholds)
                if under.size:
                    match = int(under[np.argmin(scores[under])])
            if match >= 0:
                self.status, self.matched = STATUS_ANTICIPATED, self.names[match]
            else:
                self.status, self.matched = STATUS_UNANTICIPATED, ''
            return
        if self.status == STATUS_FALSE_ALARM:
            self.status, self.matched = STATUS_NOMINAL, ''
        elif self.status == STATUS_ANTICIPATED and self._explains(self.matched, scores):
            # a quiet residual that the matched model still explains (its signature is small
            # here too, e.g. 1 - exp(-0.7 |y(k) - y(k-1)|) on a flat stretch) revokes nothing
            self._quiet = 0
        elif self.status in (STATUS_ANTICIPATED, STATUS_UNANTICIPATED):
            self._quiet += 1
            if self._quiet >= self.confirm_windows:
                self.status, self.matched, self._quiet = STATUS_FALSE_ALARM, '', 0


# -- the same status logic over a recorded series, for many settings at once -----------------

def window_scores(rows: np.ndarray, ends: np.ndarray, window: int) -> np.ndarray:
    """The Diagnoser's ``np.sum(deque, axis=0)`` of the ``window`` rows up to each row index
    of ``ends`` (>= window - 1), (len(ends), n_models): a gather of the windows, summed in the
    same order."""
    out = np.empty((ends.size, rows.shape[1]))
    block = max(1, 2_000_000 // max(1, window * rows.shape[1]))
    offsets = np.arange(window) - window + 1
    for i in range(0, ends.size, block):
        idx = ends[i:i + block, None] + offsets
        out[i:i + block] = np.sum(rows[idx], axis=1)
    return out


def alarm_outcomes(rows, pushed, steps, *, window: int, thresholds,
                   use_bank: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What an alarm at each of ``steps`` decides, for one diagnosis window and thresholds:
    (under (len(steps), n_models): score under its threshold; status; matched bank index,
    -1 if none). ``rows`` (n, n_models): :func:`signature_errors` of every step, ``pushed``
    (n,): the row entered the window (the sample was usable); ``steps`` are pushed steps."""
    taken = np.flatnonzero(pushed)
    ends = np.searchsorted(taken, steps)          # row index of each step among the taken
    m = rows.shape[1]
    full = ends >= window - 1
    scores = np.full((steps.size, m), np.inf)
    if m and full.any():
        scores[full] = window_scores(np.ascontiguousarray(rows[taken]), ends[full], window)
    under = scores < np.asarray(thresholds, dtype=float)
    has = under.any(axis=1) & full & use_bank
    best = (np.argmin(np.where(under, scores, np.inf), axis=1) if m
            else np.zeros(steps.size, dtype=np.int64))
    status = np.where(has, STATUS_ANTICIPATED, STATUS_UNANTICIPATED)
    return under, status, np.where(has, best, -1)


def decide_series(rows, pushed, steps, alarm, *, windows, thresholds, confirm,
                  use_bank: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """:class:`Diagnoser` over a recorded series for many settings at once: the status and
    matched bank index (-1: none) at each evaluation step, (n_settings, len(steps)).

    ``rows`` (n, n_models) and ``pushed`` (n,) as in :func:`alarm_outcomes`; ``steps`` the
    evaluation steps (pushed ones, ascending); ``alarm`` (n_settings, len(steps)) the
    detector's alarm there; per setting its diagnosis ``windows``, ``thresholds``
    (n_settings, n_models) and ``confirm`` windows. Bit for bit the Diagnoser's decisions:
    the same sums in the same order."""
    rows = np.asarray(rows, dtype=float)
    steps = np.asarray(steps, dtype=np.int64)
    thresholds = np.asarray(thresholds, dtype=float).reshape(len(windows), rows.shape[1])
    use_bank = use_bank and rows.shape[1] > 0
    pairs: dict = {}
    for w, t in zip(windows, thresholds):
        pairs.setdefault((int(w), tuple(t.tolist())), len(pairs))
    pair = np.array([pairs[(int(w), tuple(t.tolist()))] for w, t in zip(windows, thresholds)],
                    dtype=np.int64)
    under = np.zeros((len(pairs), steps.size, max(rows.shape[1], 1)), dtype=bool)
    on_alarm = np.empty((len(pairs), steps.size), dtype=np.int64)
    on_alarm_model = np.empty((len(pairs), steps.size), dtype=np.int64)
    for (w, t), j in pairs.items():
        u, on_alarm[j], on_alarm_model[j] = alarm_outcomes(
            rows, pushed, steps, window=w, thresholds=np.array(t), use_bank=use_bank)
        under[j, :, :u.shape[1]] = u
    return status_logic(np.asarray(alarm, dtype=bool), pair, under, on_alarm, on_alarm_model,
                        np.asarray(confirm, dtype=np.int64))


def status_logic(alarm, pair, under, on_alarm, on_alarm_model, confirm):
    """Fig. 6.2 at every evaluation, vectorized over settings (axis 0): the rules of
    ``Diagnoser.update`` at its evaluations.

    ``alarm`` (g, e) the detector's decisions; ``pair`` (g,) each setting's (diagnosis window,
    thresholds) pair, indexing ``under`` (p, e, m) (score under its model's threshold),
    ``on_alarm`` (p, e) and ``on_alarm_model`` (p, e) (the status and model an alarm gives);
    ``confirm`` (g,) the quiet evaluations that revoke an alarm.
    """
    g, e = alarm.shape
    status = np.empty((g, e), dtype=np.int8)
    matched = np.empty((g, e), dtype=np.int16)
    st = np.full(g, STATUS_NOMINAL, dtype=np.int64)
    mt = np.full(g, -1, dtype=np.int64)
    quiet = np.zeros(g, dtype=np.int64)
    for j in range(e):
        a = alarm[:, j]
        explains = under[pair, j, np.maximum(mt, 0)]
        was_fa, was_ant = st == STATUS_FALSE_ALARM, st == STATUS_ANTICIPATED
        counts = (was_ant & ~explains) | (st == STATUS_UNANTICIPATED)
        q = np.where(counts, quiet + 1, np.where(was_ant & explains, 0, quiet))
        flip = counts & (q >= confirm)
        quiet_st = np.where(was_fa, STATUS_NOMINAL, np.where(flip, STATUS_FALSE_ALARM, st))
        quiet_mt = np.where(was_fa | flip, -1, mt)
        st = np.where(a, on_alarm[pair, j], quiet_st)
        mt = np.where(a, on_alarm_model[pair, j], quiet_mt)
        quiet = np.where(a | flip, 0, q)
        status[:, j] = st
        matched[:, j] = mt
    return status, matched


def held_statuses(steps, status, matched, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The status and matched index of every step 0 ... n - 1, (n_settings, n), from those
    decided at ``steps``: each holds until the next decision; NOMINAL before the first."""
    idx = np.searchsorted(steps, np.arange(n), side='right') - 1
    held = np.full((status.shape[0], n), STATUS_NOMINAL, dtype=np.int8)
    held_matched = np.full((status.shape[0], n), -1, dtype=np.int16)
    ok = idx >= 0
    held[:, ok] = status[:, idx[ok]]
    held_matched[:, ok] = matched[:, idx[ok]]
    return held, held_matched


class DiagnosisCore:
    """The diagnosis of one run, step by step: the history of y and u, the bank's signatures,
    and the :class:`Diagnoser`; what the diagnosis node and the offline run both call.

    Parameters
    ----------
    setup : :class:`fda_diagnosis.spec.DetectionSetup`
        Its ``diagnosis`` block and detector schedule; the bank diagnoses output 0 (the text's
        banks are SISO).
    """

    def __init__(self, setup: DetectionSetup) -> None:
        spec = setup.diagnosis
        model = setup.plant.make_model()
        if len(model.controlled_outputs) != 1:
            raise ScenarioError('the post-failure bank diagnoses single-output plants (the '
                                "text's banks); this plant has "
                                f'{len(model.controlled_outputs)} controlled outputs',
                                path=setup.run.path, field='diagnosis.enabled')
        self.signatures = Signatures(spec.bank.entries, model.n_inputs,
                                     n_outputs=model.n_outputs, bank_path=spec.bank.path)
        lags = [max(e.max_lag['y'], e.max_lag['u']) for e in self.signatures.input_expressions]
        self.history = SignalHistory(3 + max([0] + lags), model.n_outputs, model.n_inputs,
                                     setup.plant.y_initial)
        self.diagnoser = Diagnoser(names=self.signatures.names,
                                   thresholds=[e.threshold for e in spec.bank.entries],
                                   window=spec.window, confirm_windows=spec.confirm_windows,
                                   use_bank=spec.use_bank)
        self.window = setup.detector.window
        self.every = setup.detector.every
        self.forced_alarm_step = setup.detector.forced_alarm_step
        self.channel = model.controlled_outputs[0]

    @property
    def names(self) -> list:
        return self.signatures.names

    def step(self, k: int, *, y, u_previous, nominal_prediction, alarm: bool,
             usable: bool = True) -> Diagnosis:
        """Take y(k), the applied u(k-1), ny(k) and the detector's alarm of step k.
        ``usable`` False (the detector's sensor fault), or a sample of the wrong shape or not
        finite: the status holds (see :meth:`observe`). The status is decided at the steps of
        the detector's schedule (:func:`evaluation_due`) and at the injected alarm's step."""
        terms = self.observe(k, y=y, u_previous=u_previous,
                             nominal_prediction=nominal_prediction, usable=usable)
        if terms is None:
            return self.diagnoser.hold(k)
        due = evaluation_due(k, window=self.window, every=self.every) or \
            k == self.forced_alarm_step
        residual, signatures = terms
        return self.diagnoser.update(k, residual=residual, signatures=signatures, evaluate=due,
                                     alarm=alarm)

    def take(self, k: int, *, y, u_previous, status) -> Diagnosis:
        """:meth:`step` after the detection stage: ``status`` is its output of step k, a
        :class:`fda_diagnosis.stage.StageOutput` or the FaultStatus message carrying it (its
        ``y_desired``, ``alarm`` and ``measurement``)."""
        return self.step(k, y=y, u_previous=u_previous, nominal_prediction=status.y_desired,
                         alarm=status.alarm, usable=status.measurement == MEASUREMENT_OK)

    def observe(self, k: int, *, y, u_previous, nominal_prediction,
                usable: bool = True) -> tuple[float, np.ndarray] | None:
        """Push y(k) and u(k-1) into the history; (r(k), pf_i(k)) of a usable sample, else
        None: the history keeps y(k-1) in y(k)'s place, so no signature is computed from
        it."""
        y = np.asarray(y, dtype=float)
        u_previous = np.asarray(u_previous, dtype=float)
        nominal_prediction = np.asarray(nominal_prediction, dtype=float)
        last_y, last_u = self.history.y[0], self.history.u[0]
        self._k = k
        if not (usable and y.shape == last_y.shape and nominal_prediction.shape == last_y.shape
                and u_previous.shape == last_u.shape and np.all(np.isfinite(y))
                and np.all(np.isfinite(u_previous))
                and np.all(np.isfinite(nominal_prediction))):
            self.history.push_input(u_previous if u_previous.shape == last_u.shape
                                    and np.all(np.isfinite(u_previous)) else last_u.copy())
            self.history.push_output(last_y.copy())
            return None
        self.history.push_input(u_previous)
        self.history.push_output(y)
        residual = float(y[self.channel]) - float(nominal_prediction[self.channel])
        return residual, self.signatures.evaluate(self.history.sampler(1), k=k - 1)

    def signature_values(self, k: int | None = None) -> list:
        """pf_i(k) of the last step taken (or of step ``k``), bank order (for plots)."""
        k = getattr(self, '_k', 0) if k is None else k
        return self.signatures.evaluate(self.history.sampler(1), k=k - 1).tolist()


def replay_signatures(setup: DetectionSetup, y, u_applied) -> np.ndarray:
    """pf_i(k) of every bank model along a recorded run: ``y`` (N+1, ny) and the applied
    ``u_applied`` (N, nu), u(k-1) of each sample k >= 1. Shape (N+1, n_models); NaN where a
    row of the record is missing."""
    core = DiagnosisCore(setup)
    n = y.shape[0]
    out = np.full((n, len(core.names)), np.nan)
    zero = np.zeros(u_applied.shape[1] if u_applied.ndim == 2 else 1)
    for k in range(n):
        u = u_applied[k - 1] if k > 0 else zero
        if not (np.all(np.isfinite(y[k])) and np.all(np.isfinite(u))):
            core.history.push_input(np.nan_to_num(u))
            core.history.push_output(np.nan_to_num(y[k]))
            continue
        core.history.push_input(u)
        core.history.push_output(y[k])
        out[k] = core.signature_values(k)
    return out
