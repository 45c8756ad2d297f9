"""Summary figures and plots of a recorded run, computed from its bag alone."""
from __future__ import annotations

import json
import math
import pathlib

import numpy as np
from fda_plant.errors import FdaError
from fda_plant.scenario import Scenario
from fda_plant.topics import COMMAND, FAULT_STATUS, PLANT_OUTPUT, REGULATOR_STATE

from .bag import read_bag


def run_arrays(bag_path: str | pathlib.Path) -> dict:
    """Per-step arrays of a run: step, y, y_desired, u, alarm, metric, stamps.

    Returns a dict of ndarrays: ``step`` (N+1,), ``y`` (N+1, ny), ``y_desired`` (N+1, ny),
    ``u`` (N, nu), ``alarm`` (N+1,), ``metric`` (N+1,), ``threshold`` (float),
    ``output_stamp`` (N+1,) s, ``compute_time`` (N,) s, ``deadline_misses`` (int).
    """
    topics = read_bag(bag_path)

    def by_step(topic):
        seen = {}
        for _, msg in topics.get(topic, []):
            seen.setdefault(int(msg.step), msg)  # a re-sent duplicate keeps the first copy
        return [seen[k] for k in sorted(seen)]

    outputs = by_step(PLANT_OUTPUT)
    if not outputs:
        raise FdaError(f'{bag_path}: the bag holds no plant output; see the nodes\' logs')
    commands = by_step(COMMAND)
    statuses = by_step(FAULT_STATUS)
    states = by_step(REGULATOR_STATE)
    out = {
        'step': np.array([m.step for m in outputs], dtype=int),
        'y': np.array([m.y for m in outputs], dtype=float),
        'output_stamp': np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                                  for m in outputs]),
        'u': np.array([m.u for m in commands], dtype=float),
        'u_applied': np.array([m.u_applied for m in outputs[1:]], dtype=float),
        'y_desired': np.array([m.y_desired for m in statuses], dtype=float),
        'alarm': np.array([m.alarm for m in statuses], dtype=bool),
        'metric': np.array([m.metric for m in statuses], dtype=float),
        'threshold': float(statuses[0].threshold) if statuses else math.nan,
        'window': int(statuses[0].window) if statuses else 0,
        'first_alarm_step': int(statuses[-1].first_alarm_step) if statuses else -1,
        'compute_time': np.array([m.compute_time for m in states], dtype=float),
        'deadline_misses': int(outputs[-1].deadline_misses) if outputs else 0,
    }
    return out


def summarize(scenario: Scenario, arrays: dict, *, mode: str, wall_s: float,
              bag: str) -> dict:
    """summary.json of a run (key names are a contract: later capabilities add keys)."""
    y, yd = arrays['y'], arrays['y_desired']
    n = min(len(y), len(yd))
    err = (yd[:n] - y[:n]) if n else np.zeros((0, 1))
    sq = np.sum(err ** 2, axis=1) if n else np.zeros(0)
    first_fault = min((f.onset for f in scenario.failures), default=None)
    after = sq[first_fault + 1:] if first_fault is not None else np.zeros(0)
    half = err[n // 2:]
    stamps = arrays['output_stamp']
    span = float(stamps[-1] - stamps[0]) if len(stamps) > 1 else 0.0
    steps_done = int(arrays['step'][-1]) if len(arrays['step']) else 0
    finite = np.all(np.isfinite(y))
    return {
        'scenario': scenario.name,
        'steps': steps_done,
        'dt': scenario.dt,
        'mode': mode,
        'seed': scenario.seed,
        'law': scenario.law,
        'faults': [{'T': f.onset, 'profile': f.profile, 'name': f.name,
                    'expression': f.expression.source} for f in scenario.failures],
        'first_alarm_step': arrays['first_alarm_step'] if arrays['first_alarm_step'] >= 0
        else None,
        'alarm_steps': int(np.count_nonzero(arrays['alarm'])),
        'rms_error': _rms(sq),
        'rms_error_after_first_fault': _rms(after) if first_fault is not None else None,
        'max_abs_error_last_half': float(np.max(np.abs(half))) if half.size else None,
        'bounded': bool(finite and np.all(np.abs(y) < scenario.output_limit)),
        'first_out_of_bounds_step': _first(np.any(~(np.abs(y) < scenario.output_limit),
                                                  axis=1)),
        'output_limit': scenario.output_limit,
        'deadline_misses': arrays['deadline_misses'],
        'wall_s': round(wall_s, 3),
        'steps_per_s': round(steps_done / span, 1) if span > 0 else None,
        'bag': bag,
    }


def _rms(sq: np.ndarray) -> float | None:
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
            'first_out_of_bounds_step', 'deadline_misses', 'steps_per_s', 'wall_s')
    rows = []
    for key in keys:
        value = summary.get(key)
        if isinstance(value, float):
            value = f'{value:.6g}'
        rows.append(f'  {key:<30} {value}')
    return '\n'.join(rows)


def plot_run(arrays: dict, summary: dict, folder: pathlib.Path) -> list[pathlib.Path]:
    """plots/response.png, control.png, alarm.png; returns the written paths."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    k = arrays['step']
    y, yd, u = arrays['y'], arrays['y_desired'], arrays['u']
    limit = summary['output_limit']
    title = f"{summary['scenario']} ({summary['law']})"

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
    written.append(_save(fig, folder / 'response.png'))

    fig, ax = plt.subplots(figsize=(9, 3.5))
    for i in range(u.shape[1] if u.ndim == 2 else 0):
        ax.plot(np.arange(len(u)), u[:, i], lw=1, label=f'u{i + 1}(k)')
    ax.set(xlabel='step k', ylabel='control input', title=f'Control input: {title}')
    ax.legend(loc='upper right')
    written.append(_save(fig, folder / 'control.png'))

    fig, ax = plt.subplots(figsize=(9, 3.5))
    metric = arrays['metric']
    ax.semilogy(k[:len(metric)], np.where(metric > 0, metric, np.nan), lw=1,
                label='detection metric')
    ax.axhline(arrays['threshold'], color='r', lw=1, ls='--', label='threshold')
    if summary['first_alarm_step'] is not None:
        ax.axvline(summary['first_alarm_step'], color='r', lw=0.8, ls=':', label='first alarm')
    ax.set(xlabel='step k', ylabel='metric', title=f'Alarm metric vs threshold: {title}')
    ax.legend(loc='lower right')
    written.append(_save(fig, folder / 'alarm.png'))
    return written


def _save(fig, path: pathlib.Path) -> pathlib.Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path
