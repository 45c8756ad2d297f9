"""Offline tuning of fault detection and diagnosis (chapter VI) on recorded runs.

    scripts/tune.sh BAG... --grid 'detector.threshold=1e-6:1e-3:log:13' \\
        --grid 'diagnosis.window=5,10,20' [--detector residual_cusum \\
        --grid 'detector.drift=0.002:0.02:log:4' --grid 'detector.threshold=0.01:1:log:9']
        [--out DIR] [--jobs N] [--quiet] [--cluster local|tcp://HOST:PORT]

Each BAG is a run folder of scripts/run.sh, its bag/ folder or the .mcap file; the run folder's
scenario.yaml gives the nominal model and the post-failure bank. Once per bag, from the recorded
y(k) and the applied u(k-1) of plant/output: ny(k) recomputed with the nominal model, the
residual r(k) = y(k) - ny(k) and the bank's signatures pf_i(k), by the nodes' own cores
(DetectionStage, DiagnosisCore). Then, for every grid point, the detector (the windowed MSE
(6.1), or Page's two-sided CUSUM of the same residual) and the status logic of Fig. 6.2 replayed
over the recorded data by their vectorized forms (fda_diagnosis.stage.replay_series), over
evaluation steps and grid points, on all cores (with --cluster, on the workers of a Dask
cluster: fda_experiments.campaign; the scores are the same). This is open-loop scoring: the
recorded y and u stay what the recorded setting made them, while in a run the regulator follows
the status. Re-run the chosen setting (params.yaml) with scripts/run.sh --params to confirm it.

Scores per grid point, over all bags: mean and max detection delay (first alarm at or after
each onset T, minus T), missed detections (no alarm from T to the next onset or the end), false
alarms (alarm episodes before the first onset), false alarms left engaged (a bag ending with a
status other than NOMINAL and no failure active), misdiagnoses (evaluations ANTICIPATED with
another model than the active failure's bank_model, or with no failure active), time to
recognition (T to the first ANTICIPATED with the right model) and status flapping (switches of
status or matched model per 100 steps). Ground truth: the bag's ground_truth topic, else the
failures of the run folder's scenario.yaml.

The choice: among the settings with no missed detection and no false alarm left engaged, the
lowest (misdiagnoses, mean detection delay, unrecognized failures, flapping, false alarms, mean
time to recognition), compared in that order; settings tied on all of them go to the one nearest
the runs' own setting. The windowed sums are taken in the nodes' own order (not as differences
of cumulative sums, whose rounding could flip a decision on its threshold), so the replay of a
run's own setting gives its recorded status exactly; each bag's report line says whether it did.

Grids: the --grid options before any --detector span the runs' own detector (a cartesian
product); each --detector TYPE (residual_mse or residual_cusum) starts a grid of its own for
that detector, spanned by the --grid options after it, so that the CUSUM's h (plant units) and
the MSE's lambda (plant units^2) each get their own range. The grid points are the union.

Writes DIR/scores.csv, DIR/tradeoff.png (mean detection delay against false alarms, each
detector's Pareto front and the chosen point marked) and DIR/params.yaml, the chosen setting as
dotted scenario fields for scripts/run.sh --params. Exit codes: 0, 1 when no setting is
feasible (outputs still written), 2 for bad arguments or an unreadable bag.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime
import itertools
import math
import os
import pathlib
import sys
import time

import numpy as np
import yaml
from fda_bringup.scenario import load_scenario
from fda_core.codes import STATUS_ANTICIPATED, STATUS_NOMINAL
from fda_core.errors import FdaError, command_exit
from fda_diagnosis.spec import CUSUM_DETECTORS, DIAGNOSIS_DETECTORS
from fda_diagnosis.stage import Series, Setting, record_series, replay_series, step_statuses
from fda_ros.topics import (DIAGNOSIS_STATUS, GROUND_TRUTH, PLANT_OUTPUT)
from fda_bringup.bag import BagReadError, message_class, read_raw
from rclpy.serialization import deserialize_message

from .campaign import LOCAL, Campaign, add_cluster_argument, run_tasks

# Grid keys: dotted scenario field -> (type, Setting attribute).
KEYS = {
    'detector.threshold': (float, 'det_threshold'),
    'detector.window': (int, 'det_window'),
    'detector.evaluate_every': (int, 'det_every'),
    'diagnosis.window': (int, 'diag_window'),
    'diagnosis.threshold': (float, 'diag_threshold'),
    'diagnosis.confirm_windows': (int, 'confirm'),
    'detector.drift': (float, 'det_drift'),
}
# Keys a value of 0 is valid for (the others must be > 0, or >= 1).
NONNEGATIVE = ('detector.drift',)
# The point's detector, set by --detector (not a --grid key).
TYPE_KEY = 'detector.type'
# Columns of scores.csv after the grid keys.
# ``pareto``: on the front of all settings; ``type_pareto``: on the front of its detector's.
SCORE_COLUMNS = ('feasible', 'missed', 'false_alarms', 'left_engaged', 'misdiagnoses',
                 'delay_mean', 'delay_max', 'recognition_mean', 'unrecognized',
                 'flapping_per_100', 'pareto', 'type_pareto', 'chosen')
# The choice among the feasible points (no missed detection, no false alarm left engaged):
# lexicographic, most important first. Unrecognized failures come before flapping, or a
# setting that never diagnoses anything (all unanticipated: no misdiagnosis, fewer switches)
# would win among the diagnosis settings, which do not move the detection delay.
CHOICE_KEY = ('misdiagnoses', 'delay_mean', 'unrecognized', 'flapping_per_100', 'false_alarms',
              'recognition_mean')


class TuneError(FdaError):
    """A bad argument or an unreadable input: one error line, exit code 2."""


# -- grid -------------------------------------------------------------------------------------

def _number(text: str, kind, raw: str) -> float | int:
    try:
        value = float(text)
    except ValueError:
        raise TuneError(f'--grid {raw!r}: {text.strip()!r} is not a number') from None
    if not math.isfinite(value):
        raise TuneError(f'--grid {raw!r}: {text.strip()!r} is not finite')
    if kind is int:
        if value != int(value):
            raise TuneError(f'--grid {raw!r}: {text.strip()!r} is not an integer')
        value = int(value)
    return value


def parse_grid(raw: str) -> tuple[str, list]:
    """One ``--grid`` option: ``KEY=a:b:log:n``, ``KEY=a:b:lin:n`` or ``KEY=v1,v2,...``.

    Parameters
    ----------
    raw : str
        The option's text.

    Returns
    -------
    (str, list)
        The dotted key and its values, in order, duplicates removed. Integer keys take the
        rounded values of a ``lin``/``log`` range.

    Raises
    ------
    TuneError
        A malformed spec, an unknown key or a value out of range (the message names the option).
    """
    key, sep, spec = raw.partition('=')
    key, spec = key.strip(), spec.strip()
    if not sep or not key or not spec:
        raise TuneError(f'--grid {raw!r}: expected KEY=a:b:log:n, KEY=a:b:lin:n or KEY=v1,v2,...')
    if key not in KEYS:
        raise TuneError(f'--grid {raw!r}: unknown key {key!r}; one of {", ".join(KEYS)}')
    kind = KEYS[key][0]
    if ':' in spec:
        parts = spec.split(':')
        if len(parts) != 4 or parts[2] not in ('log', 'lin'):
            raise TuneError(f'--grid {raw!r}: a range is a:b:log:n or a:b:lin:n')
        low, high = (_number(p, float, raw) for p in parts[:2])
        try:
            count = int(parts[3])
        except ValueError:
            raise TuneError(f'--grid {raw!r}: the count {parts[3]!r} is not an integer') from None
        if not 1 <= count <= 10_000:
            raise TuneError(f'--grid {raw!r}: the count must be 1 ... 10000, got {count}')
        if parts[2] == 'log':
            if low <= 0 or high <= 0:
                raise TuneError(f'--grid {raw!r}: a log range needs a > 0 and b > 0')
            values = np.geomspace(low, high, count)
        else:
            values = np.linspace(low, high, count)
        values = [int(round(v)) if kind is int else float(f'{v:.6g}') for v in values]
    else:
        values = [_number(p, kind, raw) for p in spec.split(',')]
    low = '>= 0' if key in NONNEGATIVE else '>= 1' if kind is int else '> 0'
    for v in values:
        if (key in NONNEGATIVE and not v >= 0) or (key not in NONNEGATIVE and (
                (kind is int and v < 1) or (kind is float and not v > 0))):
            raise TuneError(f'--grid {raw!r}: {key} must be {low}, got {v}')
    return key, list(dict.fromkeys(values))


def expand_grid(specs) -> tuple[list, list]:
    """The cartesian product of ``--grid`` options: (keys, [{key: value}, ...])."""
    keys, lists = [], []
    for raw in specs:
        key, values = parse_grid(raw)
        if key in keys:
            raise TuneError(f'--grid {raw!r}: {key} is given twice')
        keys.append(key)
        lists.append(values)
    return keys, [dict(zip(keys, combo)) for combo in itertools.product(*lists)]


def expand_plan(plan) -> tuple[list, list]:
    """The grid points of the command line's ``--grid`` and ``--detector`` options, in order
    (``plan``: [('grid', spec) | ('detector', type), ...]): the grids before any ``--detector``
    span the runs' own detector; each ``--detector TYPE`` starts a grid of that detector (its
    points carry ``detector.type``), spanned by the ``--grid`` options after it. Returns
    (keys, points), the points the union of the groups' cartesian products."""
    groups = [[None, []]]
    for what, value in plan:
        if what == 'detector':
            if value not in DIAGNOSIS_DETECTORS:
                raise TuneError(f'--detector {value!r}: one of {", ".join(DIAGNOSIS_DETECTORS)} '
                                '(tuning replays a detector of the residual (6.1))')
            groups.append([value, []])
        else:
            groups[-1][1].append(value)
    keys, points = [], []
    typed = len(groups) > 1
    if typed:
        keys.append(TYPE_KEY)
    for kind, specs in groups:
        if kind is None and typed and not specs:
            continue            # only --detector grids: the runs' own detector is not scored
        group_keys, group_points = expand_grid(specs)
        if kind is not None and kind not in CUSUM_DETECTORS and 'detector.drift' in group_keys:
            raise TuneError(f'--grid detector.drift after --detector {kind}: the drift is the '
                            "CUSUM's (--detector residual_cusum)")
        keys.extend(k for k in group_keys if k not in keys)
        points.extend(p if kind is None else {TYPE_KEY: kind, **p} for p in group_points)
    return keys, points


def setting_for(point: dict, defaults: Setting) -> Setting:
    """A grid point on top of a bag's own setting. ``detector.evaluate_every`` not in the grid
    follows a gridded ``detector.window`` (chapter VI's (6.1): every omega_f steps)."""
    values = dataclasses.asdict(defaults)
    for key, value in point.items():
        values['det_type' if key == TYPE_KEY else KEYS[key][1]] = value
    if 'detector.window' in point and 'detector.evaluate_every' not in point:
        values['det_every'] = point['detector.window']
    return Setting(**values)


def params_of(point: dict) -> dict:
    """The params.yaml mapping of a grid point (with the derived evaluation period)."""
    out = dict(point)
    if 'detector.window' in point and 'detector.evaluate_every' not in point:
        out['detector.evaluate_every'] = point['detector.window']
    return out


# -- one bag, independent of the grid ---------------------------------------------------------

@dataclasses.dataclass
class Recording:
    """What the scorer needs of one recorded run; none of it depends on the grid.

    ``det_sq`` (n,) is the detector's window term of each step ((ny - y)^2 summed over the
    controlled outputs, inf where not finite, NaN where the sample was left out of the window);
    ``diag_sq`` (n, n_models) the diagnoser's (r - pf_i)^2 (inf where not finite) and
    ``pushed`` (n,) whether the diagnosis took that step's sample (None: every step);
    ``onsets`` and ``bank_models`` the ground truth.
    """

    label: str
    det_sq: np.ndarray
    diag_sq: np.ndarray
    names: list
    bank_thresholds: np.ndarray
    use_bank: bool
    forced_alarm_step: int
    defaults: Setting
    onsets: np.ndarray
    failure_names: list
    bank_models: list
    truth_source: str = ''
    notes: list = dataclasses.field(default_factory=list)
    recorded_status: np.ndarray | None = None   # the run's own status, steps 0 ... L - 1
    recorded_matched: list | None = None
    own_thresholds: bool = False   # the bank file gives some models their own threshold
    diagnosis_threshold: float = 5e-6   # the scenario's diagnosis.threshold
    pushed: np.ndarray | None = None
    det_signal: np.ndarray | None = None   # (n,) the residual y - ny the CUSUM takes, NaN:
    #                                        left out (None: no CUSUM replay)

    @property
    def steps(self) -> int:
        return int(self.det_sq.shape[0])

    @property
    def series(self) -> Series:
        """The recording as :func:`fda_diagnosis.stage.replay_series` takes it."""
        pushed = np.ones(self.steps, dtype=bool) if self.pushed is None else self.pushed
        return Series(terms=self.det_sq, rows=self.diag_sq, pushed=pushed,
                      bank_thresholds=self.bank_thresholds, use_bank=self.use_bank,
                      forced_alarm_step=self.forced_alarm_step, names=self.names,
                      signal=self.det_signal)


def scenario_setting(scenario) -> Setting:
    """The detector + diagnosis setting a scenario runs with."""
    return Setting(det_threshold=float(scenario.detector.threshold),
                   det_window=int(scenario.detector.window),
                   det_every=int(scenario.detector.every),
                   diag_window=int(scenario.diagnosis.window), diag_threshold=math.nan,
                   confirm=int(scenario.diagnosis.confirm_windows),
                   det_type=str(scenario.detector.type),
                   det_drift=float(scenario.detector.drift))


def prepare(scenario, y, u_previous, *, label: str, onsets=(), failure_names=(),
            bank_models=(), truth_source: str = '') -> Recording:
    """The grid-independent part of scoring one run: the window terms of the detector and of
    the diagnoser (:func:`fda_diagnosis.stage.record_series`), exactly as the nodes compute
    them.

    Parameters
    ----------
    scenario : :class:`fda_bringup.scenario.Scenario`
        The run's scenario (``detector.type: residual_mse`` or ``residual_cusum``).
    y : ndarray, shape (n, n_outputs)
        y(0) ... y(n - 1).
    u_previous : ndarray, shape (n, n_inputs)
        The u(k - 1) the plant applied before each y(k) (row 0: what step 0 carries).
    label : str
        Name of the run in messages.
    onsets, failure_names, bank_models : sequences
        Ground truth: onset step T, name and bank model ('' if none) of every failure.
    truth_source : str
        Where the ground truth came from, for the report.
    """
    if scenario.detector.type not in DIAGNOSIS_DETECTORS:
        raise TuneError(f'{label}: the run\'s detector is {scenario.detector.type}; tuning '
                        'replays a detector of the residual (6.1) of chapter VI '
                        f'({", ".join(DIAGNOSIS_DETECTORS)})')
    try:
        series = record_series(scenario.detection_setup, y, u_previous)
    except ValueError as err:
        raise TuneError(f'{label}: {err}') from err
    n, names = series.steps, series.names
    thresholds = series.bank_thresholds
    keep = [i for i, t in enumerate(onsets) if int(t) < n]
    notes = []
    if len(keep) < len(onsets):
        notes.append(f'{len(onsets) - len(keep)} failure(s) after the last recorded step '
                     'left out')
    return Recording(
        label=label, det_sq=series.terms, diag_sq=series.rows, pushed=series.pushed,
        det_signal=series.signal,
        names=names, bank_thresholds=thresholds, use_bank=series.use_bank,
        forced_alarm_step=series.forced_alarm_step, defaults=scenario_setting(scenario),
        onsets=np.array([int(onsets[i]) for i in keep], dtype=np.int64),
        failure_names=[failure_names[i] for i in keep],
        bank_models=[bank_models[i] for i in keep], truth_source=truth_source, notes=notes,
        own_thresholds=bool(np.any(thresholds != scenario.diagnosis.threshold)),
        diagnosis_threshold=float(scenario.diagnosis.threshold))


def failures_of(scenario) -> tuple[list, list, list]:
    """(onsets, names, bank_models) of a scenario's failures."""
    f = scenario.failures
    return [x.onset for x in f], [x.name for x in f], [x.bank_model for x in f]


def resolve_bag(arg: str) -> tuple[pathlib.Path, pathlib.Path]:
    """(what to read, run folder) of a BAG argument: a run folder, its bag/ or the .mcap."""
    path = pathlib.Path(arg)
    if path.is_dir():
        if (path / 'bag').is_dir():
            return path / 'bag', path
        return path, path.parent
    if path.is_file():
        return path, path.parent.parent if path.parent.name == 'bag' else path.parent
    raise TuneError(f'{arg}: no such run folder, bag folder or file')


def load_recording(arg: str) -> Recording:
    """Read one BAG argument and prepare it (see :func:`prepare`)."""
    try:
        return _load_recording(arg)
    except TuneError:
        raise
    except FdaError as err:   # as a plain message: it crosses process boundaries unchanged
        raise TuneError(str(err)) from err


def _load_recording(arg: str) -> Recording:
    source, run_dir = resolve_bag(arg)
    topics, note = read_topics(source)
    outputs = _by_step(topics.get(PLANT_OUTPUT, []))
    if 0 not in outputs:
        raise TuneError(f'{arg}: the bag holds no plant output from step 0' +
                        (f' ({note})' if note else ''))
    n = 0
    while n in outputs:          # the nodes take every step in order, none skipped
        n += 1
    notes = [note] if note else []
    if n <= max(outputs):
        notes.append(f'plant output stops at a gap: steps 0 ... {n - 1} used')
    scenario_file = run_dir / 'scenario.yaml'
    if not scenario_file.is_file():
        raise TuneError(f'{arg}: no scenario.yaml in the run folder {run_dir} (tuning needs '
                        'the run\'s nominal model and bank)')
    scenario = load_scenario(scenario_file)
    y = np.array([list(outputs[k].y) for k in range(n)], dtype=float)
    u_previous = np.array([list(outputs[k].u_applied) for k in range(n)], dtype=float)
    truth = topics.get(GROUND_TRUTH) or []
    if truth:
        msg = truth[0][1]
        onsets, names, models = list(msg.onsets), list(msg.names), list(msg.bank_models)
        where = 'bag topic ground_truth'
    else:
        onsets, names, models = failures_of(scenario)
        where = f'{scenario_file} failures (no ground_truth topic in the bag)'
    rec = prepare(scenario, y, u_previous, label=str(arg), onsets=onsets,
                  failure_names=names, bank_models=models, truth_source=where)
    rec.notes[:0] = notes
    statuses = _by_step(topics.get(DIAGNOSIS_STATUS, []))
    recorded = 0
    while recorded < n and recorded in statuses:
        recorded += 1
    if recorded:
        rec.recorded_status = np.array([statuses[k].status for k in range(recorded)],
                                       dtype=np.int64)
        rec.recorded_matched = [statuses[k].matched_model for k in range(recorded)]
    return rec


def _by_step(messages) -> dict:
    seen = {}
    for _, msg in messages:
        seen.setdefault(int(msg.step), msg)  # a re-sent duplicate keeps the first copy
    return seen


# -- reading bags, tolerant of a truncated end ------------------------------------------------

def read_topics(path: pathlib.Path) -> tuple[dict, str]:
    """All messages of a bag, {topic: [(timestamp_ns, msg), ...]} in log order, and a note
    ('' for a complete bag).

    The raw messages come from :func:`fda_bringup.bag.read_raw`, which reads a bag the rosbags
    reader cannot open (e.g. cut mid-chunk) with the mcap stream reader up to its last complete
    chunk; they are decoded with rclpy's CDR deserializer (no node, no context), as
    :func:`fda_bringup.bag.read_bag` does.
    """
    try:
        messages, types, note = read_raw(path)
    except BagReadError as err:
        raise TuneError(f'not a readable bag: {err}') from err
    except OSError as err:
        raise TuneError(f'{path}: cannot read: {err.strerror or err}') from err
    classes, topics, skipped = {}, {}, {}
    for topic, stamp, raw in messages:
        msgtype = types.get(topic, '')
        try:
            if msgtype not in classes:
                classes[msgtype] = message_class(msgtype)
            msg = deserialize_message(raw, classes[msgtype])
        except Exception:  # noqa: BLE001 - an unknown type or a damaged message is left out
            skipped[topic] = skipped.get(topic, 0) + 1
            continue
        topics.setdefault(topic, []).append((stamp, msg))
    if skipped:
        left = ', '.join(f'{t} ({n})' for t, n in sorted(skipped.items()))
        note = '; '.join(filter(None, [note, f'messages not decoded, left out: {left}']))
    return topics, note


# -- the vectorized replay --------------------------------------------------------------------

def replay(rec: Recording, settings) -> list:
    """Detection and diagnosis decisions of every setting over one recording
    (:func:`fda_diagnosis.stage.replay_series`): list of
    :class:`fda_diagnosis.stage.Replay`, one per detector schedule."""
    return replay_series(rec.series, settings)


# -- scores -----------------------------------------------------------------------------------

def score(rec: Recording, results, count: int) -> dict:
    """Per-setting scores of one recording from :func:`replay`'s results.

    Returns
    -------
    dict of arrays over the ``count`` settings: ``delay`` and ``recognition`` (count, F) (NaN:
    missed / never recognized or no bank model), ``false_alarms``, ``left_engaged``,
    ``misdiagnoses``, ``switches`` (count,), and ``steps``, ``recognizable`` (F,) bool.
    """
    n, f = rec.steps, rec.onsets.size
    out = {'delay': np.full((count, f), np.nan), 'recognition': np.full((count, f), np.nan),
           'false_alarms': np.zeros(count, dtype=np.int64),
           'left_engaged': np.zeros(count, dtype=np.int64),
           'misdiagnoses': np.zeros(count, dtype=np.int64),
           'switches': np.zeros(count, dtype=np.int64), 'steps': n}
    # Failures add up (the plant sums them, (4.5)): from the second onset on, a combination
    # acts that no single bank model is, so only the first failure can be recognized, and only
    # until the next one starts; with several active the right status is UNANTICIPATED.
    model_index = [rec.names.index(b) if b in rec.names else -1 for b in rec.bank_models]
    model_index = [i if j == 0 else -1 for j, i in enumerate(model_index)]
    out['recognizable'] = np.array([i >= 0 for i in model_index], dtype=bool)
    onsets = rec.onsets
    for r in results:
        p, steps, alarm, st, mt = r.points, r.steps, r.alarm, r.status, r.matched
        if steps.size == 0:
            continue
        for j in range(f):
            later = onsets[onsets > onsets[j]]
            end = int(later.min()) if later.size else n
            hits = alarm & ((steps >= onsets[j]) & (steps < end))[None, :]
            found = hits.any(axis=1)
            first = np.argmax(hits, axis=1)
            out['delay'][p[found], j] = steps[first[found]] - onsets[j]
            if model_index[j] >= 0:
                good = (st == STATUS_ANTICIPATED) & (mt == model_index[j])
                held = np.searchsorted(steps, onsets[j], side='right') - 1
                at_onset = good[:, held] if held >= 0 else np.zeros(len(p), dtype=bool)
                after = good & ((steps > onsets[j]) & (steps < end))[None, :]
                seen = after.any(axis=1)
                when = np.where(at_onset, 0, steps[np.argmax(after, axis=1)] - onsets[j])
                hit = at_onset | seen
                out['recognition'][p[hit], j] = when[hit]
        quiet_until = int(onsets.min()) if f else n
        pre = alarm & (steps < quiet_until)[None, :]
        rising = pre & ~np.concatenate([np.zeros((len(p), 1), dtype=bool), pre[:, :-1]], axis=1)
        out['false_alarms'][p] = rising.sum(axis=1)
        if quiet_until > n - 1:
            out['left_engaged'][p] = st[:, -1] != STATUS_NOMINAL
        active = np.searchsorted(onsets, steps, side='right')  # failures acting (sorted onsets)
        sole = model_index[0] if f else -3
        correct = np.where(active == 1, sole, -3)  # -3: no ANTICIPATED status is right
        misdiagnosed = (st == STATUS_ANTICIPATED) & (mt != correct[None, :])
        out['misdiagnoses'][p] = misdiagnosed.sum(axis=1)
        prev_st = np.concatenate([np.full((len(p), 1), STATUS_NOMINAL), st[:, :-1]], axis=1)
        prev_mt = np.concatenate([np.full((len(p), 1), -1), mt[:, :-1]], axis=1)
        out['switches'][p] = ((st != prev_st) | (mt != prev_mt)).sum(axis=1)
    return out


def _sorted_truth(rec: Recording) -> Recording:
    order = np.argsort(rec.onsets, kind='stable')
    return dataclasses.replace(rec, onsets=rec.onsets[order],
                               failure_names=[rec.failure_names[i] for i in order],
                               bank_models=[rec.bank_models[i] for i in order])


def aggregate(per_bag: list) -> list:
    """Scores of every setting over all bags, one dict per setting."""
    count = per_bag[0]['false_alarms'].size
    delay = np.concatenate([b['delay'] for b in per_bag], axis=1)
    recog = np.concatenate([b['recognition'] for b in per_bag], axis=1)
    recognizable = np.concatenate([b['recognizable'] for b in per_bag])
    steps = sum(b['steps'] for b in per_bag)
    rows = []
    for i in range(count):
        d = delay[i]
        r = recog[i][recognizable]
        found, seen = d[~np.isnan(d)], r[~np.isnan(r)]
        rows.append({
            'missed': int(np.isnan(d).sum()),
            'false_alarms': int(sum(b['false_alarms'][i] for b in per_bag)),
            'left_engaged': int(sum(b['left_engaged'][i] for b in per_bag)),
            'misdiagnoses': int(sum(b['misdiagnoses'][i] for b in per_bag)),
            'delay_mean': float(found.mean()) if found.size else None,
            'delay_max': int(found.max()) if found.size else None,
            'recognition_mean': float(seen.mean()) if seen.size else None,
            'unrecognized': int(np.isnan(r).sum()),
            'flapping_per_100': 100.0 * sum(int(b['switches'][i]) for b in per_bag) / steps,
        })
        rows[-1]['feasible'] = rows[-1]['missed'] == 0 and rows[-1]['left_engaged'] == 0
    return rows


def choice_key(row: dict) -> tuple:
    """Sort key of a scored setting: feasible first, then :data:`CHOICE_KEY`."""
    def val(name):
        v = row[name]
        return math.inf if v is None and name == 'recognition_mean' else (v or 0)
    return (not row['feasible'], row['missed'] + row['left_engaged'],
            *(val(name) for name in CHOICE_KEY))


def distance_to_own(point: dict, recordings: list) -> float:
    """How far a grid point moves the runs' own settings: the sum over bags and keys of
    |log(value / own value)|. Among settings the scores cannot tell apart, the nearest is
    chosen: the recorded data give no reason to move further. Another detector than a run's
    own counts :data:`OTHER_DETECTOR`, farther than any move of its settings; a move from or to
    a value of 0 (the drift) counts 1."""
    total = 0.0
    for rec in recordings:
        own = dataclasses.asdict(rec.defaults)
        own['diag_threshold'] = rec.diagnosis_threshold
        for key, value in point.items():
            if key == TYPE_KEY:
                total += 0.0 if value == rec.defaults.det_type else OTHER_DETECTOR
                continue
            mine = float(own[KEYS[key][1]])
            total += (abs(math.log(float(value) / mine)) if value > 0 and mine > 0
                      else float(value != mine))
    return total


OTHER_DETECTOR = 100.0


def pareto(rows: list) -> list:
    """Indices of the feasible settings no other feasible one beats on both mean detection
    delay and false alarms (lower is better)."""
    pts = [(i, r['false_alarms'], r['delay_mean'] or 0.0) for i, r in enumerate(rows)
           if r['feasible']]
    front = []
    for i, fa, d in pts:
        if not any((fa2 <= fa and d2 <= d) and (fa2 < fa or d2 < d) for _, fa2, d2 in pts):
            front.append(i)
    return front


def explain(rows: list, order: list, chosen: int) -> str:
    """Why ``chosen`` won, in one sentence."""
    best = rows[chosen]
    feasible = sum(r['feasible'] for r in rows)
    head = (f'{feasible} of {len(rows)} settings have no missed detection and no false alarm '
            f'left engaged' if feasible else 'no setting avoids both missed detections and '
            'false alarms left engaged; the least bad is taken')
    figures = ', '.join(f'{k} {_fmt(best[k])}' for k in CHOICE_KEY)
    why = f'{head}; among them the lowest ({", ".join(CHOICE_KEY)}) lexicographically: {figures}'
    if len(order) > 1:
        other = rows[order[1]]
        key_a, key_b = choice_key(best), choice_key(other)
        names = ('infeasible', 'missed + left engaged') + CHOICE_KEY
        for name, a, b in zip(names, key_a, key_b):
            if a != b:
                why += (f'; the runner-up (#{order[1]}) loses on {name} '
                        f'({_fmt(other.get(name, b))} vs {_fmt(best.get(name, a))})')
                break
        else:
            why += (f'; the runner-up (#{order[1]}) ties on all of these: the setting nearest '
                    'the runs\' own (log distance) is taken')
    return why


def _fmt(value) -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


# -- running the grid -------------------------------------------------------------------------

def _task(rec: Recording, settings: list, indices: list) -> tuple:
    """Score settings ``indices`` of one recording (a worker's unit of work)."""
    chosen = [settings[i] for i in indices]
    scores = score(rec, replay(rec, chosen), len(chosen))
    return indices, scores


def run_grid(recordings: list, points: list, *, jobs: int, cluster: str | None = None,
             quiet: bool = False) -> list:
    """Scores (one dict per bag, arrays over the points) of every grid point on every bag.

    Parameters
    ----------
    recordings : list of Recording
        The prepared bags.
    points : list of dict
        The grid points (dotted scenario fields).
    jobs : int
        Processes (or local cluster workers) scoring at once.
    cluster : str, optional
        Where the chunks of points are scored (:class:`fda_experiments.campaign.Campaign`).
    quiet : bool
        No progress shown.
    """
    results = [None] * len(recordings)

    def merge(b, indices, scores):
        if results[b] is None:
            results[b] = {k: (np.empty((len(points),) + v.shape[1:], dtype=v.dtype)
                              if isinstance(v, np.ndarray) and k != 'recognizable' else v)
                          for k, v in scores.items()}
        for k, v in scores.items():
            if isinstance(v, np.ndarray) and k != 'recognizable':
                results[b][k][indices] = v

    with Campaign(jobs=jobs, cluster=cluster, quiet=quiet) as campaign:
        bags, tasks = _grid_tasks(recordings, points, workers=campaign.workers)
        for n, (indices, scores) in campaign.run(
                _task, tasks, desc='tune', unit='(setting, bag) pair',
                sizes=[len(indices) for _, _, indices in tasks]):
            merge(bags[n], indices, scores)
    return results


def _grid_tasks(recordings: list, points: list, *, workers: int) -> tuple[list, list]:
    """The bag of each task and the tasks (recording, its settings, the indices of a chunk of
    points sharing detector schedules): a few chunks per worker."""
    bags, tasks = [], []
    size = max(1, math.ceil(len(points) * len(recordings) / max(1, workers * 3)))
    for b, rec in enumerate(recordings):
        settings = [setting_for(p, rec.defaults) for p in points]
        order = sorted(range(len(points)),
                       key=lambda i: (settings[i].det_type, settings[i].det_window,
                                      settings[i].det_every, settings[i].det_drift))
        for start in range(0, len(order), size):
            bags.append(b)
            tasks.append((rec, settings, order[start:start + size]))
    return bags, tasks


# -- outputs ----------------------------------------------------------------------------------

def write_csv(path: pathlib.Path, keys: list, points: list, rows: list) -> None:
    with open(path, 'w', newline='') as fh:
        writer = csv.writer(fh)
        writer.writerow(['point', *keys, *SCORE_COLUMNS])
        for i, (p, r) in enumerate(zip(points, rows)):
            writer.writerow([i, *(p.get(k, '') for k in keys),
                             *('' if r[c] is None else (int(r[c]) if isinstance(r[c], bool)
                                                        else r[c]) for c in SCORE_COLUMNS)])


def table(keys: list, points: list, rows: list, order: list, top: int) -> str:
    """The best ``top`` settings, one line each."""
    short = {'false_alarms': 'FA', 'left_engaged': 'left', 'misdiagnoses': 'misdiag',
             'delay_mean': 'delay', 'delay_max': 'dmax', 'recognition_mean': 'recog',
             'unrecognized': 'unrec', 'flapping_per_100': 'flap/100', 'feasible': 'ok'}
    cols = ['feasible', 'missed', 'false_alarms', 'left_engaged', 'misdiagnoses', 'delay_mean',
            'delay_max', 'recognition_mean', 'unrecognized', 'flapping_per_100']
    head = ['#'] + keys + [short.get(c, c) for c in cols]
    lines = [[str(i)] + [_fmt(points[i].get(k)) for k in keys] +
             [_fmt(rows[i][c]) for c in cols]
             for i in order[:top]]
    widths = [max(len(h), *(len(line[j]) for line in lines)) if lines else len(h)
              for j, h in enumerate(head)]
    fmt = '  '.join(f'{{:>{w}}}' for w in widths)
    return '\n'.join([fmt.format(*head)] + [fmt.format(*line) for line in lines])


def type_fronts(rows: list, types: list) -> dict:
    """{detector: the indices of its settings on its own Pareto front}, detectors in order of
    first appearance (``types``: each row's detector)."""
    fronts = {}
    for kind in dict.fromkeys(types):
        members = [i for i, t in enumerate(types) if t == kind]
        fronts[kind] = [members[j] for j in pareto([rows[i] for i in members])]
    return fronts


# (feasible points, front) colours and marker of each detector drawn, in order of appearance
STYLES = [('tab:blue', 'tab:orange', 'o'), ('tab:green', 'tab:purple', 's'),
          ('tab:cyan', 'tab:brown', '^')]
LABELS = {'residual_mse': 'MSE (6.1)', 'residual_cusum': 'CUSUM'}


def plot_tradeoff(path: pathlib.Path, rows: list, types: list, chosen: int) -> None:
    """Mean detection delay against false alarms: every detector's feasible settings and its
    Pareto front (``types``: each row's detector), the chosen point marked. With several
    detectors each is drawn a little to the side of the false-alarm count it sits on, so that
    fronts on the same counts stay apart."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    from matplotlib.ticker import FixedLocator, MaxNLocator, NullFormatter, ScalarFormatter
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    fronts = type_fronts(rows, types)
    shift = {kind: 0.08 * (n - (len(fronts) - 1) / 2) for n, kind in enumerate(fronts)}

    def xy(indices, offset=0.0):
        return ([rows[i]['false_alarms'] + offset for i in indices],
                [rows[i]['delay_mean'] if rows[i]['delay_mean'] is not None else 0.0
                 for i in indices])
    bad = [i for i, r in enumerate(rows) if not r['feasible']]
    if bad:
        ax.scatter(*xy(bad), marker='x', color='0.7', s=20, label='missed failure or false '
                   'alarm left engaged')
    for n, (kind, front) in enumerate(fronts.items()):
        dots, line, marker = STYLES[n % len(STYLES)]
        name = LABELS.get(kind, kind)
        ok = [i for i, r in enumerate(rows) if r['feasible'] and types[i] == kind]
        if ok:
            ax.scatter(*xy(ok, shift[kind]), color=dots, marker=marker, s=22, alpha=0.45,
                       label=f'{name}: feasible')
        if front:
            order = sorted(front, key=lambda i: (rows[i]['false_alarms'],
                                                 rows[i]['delay_mean'] or 0.0))
            ax.plot(*xy(order, shift[kind]), '-', marker=marker, color=line, zorder=4,
                    markersize=7, markeredgecolor='k', markeredgewidth=0.6,
                    drawstyle='steps-post', label=f'{name}: Pareto front')
    spots: dict = {}
    for i in range(len(rows)):
        if rows[i]['feasible']:
            (x,), (y,) = xy([i], shift[types[i]])
            spots[(x, y)] = spots.get((x, y), 0) + 1
    for (x, y), count in spots.items():
        if count > 1:       # feasible settings with the same two figures sit on one spot
            ax.annotate(f'x{count}', (x, y), textcoords='offset points', xytext=(5, 3),
                        fontsize=7, color='0.3')
    cx, cy = xy([chosen], shift[types[chosen]] if rows[chosen]['feasible'] else 0.0)
    ax.scatter(cx, cy, marker='*', s=320, facecolors='none', edgecolors='tab:red',
               linewidths=1.4, zorder=5,
               label=f'chosen (#{chosen}, {LABELS.get(types[chosen], types[chosen])})')
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_yscale('symlog', linthresh=10.0, linscale=0.6)   # linear up to 10 steps, then log
    ax.yaxis.set_major_locator(FixedLocator([0, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000]))
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set(xlabel='false alarms (alarm episodes before the first failure)',
           ylabel='mean detection delay (steps)',
           title='Detection delay vs false alarms (open-loop replay)')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_params(path: pathlib.Path, params: dict, *, bags: list, why: str) -> None:
    clean = {k: (v if isinstance(v, str) else float(v) if isinstance(v, float) else int(v))
             for k, v in params.items()}
    body = yaml.safe_dump(clean, sort_keys=False, default_flow_style=False) if clean else '{}\n'
    path.write_text('# chosen by scripts/tune.sh (open-loop replay) on:\n'
                    + ''.join(f'#   {b}\n' for b in bags)
                    + f'# why: {why}\n'
                    + '# use: scripts/run.sh --scenario NAME --params ' + path.name + '\n'
                    + body)


# -- command line -----------------------------------------------------------------------------

def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='tune.sh', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bags', nargs='+', metavar='BAG',
                    help='run folder, its bag/ folder or the .mcap file')
    ap.add_argument('--grid', dest='plan', action='append', default=[], metavar='KEY=SPEC',
                    type=lambda spec: ('grid', spec),
                    help=f'values of one key: a:b:log:n, a:b:lin:n or v1,v2,...; keys: '
                    f'{", ".join(KEYS)} (repeat for a cartesian product; keys not given keep '
                    'each run\'s own value; detector.drift is the CUSUM\'s nu, plant units)')
    ap.add_argument('--detector', dest='plan', action='append', metavar='TYPE',
                    type=lambda kind: ('detector', kind),
                    help=f'start a grid of detector TYPE ({", ".join(DIAGNOSIS_DETECTORS)}): '
                    'the --grid options after it span it; those before any --detector span '
                    'the runs\' own detector. The points are the union; each detector\'s '
                    'Pareto front is drawn. For residual_cusum, detector.threshold is h '
                    '(plant units), for residual_mse lambda (plant units^2)')
    ap.add_argument('--out', default=None,
                    help='output folder (default: runs/tune-<timestamp>)')
    ap.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                    help='worker processes (default: all cores, %(default)s)')
    ap.add_argument('--top', type=int, default=15, help='table rows printed (default 15)')
    ap.add_argument('--quiet', action='store_true', help='no progress bar')
    add_cluster_argument(ap)
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    return command_exit(execute, args)


def _load_recordings(bags: list, jobs: int, *, quiet: bool = False) -> list:
    """The BAG arguments read and prepared, on up to ``jobs`` processes of this machine (the
    bags are this machine's files, whatever cluster scores them)."""
    recordings = run_tasks(load_recording, [(bag,) for bag in bags],
                           jobs=min(jobs, len(bags)), desc='tune: reading', unit='bag',
                           quiet=quiet)
    return [_sorted_truth(r) for r in recordings]


def _print_recording(rec: Recording, keys: list) -> None:
    """What a recording holds, its notes and its self-check."""
    failures = ', '.join(f'{n} at {t}' + (f' ({b})' if b else '') for n, t, b in
                         zip(rec.failure_names, rec.onsets, rec.bank_models)) or 'none'
    print(f'[tune] {rec.label}: {rec.steps} steps, bank {len(rec.names)} models, '
          f'failures: {failures}; ground truth: {rec.truth_source}')
    for note in rec.notes:
        print(f'[tune]   {note}')
    check = self_check(rec)
    if check:
        print(f'[tune]   {check}')
    if 'diagnosis.threshold' in keys and rec.own_thresholds:
        print('[tune]   warning: the bank gives its models their own thresholds; the tuned '
              'global diagnosis.threshold replaces them here, but a run keeps them')


def _where(jobs: int, cluster: str | None) -> str:
    """Where the grid was scored, for the summary line."""
    if cluster is None:
        return f'{jobs} process(es)'
    if cluster == LOCAL:
        return f'{jobs} process(es) of a local Dask cluster'
    return f'the Dask cluster at {cluster}'


def execute(args: argparse.Namespace) -> int:
    keys, points = expand_plan(args.plan)
    if args.jobs < 1:
        raise TuneError(f'--jobs: must be >= 1, got {args.jobs}')
    jobs = min(args.jobs, max(1, len(args.bags) * len(points)))
    for bag in args.bags:
        resolve_bag(bag)                 # a missing path fails before any work
    start = time.monotonic()
    recordings = _load_recordings(args.bags, jobs, quiet=args.quiet)
    prep_s = time.monotonic() - start
    own_types = {rec.defaults.det_type for rec in recordings}
    own_type = own_types.pop() if len(own_types) == 1 else "runs' own"
    if TYPE_KEY in keys and own_type in DIAGNOSIS_DETECTORS:
        # the grids before any --detector: name the runs' own detector in the table and file
        points = [p if TYPE_KEY in p else {TYPE_KEY: own_type, **p} for p in points]
    print('[tune] open-loop scoring: the recorded y and u are replayed through the detector '
          'and the diagnoser; a run with another setting would have moved the closed loop. '
          'Confirm the choice with scripts/run.sh --params.')
    for rec in recordings:
        _print_recording(rec, keys)
    start = time.monotonic()
    per_bag = run_grid(recordings, points, jobs=jobs, cluster=args.cluster, quiet=args.quiet)
    grid_s = time.monotonic() - start
    rows = aggregate(per_bag)
    near = [distance_to_own(p, recordings) for p in points]
    order = sorted(range(len(rows)), key=lambda i: (choice_key(rows[i]), round(near[i], 9), i))
    chosen = order[0]
    front = pareto(rows)
    types = [p.get(TYPE_KEY, own_type) for p in points]
    fronts = type_fronts(rows, types)
    for i, r in enumerate(rows):
        r['pareto'] = i in front
        r['type_pareto'] = i in fronts[types[i]]
        r['chosen'] = i == chosen
    steps = sum(r.steps for r in recordings)
    print(f'[tune] {len(points)} grid points x {len(recordings)} bags ({steps} steps) scored in '
          f'{grid_s:.2f} s on {_where(jobs, args.cluster)}: '
          f'{steps * len(points) / max(grid_s, 1e-9):,.0f} steps x points/s '
          f'(bags read and prepared in {prep_s:.2f} s)')
    print(table(keys, points, rows, order, args.top))
    why = explain(rows, order, chosen)
    own = "the runs' own setting"
    print(f'[tune] chosen #{chosen}: {params_of(points[chosen]) or own}')
    print(f'[tune] why: {why}')
    for b, rec in enumerate(recordings):
        print(f'[tune]   on {rec.label}: {_bag_line(rec, per_bag[b], chosen)}')
    if len(fronts) > 1:
        for kind in fronts:
            best = next(i for i in order if types[i] == kind)
            print(f'[tune] best {kind}: #{best} {params_of(points[best])}: '
                  + ', '.join(f'{c} {_fmt(rows[best][c])}' for c in
                              ('feasible', 'missed', 'false_alarms', 'delay_mean',
                               'delay_max', 'misdiagnoses', 'recognition_mean')))
            for b, rec in enumerate(recordings):
                print(f'[tune]   on {rec.label}: {_bag_line(rec, per_bag[b], best)}')
    root = pathlib.Path(os.environ.get('FDA_ROOT', '.'))
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    out = pathlib.Path(args.out) if args.out else root / 'runs' / f'tune-{stamp}'
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / 'scores.csv', keys, points, rows)
    plot_tradeoff(out / 'tradeoff.png', rows, types, chosen)
    write_params(out / 'params.yaml', params_of(points[chosen]),
                 bags=[r.label for r in recordings], why=why)
    print(f'[tune] wrote {out}/scores.csv, tradeoff.png, params.yaml')
    if not rows[chosen]['feasible']:
        print('[tune] warning: no setting of the grid is free of missed detections and false '
              'alarms left engaged; widen the grid', file=sys.stderr)
        return 1
    return 0


def self_check(rec: Recording) -> str:
    """Does the replay of the run's own setting give the status the run recorded?"""
    if rec.recorded_status is None:
        return ''
    result = replay(rec, [rec.defaults])[0]
    length = rec.recorded_status.size
    status, matched = step_statuses(result, rec.steps)
    names = [''] + rec.names
    same = (status[0, :length] == rec.recorded_status) & np.array(
        [names[m + 1] == rec.recorded_matched[k] for k, m in enumerate(matched[0, :length])])
    if same.all():
        return (f'replay of the recorded setting reproduces the recorded status at all '
                f'{length} recorded steps')
    bad = np.flatnonzero(~same)
    return (f'warning: replay of the recorded setting differs from the recorded status at '
            f'{bad.size} steps (first at step {bad[0]})')


def _bag_line(rec: Recording, scores: dict, i: int) -> str:
    delays = ', '.join(f'{n} {_fmt(d) if not np.isnan(d) else "missed"}'
                       for n, d in zip(rec.failure_names, scores['delay'][i])) or 'no failure'
    return (f'delays {delays}; false alarms {scores["false_alarms"][i]}, left engaged '
            f'{"yes" if scores["left_engaged"][i] else "no"}, misdiagnoses '
            f'{scores["misdiagnoses"][i]}, switches {scores["switches"][i]}')


if __name__ == '__main__':
    # as fda_experiments.tune, not __main__: a cluster's workers import _task by that name
    from fda_experiments.tune import main as tune_main
    sys.exit(tune_main())
