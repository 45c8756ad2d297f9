"""A lock-step run of a scenario without ROS: the same core objects the nodes call, in the
same order (plant sample k -> detector -> regulator -> plant). A graph run of the scenario gives
the same y and u bit for bit; use this for tuning, tests and batch studies."""
from __future__ import annotations

import dataclasses

import numpy as np
from fda_core.codes import MODE_HELD, STATUS_UNANTICIPATED
from fda_diagnosis.diagnosis import DiagnosisCore
from fda_diagnosis.stage import DetectionStage
from fda_plant.build import make_plant
from fda_plant.loop import PlantLoop
from fda_regulator.regulator import Regulator

from .scenario import Scenario

# what simulate() records of the regulator's decision of every step k < N, (N, ny) each
DECISION_VECTORS = ('estimator_output', 'estimator_error', 'sliding_surface', 'boundary_layer')


def simulate(scenario: Scenario) -> dict:
    """Arrays of a lock-step run: ``y`` (N+1, ny), ``y_desired`` (N+1, ny), ``u`` (N, nu),
    ``alarm``, ``metric`` (N+1,), ``first_alarm_step``, ``failure_output`` (N+1, ny),
    ``estimator_output``, ``estimator_error`` (N, ny; NaN where none),
    ``sliding_surface``, ``boundary_layer`` (N, ny; NaN where none), ``convergence_step``,
    ``estimator_start_step``, ``compute_time`` (N,) s, ``search_iterations``,
    ``inequality_held``, ``searched``, ``source`` (N,)."""
    loop = PlantLoop(make_plant(scenario.plant_setup), steps=scenario.run.steps, realtime=False)
    stage = DetectionStage(scenario.detection_setup)
    regulator = Regulator(scenario.regulator_setup)
    # chapter VI: the diagnosis picks the source of every step (Fig. 6.2)
    diagnosis = DiagnosisCore(scenario.detection_setup) if scenario.diagnosis.enabled else None
    channel = stage.channels[0]
    n = scenario.run.steps
    sample = loop.last_sample
    out = _arrays(n, sample.y.shape[0], regulator.model.n_inputs, diagnosis)
    for k in range(n + 1):
        out['y'][k] = sample.y
        out['failure_output'][k] = sample.failure_output
        out['y_desired'][k] = stage.y_desired[k]
        # as the detector node does; the plant's own samples are never malformed
        status = stage.step(k, sample.y, sample.u_applied,
                            input_held=sample.command_mode == MODE_HELD)
        detection = status.detection
        out['sensor_fault'][k] = detection.sensor_fault
        out['alarm'][k] = detection.alarm
        out['metric'][k] = detection.metric
        d = None
        if diagnosis is not None:
            d = diagnosis.take(k, y=sample.y, u_previous=sample.u_applied, status=status)
            out['status'][k], out['matched'][k] = d.status, d.matched
            out['model_scores'][k] = d.scores
            out['signatures'][k] = diagnosis.signature_values()
            out['residual'][k] = sample.y[channel] - status.y_desired[channel]
        if k == n:
            break
        if d is None:
            decision = regulator.decide(k, sample.y, detection.first_alarm_step >= 0)
        else:
            decision = regulator.decide(k, sample.y, detection.alarm, status=d.status,
                                        matched=d.matched)
        _record_decision(out, k, decision)
        sample = loop.on_command(k, decision.u)
    out['first_alarm_step'] = detection.first_alarm_step
    out['estimator_start_step'] = regulator.first_estimator_step
    out['emergency_step'] = regulator.emergency_step
    out['emergency'] = regulator.emergency_reason or None
    out['convergence_step'] = (regulator.corrective[0].convergence_step
                               if regulator.corrective else -1)
    return out


def _arrays(n: int, ny: int, nu: int, diagnosis) -> dict:
    """The per-step arrays of :func:`simulate`, before the run."""
    out = {key: np.full((n + 1, ny), np.nan) for key in ('y', 'y_desired', 'failure_output')}
    for key in DECISION_VECTORS:
        out[key] = np.full((n, ny), np.nan)
    out['u'] = np.zeros((n, nu))
    out['alarm'] = np.zeros(n + 1, dtype=bool)
    out['metric'] = np.full(n + 1, np.nan)
    out['compute_time'] = np.zeros(n)
    out['search_iterations'] = np.zeros(n)
    out['inequality_held'] = np.zeros(n, dtype=bool)
    out['searched'] = np.zeros(n, dtype=bool)
    out['source'] = np.zeros(n, dtype=int)
    out['status'] = np.zeros(n + 1, dtype=int)
    out['sensor_fault'] = np.zeros(n + 1, dtype=bool)
    out['held'] = np.zeros(n, dtype=bool)
    out['estimator_fallback'] = np.zeros(n, dtype=bool)
    out['estimator_restarts'] = np.zeros(n, dtype=int)   # restarts so far, per step
    out['matched'] = [''] * (n + 1)
    out['residual'] = np.full(n + 1, np.nan)
    n_bank = len(diagnosis.names) if diagnosis else 0
    out['model_scores'] = np.full((n + 1, n_bank), np.nan)
    out['signatures'] = np.full((n + 1, n_bank), np.nan)
    out['model_names'] = list(diagnosis.names) if diagnosis else []
    return out


def _record_decision(out: dict, k: int, decision) -> None:
    """The regulator's decision of step k into :func:`simulate`'s arrays."""
    out['u'][k] = decision.u
    out['compute_time'][k] = decision.compute_time
    out['search_iterations'][k] = decision.search_iterations
    out['inequality_held'][k] = decision.inequality_held
    out['searched'][k] = decision.law == 'search'
    out['source'][k] = decision.source
    out['held'][k] = decision.sensor_fault
    out['estimator_fallback'][k] = decision.estimator_fallback
    out['estimator_restarts'][k] = decision.estimator_restarts
    for key in DECISION_VECTORS:
        values = getattr(decision, key)
        if values:
            out[key][k, :len(values)] = values


def compute_saving(scenario: Scenario, *, repeats: int = 7) -> dict:
    """What the post-failure bank saves (section 6.2.1.1): the regulator's compute from the
    first alarm on, with the bank and with it disabled (every alarm unanticipated), both runs
    offline on this machine.

    The timing measures the same work both ways and holds from run to run: a lock-step run is
    bit-identical every time, so step k does the same work in each of ``repeats`` repeats and
    its cost is the least of its timings (load and scheduling only ever add time); and the two
    runs alternate (bank, baseline, baseline, bank, ...), so a slow stretch of a shared machine
    falls on both alike (timed one after the other, it falls on one of them and can flip the
    sign of the saving).

    Returns the ``summary.json`` keys ``compute_saving_vs_unanticipated`` (1 - with / without,
    every step from the alarm on), ``online_compute_saving_vs_unanticipated`` (the same over
    the UNANTICIPATED steps only: the cost the text counts, its diagnosis and post-failure
    actions being "ignorable"), ``regulator_compute_s_offline`` and
    ``regulator_compute_s_baseline`` (the two totals, s), ``compute_repeats``,
    ``unanticipated_steps`` and ``unanticipated_steps_baseline`` (steps driven by the on-line
    regulator, warm-up included), ``step_saving_vs_unanticipated`` (1 - their ratio, exact) and
    ``baseline_bounded``.
    """
    no_bank = dataclasses.replace(scenario.diagnosis.bank, use_bank=False)
    baseline = dataclasses.replace(
        scenario, diagnosis=dataclasses.replace(scenario.diagnosis, bank=no_bank))
    pair = (scenario, baseline)
    runs, times = [None, None], [[], []]
    repeats = max(1, repeats)
    for r in range(repeats):
        for i in ((0, 1) if r % 2 == 0 else (1, 0)):
            out = simulate(pair[i])
            if runs[i] is None:
                runs[i] = out
            times[i].append(out['compute_time'])
    with_bank, without = runs
    first = without['first_alarm_step']
    if first < 0:
        return {'compute_saving_vs_unanticipated': None}
    t_bank, t_base = (np.min(t, axis=0)[first:] for t in times)
    # steps the diagnosis handed to the on-line regulator (UNANTICIPATED), warm-up included
    online = with_bank['status'][first:-1] == STATUS_UNANTICIPATED
    online_base = without['status'][first:-1] == STATUS_UNANTICIPATED
    steps, base_steps = int(np.count_nonzero(online)), int(np.count_nonzero(online_base))

    def saving(cost, base):
        return round(1.0 - cost / base, 4) if base > 0 else None
    cost, base = float(t_bank.sum()), float(t_base.sum())
    return {
        'compute_saving_vs_unanticipated': saving(cost, base),
        'online_compute_saving_vs_unanticipated': saving(float(t_bank[online].sum()),
                                                         float(t_base[online_base].sum())),
        'regulator_compute_s_offline': round(cost, 6),
        'regulator_compute_s_baseline': round(base, 6),
        'compute_repeats': repeats,
        'unanticipated_steps': steps,
        'unanticipated_steps_baseline': base_steps,
        'step_saving_vs_unanticipated': saving(steps, base_steps),
        'baseline_bounded': bool(np.all(np.abs(without['y']) < scenario.plant.output_limit)),
    }
