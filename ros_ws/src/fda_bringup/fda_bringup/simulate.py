"""A lock-step run of a scenario without ROS: the same core objects the nodes call, in the
same order (plant sample k -> detector -> regulator -> plant). A graph run of the scenario gives
the same y and u bit for bit; use this for tuning, tests and batch studies."""
from __future__ import annotations

import numpy as np
from fda_diagnosis.detectors import make_detector
from fda_plant.build import make_plant, make_reference
from fda_plant.loop import PlantLoop
from fda_plant.scenario import Scenario
from fda_regulator.regulator import Regulator


def simulate(scenario: Scenario) -> dict:
    """Arrays of a lock-step run: ``y`` (N+1, ny), ``y_desired`` (N+1, ny), ``u`` (N, nu),
    ``alarm``, ``metric`` (N+1,), ``first_alarm_step``, ``failure_output`` (N+1, ny),
    ``estimator_output``, ``estimator_error`` (N, ny; NaN where none),
    ``sliding_surface``, ``boundary_layer`` (N, ny; NaN where none), ``convergence_step``,
    ``estimator_start_step``, ``compute_time`` (N,) s, ``search_iterations``,
    ``inequality_held``, ``searched``, ``source`` (N,)."""
    loop = PlantLoop(make_plant(scenario), steps=scenario.steps, realtime=False)
    detector = make_detector(kind=scenario.detector_type, window=scenario.detector_window,
                             threshold=scenario.detector_threshold,
                             evaluate_every=scenario.detector_every,
                             forced_alarm_step=scenario.forced_alarm_step)
    y_desired = make_reference(scenario)
    regulator = Regulator(scenario)
    channels = regulator.controlled
    n = scenario.steps
    sample = loop.last_sample
    ny = sample.y.shape[0]
    out = {key: np.full((n + 1, ny), np.nan) for key in ('y', 'y_desired', 'failure_output')}
    for key in ('estimator_output', 'estimator_error', 'sliding_surface', 'boundary_layer'):
        out[key] = np.full((n, ny), np.nan)
    out['u'] = np.zeros((n, regulator.model.n_inputs))
    out['alarm'] = np.zeros(n + 1, dtype=bool)
    out['metric'] = np.full(n + 1, np.nan)
    out['compute_time'] = np.zeros(n)
    out['search_iterations'] = np.zeros(n)
    out['inequality_held'] = np.zeros(n, dtype=bool)
    out['searched'] = np.zeros(n, dtype=bool)
    out['source'] = np.zeros(n, dtype=int)
    # the detector sees the controlled outputs only (its node does the same)
    detection = None
    for k in range(n + 1):
        out['y'][k] = sample.y
        out['failure_output'][k] = sample.failure_output
        out['y_desired'][k] = y_desired[k]
        detection = detector.update(k, sample.y[channels], y_desired[k][channels])
        out['alarm'][k] = detection.alarm
        out['metric'][k] = detection.metric
        if k == n:
            break
        decision = regulator.decide(k, sample.y, detection.first_alarm_step >= 0)
        out['u'][k] = decision.u
        out['compute_time'][k] = decision.compute_time
        out['search_iterations'][k] = decision.search_iterations
        out['inequality_held'][k] = decision.inequality_held
        out['searched'][k] = decision.law == 'search'
        out['source'][k] = decision.source
        for key in ('estimator_output', 'estimator_error', 'sliding_surface', 'boundary_layer'):
            values = getattr(decision, key)
            if values:
                out[key][k, :len(values)] = values
        sample = loop.on_command(k, decision.u)
    out['first_alarm_step'] = detection.first_alarm_step
    out['estimator_start_step'] = regulator.estimator_start_step
    out['emergency_step'] = regulator.emergency_step
    out['emergency'] = regulator.emergency_reason or None
    out['convergence_step'] = (regulator.corrective[0].convergence_step
                               if regulator.corrective else -1)
    return out
