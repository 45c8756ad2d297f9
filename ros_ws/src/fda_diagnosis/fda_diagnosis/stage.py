"""The detection stage, the one implementation the detector node, the offline lock-step run and
tuning share: y(k) and the applied u(k-1) in, the fault status of step k out. And the same
detection and diagnosis over a recorded series, vectorized over many settings at once."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from fda_core.codes import MEASUREMENT_OK
from fda_core.delegate import delegate
from fda_plant.build import make_reference
from fda_plant.sensors import measurement_status

from .detectors import (Detection, cusum_evaluations, detector_evaluations, held_alarms,
                        nominal_predictor, scenario_detector)
from .diagnosis import (DiagnosisCore, decide_series, evaluation_steps, held_statuses,
                        signature_errors)
from .spec import DetectionSetup


@dataclass(frozen=True)
class StageOutput:
    """The detection stage's outcome of step k: what a FaultStatus message carries."""

    detection: Detection
    y_desired: np.ndarray   # what y(k) was compared with: y_d(k), or ny(k) for (6.1)

    alarm = delegate('detection.alarm', 'The detector\'s alarm of step k.')
    measurement = delegate('detection.measurement', 'MEASUREMENT_* code of y(k).')
    sensor_fault = delegate('detection.sensor_fault', 'y(k) unusable (NaN, inf, out of range).')


class DetectionStage:
    """Nominal prediction, measurement check and detector of one run, step by step.

    The detector (:func:`fda_diagnosis.detectors.scenario_detector`: (3.57) or (6.1), or the
    CUSUM of the same signal; its forced alarm and start step) sees the controlled outputs
    only. A residual detector (6.1) compares y(k) with the nominal model's ny(k)
    (:class:`fda_core.nominal.NominalPredictor`, told whether y(k) is a usable measurement), a
    tracking one (3.57) with y_d(k).

    Parameters
    ----------
    setup : :class:`fda_diagnosis.spec.DetectionSetup`
    """

    def __init__(self, setup: DetectionSetup) -> None:
        self.detector = scenario_detector(setup)
        self.y_desired = make_reference(setup)
        residual = setup.detector.type.startswith('residual')
        self.predictor = nominal_predictor(setup) if residual else None
        model = setup.plant.make_model()
        self.channels = list(model.controlled_outputs)
        self.shape = (model.n_outputs, model.n_inputs)
        self.output_range = setup.plant.output_range
        self.steps = setup.run.steps
        self.malformed = 0  # samples of the wrong shape, or with a non-finite u(k-1): dropped

    def step(self, k: int, y, u_applied, *, input_held: bool = False) -> StageOutput | None:
        """The detection of step k from y(k) and the applied u(k-1); None for a malformed
        sample (not of the plant's shape, u(k-1) not finite, or past the run), which is
        dropped and counted. ``input_held``: u(k-1) was held over a missed deadline (see
        :meth:`fda_diagnosis.detectors.TrackingMseDetector.update`)."""
        y = np.asarray(y, dtype=float)
        u_applied = np.asarray(u_applied, dtype=float)
        if (y.shape != (self.shape[0],) or u_applied.shape != (self.shape[1],)
                or not np.all(np.isfinite(u_applied)) or k > self.steps):
            self.malformed += 1
            return None
        y_desired = self.y_desired[k]
        if self.predictor is not None:
            usable = measurement_status(y, self.output_range) == MEASUREMENT_OK
            y_desired = self.predictor.update(y, u_applied, usable=usable)
        detection = self.detector.update(k, y[self.channels], y_desired[self.channels],
                                         input_held=input_held)
        return StageOutput(detection=detection, y_desired=y_desired)


# -- over a recorded series -------------------------------------------------------------------

@dataclass(frozen=True)
class Setting:
    """One detector + diagnosis setting replayed over a recorded series."""

    det_threshold: float    # lambda of (6.1), or the CUSUM's h
    det_window: int
    det_every: int
    diag_window: int
    diag_threshold: float   # NaN: every bank model keeps its own threshold
    confirm: int
    det_type: str = 'residual_mse'   # fda_diagnosis.spec.DIAGNOSIS_DETECTORS
    det_drift: float = 0.0           # the CUSUM's nu (residual_cusum only)


@dataclass
class Series:
    """A recorded run as the stages saw it; none of it depends on the settings replayed."""

    terms: np.ndarray            # (n,) the detector's window term of each step, NaN: left out
    rows: np.ndarray             # (n, n_models) signature_errors of each step (inf: not finite)
    pushed: np.ndarray           # (n,) bool: the diagnosis took the sample (its row counts)
    bank_thresholds: np.ndarray  # (n_models,) each bank model's own threshold
    use_bank: bool
    forced_alarm_step: int       # -1: none
    names: list                  # the bank models, bank order
    signal: np.ndarray | None = None  # (n,) the residual s(k) = y(k) - ny(k) the CUSUM takes,
    #                                   NaN: left out; None: not recorded (no CUSUM replay)

    @property
    def steps(self) -> int:
        return int(self.terms.shape[0])


def record_series(setup: DetectionSetup, y, u_previous) -> Series:
    """The series of a recorded run: y(0) ... y(n - 1) (n, n_outputs) and the u(k - 1) the
    plant applied before each (n, n_inputs; row 0: what step 0 carries), through the
    scenario's :class:`DetectionStage` and the nominal and signature side of its
    :class:`fda_diagnosis.diagnosis.DiagnosisCore`, exactly as the nodes compute them.

    Raises
    ------
    ValueError
        A sample the detection stage drops (see :meth:`DetectionStage.step`).
    """
    y = np.asarray(y, dtype=float)
    u_previous = np.asarray(u_previous, dtype=float)
    stage, core = DetectionStage(setup), DiagnosisCore(setup)
    n = y.shape[0]
    terms = np.full(n, math.nan)
    signal = np.full(n, math.nan)
    rows = np.full((n, len(core.names)), math.inf)
    pushed = np.zeros(n, dtype=bool)
    for k in range(n):
        out = stage.step(k, y[k], u_previous[k])
        if out is None:
            raise ValueError(f'step {k}: a sample the detection stage drops (not of the '
                             "plant's shape, u(k-1) not finite, or past the run)")
        terms[k] = out.detection.error
        if out.detection.signal:
            signal[k], = out.detection.signal   # the diagnosis is SISO (DiagnosisCore)
        observed = core.observe(k, y=y[k], u_previous=u_previous[k],
                                nominal_prediction=out.y_desired,
                                usable=out.measurement == MEASUREMENT_OK)
        if observed is not None:
            rows[k] = signature_errors(*observed)
            pushed[k] = True
    bank = setup.diagnosis.bank
    return Series(terms=terms, rows=rows, pushed=pushed,
                  bank_thresholds=np.array([e.threshold for e in bank.entries], dtype=float),
                  use_bank=bool(bank.use_bank and core.names),
                  forced_alarm_step=int(setup.detector.forced_alarm_step),
                  names=list(core.names), signal=signal)


@dataclass
class Replay:
    """Decisions of a group of settings sharing a detector schedule, at the steps the status
    is decided."""

    points: np.ndarray     # indices into the settings list
    steps: np.ndarray      # (n_eval,) the steps the status is decided at
    alarm: np.ndarray      # (n_points, n_eval) bool: the detector's alarm there
    status: np.ndarray     # (n_points, n_eval) int8, held until the next decision
    matched: np.ndarray    # (n_points, n_eval) int16: bank index while ANTICIPATED, else -1


def replay_series(series: Series, settings) -> list:
    """Detection and diagnosis decisions of every setting over one series: what a run of
    :class:`DetectionStage` and :class:`fda_diagnosis.diagnosis.DiagnosisCore` with that
    setting decides from the same samples, bit for bit (same sums in the same order).

    The detector's metric is computed once per schedule (detector type, window, evaluation
    period; the CUSUM's for all drifts of a schedule at once), the signature scores once per
    diagnosis window and thresholds; the status logic of Fig. 6.2 then steps through the
    evaluations with numpy state arrays over all settings of a schedule.

    Returns
    -------
    list of :class:`Replay`, one per detector schedule.

    Raises
    ------
    ValueError
        A CUSUM setting over a series without its ``signal``.
    """
    settings = list(settings)
    n, m = series.steps, series.rows.shape[1]
    groups: dict = {}
    for i, s in enumerate(settings):
        groups.setdefault((s.det_type, s.det_window, s.det_every), []).append(i)
    out = []
    for (kind, window, every), members in groups.items():
        chosen = [settings[i] for i in members]
        steps = evaluation_steps(n, window, every, series.forced_alarm_step)
        steps = steps[series.pushed[steps]]
        alarm = _schedule_alarms(series, kind, window, every, chosen, steps)
        thresholds = [series.bank_thresholds if math.isnan(s.diag_threshold)
                      else np.full(m, s.diag_threshold) for s in chosen]
        status, matched = decide_series(
            series.rows, series.pushed, steps, alarm, windows=[s.diag_window for s in chosen],
            thresholds=np.array(thresholds).reshape(len(chosen), m),
            confirm=[s.confirm for s in chosen], use_bank=series.use_bank)
        out.append(Replay(points=np.array(members), steps=steps, alarm=alarm, status=status,
                          matched=matched))
    return out


def _schedule_alarms(series: Series, kind: str, window: int, every: int, chosen: list,
                     steps: np.ndarray) -> np.ndarray:
    """The detector's alarm (len(chosen), len(steps)) at ``steps`` for settings sharing the
    schedule (``kind``, ``window``, ``every``)."""
    forced = series.forced_alarm_step
    thresholds = [s.det_threshold for s in chosen]
    if kind == 'residual_mse':
        det_steps, metric = detector_evaluations(series.terms, window=window, every=every)
        return held_alarms(det_steps, metric, thresholds, steps, forced_alarm_step=forced)[0]
    if kind != 'residual_cusum':
        raise ValueError(f'no replay of the {kind!r} detector (the diagnosis runs on '
                         "'residual_mse' or 'residual_cusum')")
    if series.signal is None:
        raise ValueError('a CUSUM replay needs the recorded residual (Series.signal)')
    drifts = sorted({s.det_drift for s in chosen})
    det_steps, metric = cusum_evaluations(series.signal, drifts, window=window, every=every)
    alarm = np.zeros((len(chosen), steps.size), dtype=bool)
    for j, drift in enumerate(drifts):
        rows = [i for i, s in enumerate(chosen) if s.det_drift == drift]
        alarm[rows] = held_alarms(det_steps, metric[j], [thresholds[i] for i in rows], steps,
                                  forced_alarm_step=forced)[0]
    return alarm


def step_statuses(result: Replay, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The held status and matched index of every step 0 ... n - 1, (points, n)."""
    return held_statuses(result.steps, result.status, result.matched, n)
