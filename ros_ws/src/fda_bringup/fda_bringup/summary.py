"""Summary figures and plots of a recorded run, computed from its bag alone."""
from __future__ import annotations

import json
import math
import pathlib

import numpy as np
from fda_core.codes import SOURCE_REGULATOR, STATUS_ANTICIPATED, STATUS_NAMES
from fda_core.errors import FdaError
from fda_diagnosis.diagnosis import status_changes
from fda_plant.motor import stopped
from fda_ros.topics import (COMMAND, DIAGNOSIS_STATUS, FAULT_STATUS, PLANT_OUTPUT, PLANT_TRUTH,
                            REGULATOR_STATE)

from .bag import read_bag
from .scenario import Scenario


def run_arrays(bag_path: str | pathlib.Path) -> dict:
    """Per-step arrays of a run, indexed by the step index k of each message.

    A step missing from the bag stays NaN (or False/0) in its row, so nothing is ever shifted;
    ``recording_gaps`` counts the missing steps per topic. Shapes: ``step``, ``alarm``,
    ``metric`` (N+1,); ``y``, ``y_desired``, ``failure_output`` (N+1, ny); ``u``, ``u_applied``
    (N, nu); ``compute_time``, ``regulator_source`` (N,); ``sliding_surface``,
    ``boundary_layer``, ``estimator_output``, ``estimator_error`` (N, ny).
    """
    topics = read_bag(bag_path)
    outputs = _by_step(topics, PLANT_OUTPUT)
    if not outputs:
        raise FdaError(f'{bag_path}: the bag holds no plant output; see the nodes\' logs')
    last = max(outputs)
    n_out, n_cmd = last + 1, last
    ny = len(outputs[min(outputs)].y)
    commands = _by_step(topics, COMMAND)
    statuses = _by_step(topics, FAULT_STATUS)
    states = _by_step(topics, REGULATOR_STATE)
    truths = _by_step(topics, PLANT_TRUTH)
    diagnoses = _by_step(topics, DIAGNOSIS_STATUS)
    nu = len(next(iter(commands.values())).u) if commands else 1
    expected = {PLANT_OUTPUT: (outputs, n_out), FAULT_STATUS: (statuses, n_out),
                COMMAND: (commands, n_cmd), REGULATOR_STATE: (states, n_cmd),
                PLANT_TRUTH: (truths, n_out), DIAGNOSIS_STATUS: (diagnoses, n_out)}
    gaps = {topic: length - sum(1 for k in msgs if k < length)
            for topic, (msgs, length) in expected.items() if topic in topics}
    span = _loop_span(topics[PLANT_OUTPUT], outputs[last])
    reference, nominal_prediction = _reference_and_prediction(statuses, commands, n_out, ny)
    return {
        **_diagnosis_arrays(diagnoses, n_out),
        'nominal_prediction': nominal_prediction,
        'step': np.arange(n_out),
        'y': _column(outputs, n_out, 'y', ny),
        'span_s': span,
        'u': _column(commands, n_cmd, 'u', nu),
        'u_applied': _column(outputs, n_out, 'u_applied', nu)[1:],
        'y_desired': reference,
        **_detector_arrays(statuses, n_out),
        **_regulator_arrays(states, n_cmd, ny),
        'failure_output': _column(truths, n_out, 'failure_output', ny),
        **_plant_counters(outputs[last]),
        'recording_gaps': {t: g for t, g in gaps.items() if g},
    }


def _by_step(topics: dict, topic: str) -> dict:
    """The messages of ``topic`` by their step index k; a re-sent duplicate keeps the first."""
    seen = {}
    for _, msg in topics.get(topic, []):
        seen.setdefault(int(msg.step), msg)
    return seen


def _column(msgs: dict, length: int, field: str, width: int | None = None, dtype=float,
            fill=np.nan) -> np.ndarray:
    """Field ``field`` of the messages ``msgs`` (by step) as an array, (length,) or
    (length, width); a step without a message keeps ``fill``, steps from ``length`` on are
    left out."""
    values = np.full((length,) if width is None else (length, width), fill, dtype=dtype)
    for k, m in msgs.items():
        if k < length:
            v = getattr(m, field)
            if width is None:
                values[k] = v
            else:
                values[k, :len(v)] = list(v)
    return values


def _loop_span(output_messages: list, last_output) -> float:
    """The loop's time span (s), from the last copy of y(0) (start-up may re-send it) to the
    last output y(N); 0 if the bag holds no y(0)."""
    first_copy = [m for _, m in output_messages if m.step == 0]
    return (_seconds(last_output.header.stamp) - _seconds(first_copy[-1].header.stamp)
            if first_copy else 0.0)


def _reference_and_prediction(statuses: dict, commands: dict, n_out: int,
                              ny: int) -> tuple[np.ndarray, np.ndarray]:
    """The desired output y_d(k) and the nominal prediction ny(k), both (n_out, ny).

    A tracking detector's status carries y_d(k) and there is no prediction (NaN). A residual
    detector's status carries ny(k) instead, since (6.1) compares y with ny(k); y_d(k + 1) is
    then read from the command of step k.
    """
    reference = _column(statuses, n_out, 'y_desired', ny)
    nominal_prediction = np.full((n_out, ny), np.nan)
    first_status = statuses[min(statuses)] if statuses else None
    if first_status is not None and first_status.detector.startswith('residual'):
        nominal_prediction = reference
        reference = np.full((n_out, ny), np.nan)
        for k, m in commands.items():
            if k + 1 < n_out and len(m.y_desired) == ny:
                reference[k + 1] = list(m.y_desired)
    return reference, nominal_prediction


def _diagnosis_arrays(diagnoses: dict, n_out: int) -> dict:
    """The multiple-model diagnosis per step: status, matched bank model and model scores."""
    names = list(diagnoses[min(diagnoses)].model_names) if diagnoses else []
    return {
        'status': _column(diagnoses, n_out, 'status', dtype=int, fill=0),
        'matched': [diagnoses[k].matched_model if k in diagnoses else '' for k in range(n_out)],
        'model_names': names,
        'model_scores': _column(diagnoses, n_out, 'model_scores', len(names)),
        'diagnosed': bool(diagnoses),
    }


def _detector_arrays(statuses: dict, n_out: int) -> dict:
    """The detector per step (alarm, metric) and its settings and first alarm."""
    first_status = statuses[min(statuses)] if statuses else None
    last_status = statuses[max(statuses)] if statuses else None
    return {
        'alarm': _column(statuses, n_out, 'alarm', dtype=bool, fill=False),
        'metric': _column(statuses, n_out, 'metric'),
        'threshold': float(first_status.threshold) if first_status else math.nan,
        'window': int(first_status.window) if first_status else 0,
        'first_alarm_step': int(last_status.first_alarm_step) if last_status else -1,
    }


def _regulator_arrays(states: dict, n_cmd: int, ny: int) -> dict:
    """The regulator per command step: its source, the sliding surface, the failure estimator
    and the gradient search, and the figures its last state carries."""
    last_state = states[max(states)] if states else None
    return {
        'compute_time': _column(states, n_cmd, 'compute_time'),
        'regulator_source': _column(states, n_cmd, 'source', dtype=int, fill=0),
        'sliding_surface': _column(states, n_cmd, 'sliding_surface', ny),
        'boundary_layer': _column(states, n_cmd, 'boundary_layer', ny),
        'estimator_output': _column(states, n_cmd, 'estimator_output', ny),
        'estimator_error': _column(states, n_cmd, 'estimator_error', ny),
        'search_iterations': _column(states, n_cmd, 'search_iterations', fill=0.0),
        'inequality_held': _column(states, n_cmd, 'inequality_held', dtype=bool, fill=False),
        'searched': np.array([k in states and states[k].law == 'search' for k in range(n_cmd)],
                             dtype=bool),
        'convergence_step': int(last_state.convergence_step) if last_state else -1,
        'estimator_restarts': _column(states, n_cmd, 'estimator_restarts', dtype=int, fill=0),
        'status_step': _column(states, n_cmd, 'status_step', dtype=int, fill=-2),
        'emergency': last_state.emergency_reason if last_state and last_state.emergency else None,
    }


def _plant_counters(last_output) -> dict:
    """The run's counters the plant (or bridge) carries in its last output."""
    return {
        'deadline_misses': int(last_output.deadline_misses),
        'late_ticks': int(last_output.late_ticks),
        # steps under the safe command; commands of other publishers, or of publishers the
        # graph never named, refused
        'safe_steps': int(last_output.safe_steps),
        'foreign_commands': int(last_output.foreign_commands),
        'unverified_commands': int(last_output.unverified_commands),
    }


def _seconds(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def summarize(scenario: Scenario, arrays: dict, *, mode: str, wall_s: float,
              bag: str, baseline: dict | None = None) -> dict:
    """summary.json of a run (key names are a contract: later capabilities add keys)."""
    y, yd = arrays['y'], arrays['y_desired']  # both indexed by step; NaN where not recorded
    estimator = scenario.regulator.estimator
    err = yd - y
    sq = np.sum(err ** 2, axis=1)  # NaN on a step missing from the bag: left out below
    first_fault = min((f.onset for f in scenario.failures), default=None)
    after = sq[first_fault + 1:] if first_fault is not None else np.zeros(0)
    half = err[len(err) // 2:]
    half = half[~np.isnan(half).any(axis=1)]
    span = arrays['span_s']
    # a motor bridge samples on past the run's N steps until the graph stops: N is the run
    steps_done = min(int(arrays['step'][-1]), scenario.run.steps) if len(arrays['step']) else 0
    recorded = y[~np.isnan(y).all(axis=1)]
    inside = (np.abs(y) < scenario.plant.output_limit).all(axis=1)
    out_of_bounds = ~inside & ~np.isnan(y).all(axis=1)
    return {
        'scenario': scenario.run.name,
        'steps': steps_done,
        'dt': scenario.plant.dt,
        'mode': mode,
        'seed': scenario.run.seed,
        'law': scenario.regulator.law,
        'faults': [{'T': f.onset, 'profile': f.profile, 'name': f.name,
                    'expression': f.expression.source} for f in scenario.failures],
        'first_alarm_step': arrays['first_alarm_step'] if arrays['first_alarm_step'] >= 0
        else None,
        'alarm_steps': int(np.count_nonzero(arrays['alarm'])),
        'rms_error': _rms(sq),
        'rms_error_after_first_fault': _rms(after) if first_fault is not None else None,
        'max_abs_error_last_half': float(np.max(np.abs(half))) if half.size else None,
        'bounded': bool(np.all(np.abs(recorded) < scenario.plant.output_limit)),
        'first_out_of_bounds_step': _first(out_of_bounds),
        'output_limit': scenario.plant.output_limit,
        'deadline_misses': arrays['deadline_misses'],
        'late_ticks': arrays['late_ticks'],
        'safe_steps': arrays.get('safe_steps', 0),      # a recorded run's (none offline)
        'foreign_commands': arrays.get('foreign_commands', 0),
        'unverified_commands': arrays.get('unverified_commands', 0),
        'recording_gaps': arrays['recording_gaps'],
        'window': estimator.window if estimator.type == 'lmbr' else None,
        **(_motor_figures(y, yd, first_fault) if scenario.plant.model == 'dc_motor' else {}),
        **_regulator_figures(arrays),
        **(_diagnosis_figures(scenario, arrays, baseline) if arrays['diagnosed'] else {}),
        'wall_s': round(wall_s, 3),
        'steps_per_s': round(steps_done / span, 1) if span > 0 else None,
        'bag': bag,
    }


def _motor_figures(y, yd, first_fault) -> dict:
    """Chapter V: steps from the first load on where the motor stood while it should turn
    (:func:`fda_plant.motor.stopped`), and the first of them."""
    start = 0 if first_fault is None else first_fault + 1
    mask = stopped(y[start:, 0], yd[start:, 0])
    first = _first(mask)
    return {'stopped_steps': int(np.count_nonzero(mask)),
            'first_stopped_step': None if first is None else start + first}


def _regulator_figures(arrays: dict) -> dict:
    source = arrays['regulator_source']
    started = np.flatnonzero(source == SOURCE_REGULATOR)  # first on-line regulator step
    start = int(started[0]) if started.size else None
    errors = arrays['estimator_error']
    finite = errors[np.isfinite(errors)]
    times = arrays['compute_time']
    micros = times[np.isfinite(times)] * 1e6
    converged = arrays['convergence_step']
    searched = arrays['searched']
    iterations = arrays['search_iterations'][searched]
    restarts = arrays['estimator_restarts']
    steps = np.arange(source.size)
    acted_on = arrays['status_step']
    return {
        # decisions on a fault status older than k - 1 (real time: the status came late)
        'late_statuses': int(np.count_nonzero((acted_on > -2) & (acted_on < steps - 1))),
        'emergency': arrays['emergency'],
        'estimator_start_step': start,
        'estimator_converged_step': converged if converged >= 0 else None,
        'estimator_rms_error': float(math.sqrt(np.mean(finite ** 2))) if finite.size else None,
        'estimator_restarts': int(np.max(restarts)) if restarts.size else 0,
        'regulator_us_p50': round(float(np.percentile(micros, 50)), 1) if micros.size else None,
        'regulator_us_p99': round(float(np.percentile(micros, 99)), 1) if micros.size else None,
        # gradient search (3.10)-(3.15), over the steps it ran
        'search_steps': int(np.count_nonzero(searched)),
        'search_iterations_p50': float(np.percentile(iterations, 50)) if iterations.size
        else None,
        'search_iterations_max': int(np.max(iterations)) if iterations.size else None,
        'inequality_held_fraction': round(float(np.mean(arrays['inequality_held'][searched])), 4)
        if iterations.size else None,
    }


def _diagnosis_figures(scenario: Scenario, arrays: dict, baseline: dict | None) -> dict:
    """The multiple-model FDA's figures: status over time and what it saved (section 6.2)."""
    status, matched = arrays['status'], arrays['matched']
    timeline = [[k, STATUS_NAMES[s], m] for k, s, m in status_changes(status, matched)]
    fractions = {name: round(float(np.mean(status == i)), 4) for i, name in
                 enumerate(STATUS_NAMES)}
    recognition = {}
    for f in scenario.failures:
        if f.bank_model:
            hits = [k for k in range(f.onset, len(status))
                    if status[k] == STATUS_ANTICIPATED and matched[k] == f.bank_model]
            recognition[f.name] = hits[0] if hits else None
    times = arrays['compute_time']
    figures = {
        'status_timeline': timeline,
        'status_fractions': fractions,
        'first_recognition_step': recognition,
        'regulator_compute_s': round(float(np.nansum(times)), 6),
    }
    if baseline is not None:
        figures.update(baseline)
    return figures


def _rms(sq: np.ndarray) -> float | None:
    sq = sq[~np.isnan(sq)]
    return float(math.sqrt(np.mean(sq))) if sq.size else None


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def write_summary(path: pathlib.Path, summary: dict) -> None:
    path.write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json_default) + '\n')


def _json_default(value):
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    raise TypeError(f'{type(value).__name__} is not JSON serializable')


def table(summary: dict) -> str:
    """A short human-readable table of the headline figures."""
    keys = ('scenario', 'law', 'mode', 'steps', 'first_alarm_step', 'alarm_steps', 'rms_error',
            'rms_error_after_first_fault', 'max_abs_error_last_half', 'bounded',
            'first_out_of_bounds_step', 'estimator_start_step', 'estimator_converged_step',
            'estimator_rms_error', 'regulator_us_p50', 'regulator_us_p99',
            'search_iterations_p50', 'search_iterations_max', 'inequality_held_fraction',
            'first_recognition_step', 'compute_saving_vs_unanticipated',
            'step_saving_vs_unanticipated', 'deadline_misses',
            'steps_per_s', 'wall_s')
    rows = []
    for key in keys:
        if key not in summary:
            continue
        value = summary.get(key)
        if isinstance(value, float):
            value = f'{value:.6g}'
        rows.append(f'  {key:<30} {value}')
    return '\n'.join(rows)


def plot_run(arrays: dict, summary: dict, folder: pathlib.Path) -> list[pathlib.Path]:
    """plots/response.png, control.png, alarm.png; returns the written paths.

    With a failure estimator also sliding_surface.png, identification_error.png and
    estimator.png; with the multiple-model diagnosis also status.png and signatures.png.
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    title = f"{summary['scenario']} ({summary['law']})"
    written = [_plot_response(arrays, summary, folder, title, plt),
               _plot_control(arrays, folder, title, plt),
               _plot_alarm(arrays, summary, folder, title, plt)]
    if np.any(np.isfinite(arrays['estimator_output'])):
        # one column per controlled output that has data (both outputs of the MIMO plant)
        channels = [i for i in range(arrays['estimator_output'].shape[1])
                    if np.any(np.isfinite(arrays['estimator_output'][:, i]))]
        written.append(_plot_sliding_surface(arrays, channels, folder, title, plt))
        written.append(_plot_identification_error(arrays, channels, folder, title, plt))
        written.append(_plot_estimator(arrays, channels, folder, title, plt))
    if arrays.get('diagnosed'):
        written += _plot_diagnosis(arrays, summary, folder, title, plt)
    return written


def _plot_response(arrays: dict, summary: dict, folder: pathlib.Path, title: str,
                   plt) -> pathlib.Path:
    """response.png: y(k) (clipped to 10 output limits) against y_d(k), faults marked."""
    k = arrays['step']
    y, yd = arrays['y'], arrays['y_desired']
    limit = summary['output_limit']
    fig, ax = plt.subplots(figsize=(9, 4))
    for i in range(y.shape[1] if y.ndim == 2 else 0):
        ax.plot(k, np.clip(y[:, i], -10 * limit, 10 * limit), lw=1, label=f'y{i + 1}(k)')
    for i in range(yd.shape[1] if yd.ndim == 2 else 0):
        ax.plot(k[:len(yd)], yd[:, i], '--', lw=1, label=f'y_d{i + 1}(k)')
    ax.set_ylim(-2 * limit, 2 * limit) if not summary['bounded'] else None
    for f in summary['faults']:
        ax.axvline(f['T'], color='grey', lw=0.8, ls=':')
    ax.set(xlabel='step k', ylabel='output', title=f'Response vs desired: {title}')
    ax.legend(loc='upper right')
    return _save(fig, folder / 'response.png')


def _plot_control(arrays: dict, folder: pathlib.Path, title: str, plt) -> pathlib.Path:
    """control.png: the control input u(k)."""
    u = arrays['u']
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for i in range(u.shape[1] if u.ndim == 2 else 0):
        ax.plot(np.arange(len(u)), u[:, i], lw=1, label=f'u{i + 1}(k)')
    ax.set(xlabel='step k', ylabel='control input', title=f'Control input: {title}')
    ax.legend(loc='upper right')
    return _save(fig, folder / 'control.png')


def _plot_alarm(arrays: dict, summary: dict, folder: pathlib.Path, title: str,
                plt) -> pathlib.Path:
    """alarm.png: the detection metric (log scale) against its threshold, first alarm marked."""
    k = arrays['step']
    fig, ax = plt.subplots(figsize=(9, 3.5))
    metric = arrays['metric']
    ax.semilogy(k[:len(metric)], np.where(metric > 0, metric, np.nan), lw=1,
                label='detection metric')
    ax.axhline(arrays['threshold'], color='r', lw=1, ls='--', label='threshold')
    if summary['first_alarm_step'] is not None:
        ax.axvline(summary['first_alarm_step'], color='r', lw=0.8, ls=':', label='first alarm')
    ax.set(xlabel='step k', ylabel='metric', title=f'Alarm metric vs threshold: {title}')
    ax.legend(loc='lower right')
    return _save(fig, folder / 'alarm.png')


def _plot_sliding_surface(arrays: dict, channels: list[int], folder: pathlib.Path, title: str,
                          plt) -> pathlib.Path:
    """sliding_surface.png: S(k) of each output in ``channels``, with its boundary layer."""
    ks = np.arange(len(arrays['sliding_surface']))
    suffix = len(channels) > 1
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for i in channels:
        ax.plot(ks, arrays['sliding_surface'][:, i], lw=0.8,
                label=f'S{i + 1}(k)' if suffix else 'S(k)')
        layer = arrays['boundary_layer'][:, i]
        if np.any(np.isfinite(layer)):
            ax.plot(ks, layer, 'r--', lw=0.8, label='+boundary layer')
            ax.plot(ks, -layer, 'r--', lw=0.8, label='-boundary layer')
    ax.set(xlabel='step k', ylabel='S (units/s)', title=f'Sliding surface: {title}')
    ax.legend(loc='upper right')
    return _save(fig, folder / 'sliding_surface.png')


def _plot_identification_error(arrays: dict, channels: list[int], folder: pathlib.Path,
                               title: str, plt) -> pathlib.Path:
    """identification_error.png: fy - nfy of each output in ``channels``."""
    ks = np.arange(len(arrays['sliding_surface']))
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for i in channels:
        ax.plot(ks, arrays['estimator_error'][:, i], lw=0.8, label=f'output {i + 1}')
    ax.set(xlabel='step k', ylabel='fy - nfy', title=f'Identification error: {title}')
    ax.legend(loc='upper right')
    return _save(fig, folder / 'identification_error.png')


def _plot_estimator(arrays: dict, channels: list[int], folder: pathlib.Path, title: str,
                    plt) -> pathlib.Path:
    """estimator.png: the NN estimate nfy against the true failure output fy, one panel per
    output in ``channels``."""
    ks = np.arange(len(arrays['sliding_surface']))
    suffix = len(channels) > 1
    fig, axes = plt.subplots(len(channels), 1, figsize=(9, 3.5 * len(channels)),
                             squeeze=False)
    truth = arrays['failure_output']
    for ax, i in zip(axes[:, 0], channels):
        ax.plot(np.arange(len(truth)), truth[:, i], lw=1,
                label=f'true failure output fy{i + 1}' if suffix else 'true failure output')
        # the estimate made at k for the failure term that enters y(k+1)
        ax.plot(ks + 1, arrays['estimator_output'][:, i], '--', lw=1,
                label=f'NN estimate nfy{i + 1}' if suffix else 'NN estimate')
        ax.set(xlabel='step k', ylabel='failure output',
               title=f'Estimator vs true failure dynamics: {title}')
        ax.legend(loc='upper right')
    return _save(fig, folder / 'estimator.png')


def _plot_diagnosis(arrays: dict, summary: dict, folder: pathlib.Path, title: str, plt) -> list:
    """status.png (Figs. 6.4, 6.7, ...) and signatures.png (Figs. 6.5, 6.8, ...)."""
    written = []
    status, matched, names = arrays['status'], arrays['matched'], arrays['model_names']
    # one row per status, anticipated split by bank model: NOMINAL, post failures..., UNANT.
    rows = ['NOMINAL', 'FALSE_ALARM'] + names + ['UNANTICIPATED']
    level = [rows.index(matched[k]) if status[k] == STATUS_ANTICIPATED and matched[k] in rows
             else rows.index(STATUS_NAMES[status[k]]) for k in range(len(status))]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.step(arrays['step'], level, where='post', lw=1.2)
    ax.set_yticks(range(len(rows)), rows)
    for f in summary['faults']:
        ax.axvline(f['T'], color='grey', lw=0.8, ls=':')
    ax.set(xlabel='step k', title=f'System status: {title}')
    written.append(_save(fig, folder / 'status.png'))

    fig, ax = plt.subplots(figsize=(9, 4))
    residual = arrays['y'][:, 0] - arrays['nominal_prediction'][:, 0]
    ax.plot(arrays['step'], residual, 'k', lw=1.4, label='actual failure dynamics y - ny')
    truth = arrays['failure_output'][:, 0]
    if np.any(np.isfinite(truth)):
        ax.plot(arrays['step'], truth, color='grey', lw=0.8, ls=':', label='true failure output')
    for i, name in enumerate(names):
        signature = arrays.get('signatures')
        if signature is not None:
            ax.plot(arrays['step'], signature[:, i], lw=0.8, ls='--', label=name)
    ax.set(xlabel='step k', ylabel='failure output',
           title=f'Post-failure signatures vs actual failure dynamics: {title}')
    ax.legend(loc='upper right', fontsize=8)
    written.append(_save(fig, folder / 'signatures.png'))
    return written


def _save(fig, path: pathlib.Path) -> pathlib.Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path
