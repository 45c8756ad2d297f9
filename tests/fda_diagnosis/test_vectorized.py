"""The vectorized detection and diagnosis (what tune scores grids with) against the scalar
stages the nodes and the lock-step run call, on random series: the same alarms, metrics and
statuses at every step."""
import functools
import math
import pathlib

import numpy as np
from fda_bringup.scenario import load_scenario
from fda_diagnosis.detectors import (TrackingMseDetector, cusum_evaluations, detector_evaluations,
                                     first_alarm_steps, held_alarms, make_detector,
                                     sequential_sum)
from fda_diagnosis.diagnosis import (Diagnoser, DiagnosisCore, decide_series, evaluation_steps,
                                     held_statuses, signature_errors, window_scores)
from fda_diagnosis.stage import (DetectionStage, Setting, record_series, replay_series,
                                 step_statuses)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIO = ROOT / 'scenarios' / 's6_2_1_1_anticipated_then_combined.yaml'
PROPERTY = settings(max_examples=200, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
# the two forms add the same numbers in the same order: equal, up to this (relative)
RTOL = 1e-13
BAD = [math.nan, math.inf, -math.inf]


def test_window_sums_are_the_detectors_and_the_diagnosers_bit_for_bit():
    rng = np.random.default_rng(7)
    x = rng.standard_normal(3000) * 10.0 ** rng.integers(-6, 1, 3000)
    for window, every in ((5, 5), (7, 1), (20, 3)):
        detector = TrackingMseDetector(window=window, threshold=1.0, evaluate_every=every)
        metrics = [detector.update(k, np.array([v]), np.array([0.0])).metric
                   for k, v in enumerate(x)]
        steps = evaluation_steps(x.size, window, every)
        got = sequential_sum(x * x, steps, window) / window
        assert np.array_equal(got, np.array(metrics)[steps])
    for m in (1, 4):
        sq = rng.random((600, m)) * 10.0 ** rng.integers(-9, 1, (600, 1))
        diag = Diagnoser(names=[f'm{i}' for i in range(m)], thresholds=[1.0] * m, window=10)
        scores = [diag.update(k, residual=0.0, signatures=-np.sqrt(row), evaluate=False,
                              alarm=False).scores for k, row in enumerate(sq)]
        steps = np.arange(9, 600)
        want = np.array(scores)[steps]
        assert np.array_equal(window_scores((0.0 + np.sqrt(sq)) ** 2, steps, 10), want)


# -- the detector -----------------------------------------------------------------------------

SAMPLES = st.floats(-2.0, 2.0) | st.sampled_from([0.0, 0.5, -0.5, 1e-3, 4.0, -4.0] + BAD)


@st.composite
def detector_cases(draw):
    n = draw(st.integers(1, 60))
    width = draw(st.integers(1, 2))
    row = st.lists(SAMPLES, min_size=width, max_size=width)
    case = {
        'y': draw(st.lists(row, min_size=n, max_size=n)),
        'reference': draw(st.lists(row, min_size=n, max_size=n)),
        'held': draw(st.lists(st.booleans(), min_size=n, max_size=n)),
        'kind': draw(st.sampled_from(['tracking_mse', 'residual_mse', 'tracking_abs',
                                      'residual_abs'])),
        'output_range': draw(st.sampled_from([None, (-3.0, 3.0)])),
        'start_step': draw(st.integers(0, n + 1)),
        'forced': draw(st.integers(-1, n + 1)),
        'schedules': draw(st.lists(st.tuples(st.integers(1, 12), st.integers(1, 12)),
                                   min_size=1, max_size=3, unique=True)),
        'thresholds': draw(st.lists(st.sampled_from([1e-3, 0.1, 0.5, 1.0, 2.0, 8.0])
                                    | st.floats(1e-4, 20.0), min_size=1, max_size=4)),
    }
    return case


def _scalar_detector(case, window, every, threshold):
    det = make_detector(kind=case['kind'], window=window, threshold=threshold,
                        evaluate_every=every, forced_alarm_step=case['forced'],
                        output_range=case['output_range'], start_step=case['start_step'])
    with np.errstate(invalid='ignore'):     # inf - inf: a term of inf, as any non-finite
        return [det.update(k, np.array(y), np.array(r), input_held=h)
                for k, (y, r, h) in enumerate(zip(case['y'], case['reference'], case['held']))]


@PROPERTY
@given(detector_cases())
def test_the_vectorized_detector_is_the_scalar_one(case):
    n = len(case['y'])
    at = np.arange(n)
    terms = None
    for window, every in case['schedules']:
        steps, metric = detector_evaluations(
            np.array([d.error for d in _scalar_detector(case, window, every, 1.0)]),
            window=window, every=every)
        alarm, held = held_alarms(steps, metric, case['thresholds'], at,
                                  forced_alarm_step=case['forced'])
        first = first_alarm_steps(steps, metric, case['thresholds'],
                                  forced_alarm_step=case['forced'], n=n)
        for i, threshold in enumerate(case['thresholds']):
            scalar = _scalar_detector(case, window, every, threshold)
            errors = np.array([d.error for d in scalar])
            if terms is None:
                terms = errors
            # a window's term does not depend on the window
            np.testing.assert_array_equal(errors, terms)
            assert alarm[i].tolist() == [d.alarm for d in scalar]
            np.testing.assert_allclose(held, [d.metric for d in scalar], rtol=RTOL, atol=0.0,
                                       equal_nan=True)
            assert [int(first[i]) if first[i] <= k else -1 for k in range(n)] == [
                d.first_alarm_step for d in scalar]


# -- the CUSUM --------------------------------------------------------------------------------

@st.composite
def cusum_cases(draw):
    case = draw(detector_cases())
    case['kind'] = draw(st.sampled_from(['tracking_cusum', 'residual_cusum']))
    case['drifts'] = draw(st.lists(st.sampled_from([0.0, 0.1, 0.5, 1.0]) | st.floats(0.0, 3.0),
                                   min_size=1, max_size=3, unique=True))
    return case


def _scalar_cusum(case, window, every, threshold, drift):
    det = make_detector(kind=case['kind'], window=window, threshold=threshold,
                        evaluate_every=every, forced_alarm_step=case['forced'],
                        output_range=case['output_range'], start_step=case['start_step'],
                        drift=drift)
    return [det.update(k, np.array(y), np.array(r), input_held=h)
            for k, (y, r, h) in enumerate(zip(case['y'], case['reference'], case['held']))]


def _signal(detections, width):
    """The recorded comparisons s(k), a NaN row where the sample was left out."""
    return np.array([d.signal if d.signal else [math.nan] * width for d in detections],
                    dtype=float).reshape(len(detections), width)


@PROPERTY
@given(cusum_cases())
def test_the_vectorized_cusum_is_the_scalar_one(case):
    n, width = len(case['y']), len(case['y'][0])
    at = np.arange(n)
    for window, every in case['schedules']:
        signal = _signal(_scalar_cusum(case, window, every, 1.0, 0.0), width)
        steps, metric = cusum_evaluations(signal, case['drifts'], window=window, every=every)
        for j, drift in enumerate(case['drifts']):
            alarm, held = held_alarms(steps, metric[j], case['thresholds'], at,
                                      forced_alarm_step=case['forced'])
            first = first_alarm_steps(steps, metric[j], case['thresholds'],
                                      forced_alarm_step=case['forced'], n=n)
            for i, threshold in enumerate(case['thresholds']):
                scalar = _scalar_cusum(case, window, every, threshold, drift)
                # the comparisons do not depend on the setting
                np.testing.assert_array_equal(_signal(scalar, width), signal)
                assert alarm[i].tolist() == [d.alarm for d in scalar]
                np.testing.assert_allclose(held, [d.metric for d in scalar], rtol=RTOL,
                                           atol=0.0, equal_nan=True)
                assert [int(first[i]) if first[i] <= k else -1 for k in range(n)] == [
                    d.first_alarm_step for d in scalar]


def test_the_cusum_and_the_mse_leave_out_the_same_samples():
    # one recorded series replays both: the CUSUM's error is the (3.57)/(6.1) term
    rng = np.random.default_rng(3)
    y = rng.standard_normal((200, 1)) * 2.0
    y[rng.integers(0, 200, 20)] = math.nan
    held = rng.random(200) < 0.1
    for kind in ('tracking', 'residual'):
        mse = make_detector(kind=f'{kind}_mse', window=3, threshold=1.0, evaluate_every=1,
                            output_range=(-3.0, 3.0), start_step=5)
        cusum = make_detector(kind=f'{kind}_cusum', window=3, threshold=1.0, evaluate_every=1,
                              output_range=(-3.0, 3.0), start_step=5, drift=0.2)
        for k in range(200):
            a = mse.update(k, y[k], [0.1], input_held=held[k])
            b = cusum.update(k, y[k], [0.1], input_held=held[k])
            assert a.signal == b.signal and a.measurement == b.measurement
            np.testing.assert_array_equal(a.error, b.error)


# -- the diagnoser ----------------------------------------------------------------------------

VALUES = st.sampled_from([0.0, 0.1, 0.2, -0.1, 0.5]) | st.floats(-1.0, 1.0)


@st.composite
def diagnoser_cases(draw):
    n = draw(st.integers(1, 60))
    m = draw(st.integers(0, 4))
    flags = st.lists(st.booleans(), min_size=n, max_size=n)
    count = draw(st.integers(1, 4))
    return {
        'residual': draw(st.lists(VALUES, min_size=n, max_size=n)),
        'signatures': draw(st.lists(st.lists(VALUES | st.sampled_from(BAD), min_size=m,
                                             max_size=m), min_size=n, max_size=n)),
        'pushed': draw(st.lists(st.booleans() | st.just(True), min_size=n, max_size=n)),
        'evaluate': draw(flags),
        'alarms': draw(st.lists(flags, min_size=count, max_size=count)),
        'windows': draw(st.lists(st.integers(1, 12), min_size=count, max_size=count)),
        'thresholds': draw(st.lists(st.lists(st.sampled_from([0.01, 0.05, 0.3, 2.0]),
                                             min_size=m, max_size=m),
                                    min_size=count, max_size=count)),
        'confirm': draw(st.lists(st.integers(1, 3), min_size=count, max_size=count)),
        'use_bank': draw(st.booleans()),
        'm': m,
    }


@PROPERTY
@given(diagnoser_cases())
def test_the_vectorized_diagnoser_is_the_scalar_one(case):
    n, m = len(case['residual']), case['m']
    names = [f'm{i}' for i in range(m)]
    pushed = np.array(case['pushed'])
    rows = np.array([signature_errors(r, pf) for r, pf in
                     zip(case['residual'], case['signatures'])]).reshape(n, m)
    steps = np.flatnonzero(np.array(case['evaluate']) & pushed)
    alarms = np.array(case['alarms'])
    status, matched = decide_series(rows, pushed, steps, alarms[:, steps],
                                    windows=case['windows'], thresholds=case['thresholds'],
                                    confirm=case['confirm'], use_bank=case['use_bank'])
    status, matched = held_statuses(steps, status, matched, n)
    for i, (window, thresholds, confirm) in enumerate(zip(case['windows'], case['thresholds'],
                                                          case['confirm'])):
        diag = Diagnoser(names=names, thresholds=thresholds, window=window,
                         confirm_windows=confirm, use_bank=case['use_bank'])
        want = [diag.update(k, residual=case['residual'][k], signatures=case['signatures'][k],
                            evaluate=case['evaluate'][k], alarm=bool(alarms[i, k]))
                if pushed[k] else diag.hold(k) for k in range(n)]
        assert status[i].tolist() == [d.status for d in want]
        assert [([''] + names)[j + 1] for j in matched[i]] == [d.matched for d in want]


# -- the whole stage, on a scenario's own nominal model and bank ------------------------------

@functools.lru_cache(maxsize=None)
def _scenario(**overrides):
    return load_scenario(SCENARIO, overrides={'plant.output_range': [-1.0, 1.0],
                                              **overrides}).detection_setup


OUTPUTS = st.floats(-0.6, 0.6) | st.sampled_from([0.0, 0.2, 1.5, -2.0] + BAD)
SETTINGS = st.builds(Setting, det_threshold=st.sampled_from([1e-3, 0.01, 0.05, 0.2]),
                     det_window=st.integers(1, 8), det_every=st.integers(1, 8),
                     diag_window=st.integers(1, 12),
                     diag_threshold=st.sampled_from([math.nan, 0.01, 0.1, 1.0]),
                     confirm=st.integers(1, 3),
                     det_type=st.sampled_from(['residual_mse', 'residual_cusum']),
                     det_drift=st.sampled_from([0.0, 0.01, 0.1]))


def _scalar_run(base: dict, s: Setting, y, u):
    """Status, matched model, alarm and metric of every step from the nodes' own cores."""
    overrides = dict(base, **{'detector.type': s.det_type, 'detector.drift': s.det_drift,
                              'detector.threshold': s.det_threshold,
                              'detector.window': s.det_window,
                              'detector.evaluate_every': s.det_every,
                              'diagnosis.window': s.diag_window,
                              'diagnosis.confirm_windows': s.confirm})
    if not math.isnan(s.diag_threshold):
        overrides['diagnosis.threshold'] = s.diag_threshold
    scenario = _scenario(**overrides)
    stage, core = DetectionStage(scenario), DiagnosisCore(scenario)
    rows = []
    for k in range(len(y)):
        out = stage.step(k, y[k], u[k])
        d = core.take(k, y=y[k], u_previous=u[k], status=out)
        rows.append((d.status, d.matched, out.alarm, out.detection.metric))
    return [list(column) for column in zip(*rows)]


@settings(PROPERTY, max_examples=25)
@given(st.integers(5, 90).flatmap(lambda n: st.tuples(
    st.lists(OUTPUTS, min_size=n, max_size=n), st.lists(st.floats(-1.0, 1.0), min_size=n,
                                                        max_size=n))),
       st.integers(0, 12), st.integers(-1, 40), st.lists(SETTINGS, min_size=1, max_size=3))
def test_the_vectorized_stage_is_the_scalar_one_on_a_scenario(series, start, forced, chosen):
    y, u = (np.array(v, dtype=float).reshape(-1, 1) for v in series)
    base = {'detector.start_step': start,
            'detector.forced_alarm_step': None if forced < 0 else forced}
    recorded = record_series(_scenario(**base), y, u)
    results = replay_series(recorded, chosen)
    names = [''] + recorded.names
    for result in results:
        status, matched = step_statuses(result, len(y))
        for row, i in enumerate(result.points):
            s = chosen[i]
            want_status, want_matched, want_alarm, want_metric = _scalar_run(base, s, y, u)
            assert status[row].tolist() == want_status, s
            assert [names[j + 1] for j in matched[row]] == want_matched, s
            assert result.alarm[row].tolist() == [want_alarm[k] for k in result.steps], s
            if s.det_type == 'residual_cusum':
                steps, metric = cusum_evaluations(recorded.signal, [s.det_drift],
                                                  window=s.det_window, every=s.det_every)
                metric = metric[0]
            else:
                steps, metric = detector_evaluations(recorded.terms, window=s.det_window,
                                                     every=s.det_every)
            alarm, held = held_alarms(steps, metric, [s.det_threshold], np.arange(len(y)),
                                      forced_alarm_step=recorded.forced_alarm_step)
            assert alarm[0].tolist() == want_alarm, s
            np.testing.assert_allclose(held, want_metric, rtol=RTOL, atol=0.0, equal_nan=True)
