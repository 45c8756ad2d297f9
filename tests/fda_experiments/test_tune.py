"""Offline tuning of detection and diagnosis on recorded runs (tune.sh, run.sh --params)."""
import csv
import dataclasses
import json
import shutil

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')
from fda_core.codes import STATUS_ANTICIPATED, STATUS_NOMINAL, STATUS_UNANTICIPATED  # noqa: E402
from fda_experiments import tune  # noqa: E402
from fda_bringup.bag import read_raw  # noqa: E402
from fda_bringup.run import main as run_main  # noqa: E402
from fda_bringup.summary import run_arrays  # noqa: E402
from fda_diagnosis.detectors import TrackingMseDetector, make_detector  # noqa: E402
from fda_diagnosis.diagnosis import DiagnosisCore, Diagnoser, evaluation_due  # noqa: E402
from fda_bringup.scenario import load_params_file, load_scenario  # noqa: E402
from fda_diagnosis.detectors import nominal_predictor  # noqa: E402

S1 = 's6_2_1_1_anticipated_then_combined'
S3 = 's6_3_false_alarm_noise_bursts'


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp('tune')
    folders = {}
    for name in (S1, S3):
        folders[name] = root / name
        assert run_main(['--scenario', name, '--out', str(folders[name]), '--in-process',
                         '--no-plots']) == 0
    return folders


# -- grid -------------------------------------------------------------------------------------

def test_grid_specs():
    assert tune.parse_grid('detector.threshold=1e-6:1e-3:log:4') == (
        'detector.threshold', [1e-6, 1e-5, 1e-4, 1e-3])
    assert tune.parse_grid('diagnosis.window=5,10,20') == ('diagnosis.window', [5, 10, 20])
    assert tune.parse_grid('detector.window=2:10:lin:5')[1] == [2, 4, 6, 8, 10]
    assert tune.parse_grid('diagnosis.window = 1:4:log:6')[1] == [1, 2, 3, 4]  # rounded, once
    assert tune.parse_grid('diagnosis.threshold=1e-4')[1] == [1e-4]
    keys, points = tune.expand_grid(['detector.threshold=1e-5,1e-4', 'detector.window=3,5'])
    assert keys == ['detector.threshold', 'detector.window'] and len(points) == 4
    assert points[1] == {'detector.threshold': 1e-5, 'detector.window': 5}
    # evaluate_every follows a gridded window (chapter VI), and params.yaml says so
    own = tune.Setting(7e-5, 5, 5, 10, float('nan'), 2)
    assert tune.setting_for(points[1], own).det_every == 5
    assert tune.setting_for({'detector.window': 3}, own).det_every == 3
    assert tune.setting_for({'detector.window': 3, 'detector.evaluate_every': 1},
                            own).det_every == 1
    assert tune.params_of({'detector.window': 3}) == {
        'detector.window': 3, 'detector.evaluate_every': 3}
    # the CUSUM's drift may be 0
    assert tune.parse_grid('detector.drift=0,0.01')[1] == [0.0, 0.01]


def test_a_grid_per_detector():
    keys, points = tune.expand_plan([('grid', 'detector.threshold=1e-5,1e-4'),
                                     ('detector', 'residual_cusum'),
                                     ('grid', 'detector.drift=0,0.01'),
                                     ('grid', 'detector.threshold=0.1,1')])
    assert keys == ['detector.type', 'detector.threshold', 'detector.drift']
    assert points[:2] == [{'detector.threshold': 1e-5}, {'detector.threshold': 1e-4}]
    assert points[2:] == [{'detector.type': 'residual_cusum', 'detector.drift': d,
                           'detector.threshold': t} for d in (0.0, 0.01) for t in (0.1, 1.0)]
    own = tune.Setting(7e-5, 5, 5, 10, float('nan'), 2)
    cusum = tune.setting_for(points[-1], own)
    assert (cusum.det_type, cusum.det_drift, cusum.det_threshold) == ('residual_cusum', 0.01, 1.0)
    assert tune.setting_for(points[0], own).det_type == 'residual_mse'
    # only --detector grids: the runs' own detector is not scored
    assert tune.expand_plan([('detector', 'residual_cusum')])[1] == [
        {'detector.type': 'residual_cusum'}]
    with pytest.raises(tune.TuneError, match='^--detector'):
        tune.expand_plan([('detector', 'tracking_cusum')])
    with pytest.raises(tune.TuneError, match="the CUSUM's"):
        tune.expand_plan([('detector', 'residual_mse'), ('grid', 'detector.drift=0.1')])
    with pytest.raises(tune.TuneError, match='given twice'):
        tune.expand_plan([('detector', 'residual_cusum'), ('grid', 'detector.drift=0.1'),
                          ('grid', 'detector.drift=0.2')])


@pytest.mark.parametrize('spec', [
    'detector.threshold', 'nope=1,2', '=1', 'detector.threshold=', 'detector.threshold=1e-6:1e-3',
    'detector.threshold=1e-6:1e-3:log', 'detector.threshold=0:1e-3:log:3',
    'detector.threshold=1:2:cubic:3', 'detector.threshold=1:2:lin:x',
    'detector.threshold=1:2:lin:0', 'detector.window=2.5', 'detector.threshold=-1',
    'detector.threshold=a,b', 'diagnosis.window=0', 'diagnosis.confirm_windows=1,,2',
    'detector.threshold=nan', 'detector.drift=-0.1', 'detector.drift=0:1:log:3'])
def test_a_malformed_grid_is_one_error_line_naming_the_option(spec, capsys):
    with pytest.raises(tune.TuneError, match='^--grid '):
        tune.parse_grid(spec)
    assert tune.main(['some/bag', '--grid', spec]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: --grid ')


def test_a_key_given_twice_is_refused():
    with pytest.raises(tune.TuneError, match='given twice'):
        tune.expand_grid(['detector.window=3', 'detector.window=5'])


# -- the vectorized replay is the Diagnoser, bit for bit --------------------------------------

def _sequential(scenario, y, u_previous):
    """Status and matched model of every step from the nodes' own cores, in order."""
    predictor = nominal_predictor(scenario.detection_setup)
    channels = list(scenario.plant.make_model().controlled_outputs)
    detector = make_detector(kind=scenario.detector.type, window=scenario.detector.window,
                             threshold=scenario.detector.threshold,
                             evaluate_every=scenario.detector.every,
                             forced_alarm_step=scenario.detector.forced_alarm_step,
                             drift=scenario.detector.drift)
    core = DiagnosisCore(scenario.detection_setup)
    status, matched = [], []
    for k in range(y.shape[0]):
        ny = predictor.update(y[k], u_previous[k])
        alarm = detector.update(k, y[k][channels], ny[channels]).alarm
        d = core.step(k, y=y[k], u_previous=u_previous[k], nominal_prediction=ny, alarm=alarm)
        status.append(d.status)
        matched.append(d.matched)
    return np.array(status), matched


def _replayed(rec, setting):
    result, = tune.replay(rec, [setting])
    status, matched = tune.step_statuses(result, rec.steps)
    names = [''] + rec.names
    return status[0], [names[m + 1] for m in matched[0]]


@pytest.mark.parametrize('name', [S1, S3])
def test_vectorized_replay_equals_the_sequential_diagnoser_on_recorded_runs(runs, name):
    folder = runs[name]
    rec = tune.load_recording(str(folder))
    arrays = run_arrays(folder / 'bag')
    y = arrays['y']
    u_previous = np.vstack([np.zeros((1, arrays['u_applied'].shape[1])), arrays['u_applied']])
    # thresholds placed exactly on a recorded metric and a recorded score: one ulp of
    # difference in the window sums would flip those decisions
    metric = arrays['metric'][np.isfinite(arrays['metric']) & (arrays['metric'] > 0)]
    on_metric = float(np.sort(metric)[len(metric) * 9 // 10])
    scores = arrays['model_scores'][np.isfinite(arrays['model_scores'])]
    on_score = float(np.sort(scores[scores > 0])[len(scores) // 50])
    points = [{}, {'detector.threshold': on_metric}, {'diagnosis.threshold': on_score},
              {'detector.window': 3, 'diagnosis.window': 5, 'diagnosis.confirm_windows': 1},
              {'detector.window': 10, 'detector.evaluate_every': 1, 'diagnosis.window': 20,
               'diagnosis.confirm_windows': 3, 'diagnosis.threshold': 1e-4},
              {'detector.threshold': 2e-4, 'detector.evaluate_every': 2},
              # Page's CUSUM of the same residual, decided on the same schedule
              {'detector.type': 'residual_cusum', 'detector.drift': 0.005,
               'detector.threshold': 0.25},
              {'detector.type': 'residual_cusum', 'detector.drift': 0.0,
               'detector.threshold': 0.05, 'detector.window': 1, 'detector.evaluate_every': 1,
               'diagnosis.confirm_windows': 1}]
    checked = set()
    for point in points:
        setting = tune.setting_for(point, rec.defaults)
        scenario = load_scenario(folder / 'scenario.yaml', overrides=tune.params_of(point))
        want_status, want_matched = _sequential(scenario, y, u_previous)
        status, matched = _replayed(rec, setting)
        assert np.array_equal(status, want_status), point
        assert matched == want_matched, point
        checked |= set(want_status.tolist())
    assert {STATUS_NOMINAL, STATUS_UNANTICIPATED} <= checked
    # an injected alarm (section 4.1.4) is an evaluation too
    forced = dataclasses.replace(rec, forced_alarm_step=52)
    scenario = load_scenario(folder / 'scenario.yaml',
                             overrides={'detector.forced_alarm_step': 52})
    want_status, want_matched = _sequential(scenario, y, u_previous)
    status, matched = _replayed(forced, rec.defaults)
    assert np.array_equal(status, want_status) and matched == want_matched
    if name == S1:
        assert STATUS_ANTICIPATED in checked


def _synthetic(m: int, n: int = 1500, seed: int = 1):
    """A residual that is quiet, noisy, or follows one of ``m`` signatures by turns."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    pf = np.stack([(0.02 + 0.01 * i) * np.sin(k * (i + 1) * np.pi / 150) for i in range(m)],
                  axis=1)
    r = 1e-4 * rng.standard_normal(n)
    for start in range(100, n, 200):
        kind = (start // 200) % (m + 2)
        seg = slice(start, start + 80)
        if kind < m:
            r[seg] = pf[seg, kind] + 3e-4 * rng.standard_normal(80)
        elif kind == m:
            r[seg] = 0.05 * rng.standard_normal(80)
    pf[rng.integers(0, n, 6), rng.integers(0, m, 6)] = np.nan   # a signature out of domain
    return r, pf


@pytest.mark.parametrize('m', [1, 3, 4])
def test_vectorized_replay_equals_the_sequential_diagnoser_on_synthetic_data(m):
    r, pf = _synthetic(m)
    n = r.size
    names = [f'post_failure_{i + 1}' for i in range(m)]
    thresholds = np.array([2e-4 * (i + 1) for i in range(m)])
    diag_sq = (r[:, None] - pf) ** 2
    rec = tune.Recording(
        label='synthetic', det_sq=r * r, diag_sq=np.where(np.isfinite(diag_sq), diag_sq, np.inf),
        names=names, bank_thresholds=thresholds, use_bank=True, forced_alarm_step=-1,
        defaults=tune.Setting(1e-5, 5, 5, 10, float('nan'), 2), onsets=np.zeros(0, int),
        failure_names=[], bank_models=[])
    # thresholds exactly on a window's mean square and on a window's score, as the
    # detector's sum(deque) and the diagnoser's np.sum(deque, axis=0) take them
    k = 1204
    on_metric = sum((r[k - 4:k + 1] ** 2).tolist()) / 5
    on_score = float(np.sum(list(rec.diag_sq[k - 9:k + 1]), axis=0)[0])
    settings = [tune.Setting(t, w, e, dw, dt, c)
                for t, w, e, dw, dt, c in [(1e-5, 5, 5, 10, float('nan'), 2),
                                           (on_metric, 5, 5, 10, on_score, 2),
                                           (3e-6, 5, 5, 7, 1e-4, 1), (1e-5, 4, 1, 10, 5e-4, 3),
                                           (3e-5, 10, 3, 25, float('nan'), 2),
                                           (1e-5, 8, 8, 8, 3e-3, 2)]]
    results = tune.replay(rec, settings)
    seen = set()
    for result in results:
        status, matched = tune.step_statuses(result, n)
        for row, i in enumerate(result.points):
            s = settings[i]
            detector = TrackingMseDetector(window=s.det_window, threshold=s.det_threshold,
                                           evaluate_every=s.det_every)
            diag = Diagnoser(names=names, window=s.diag_window, confirm_windows=s.confirm,
                             thresholds=thresholds if np.isnan(s.diag_threshold)
                             else [s.diag_threshold] * m)
            for k in range(n):
                alarm = detector.update(k, np.array([r[k]]), np.array([0.0])).alarm
                d = diag.update(k, residual=r[k], signatures=pf[k], alarm=alarm,
                                evaluate=evaluation_due(k, window=s.det_window,
                                                        every=s.det_every))
                assert status[row, k] == d.status, (s, k)
                assert ([''] + names)[matched[row, k] + 1] == d.matched, (s, k)
                seen.add(d.status)
    assert seen == {0, 1, 2, 3}


# -- scores -----------------------------------------------------------------------------------

def _recording(det_sq, diag_sq, names, onsets=(), models=()):
    return tune.Recording(
        label='case', det_sq=np.asarray(det_sq, float), diag_sq=np.asarray(diag_sq, float),
        names=names, bank_thresholds=np.full(len(names), 0.5), use_bank=True,
        forced_alarm_step=-1, defaults=tune.Setting(0.1, 5, 5, 10, float('nan'), 2),
        onsets=np.array(onsets, dtype=np.int64), failure_names=[f'f{i}' for i in onsets],
        bank_models=list(models))


def _scores(rec, settings):
    return tune.score(rec, tune.replay(rec, settings), len(settings))


def test_scores_of_a_case_with_known_delays_and_false_alarms():
    n = 200
    det_sq = np.zeros(n)
    det_sq[20:23] = 1.0      # a burst: one false alarm, revoked by the double check
    det_sq[101:] = 1.0       # the failure from T = 100 acts on y(101) on
    diag_sq = np.ones((n, 1))
    diag_sq[101:] = 0.0      # ... and the bank model explains it
    rec = _recording(det_sq, diag_sq, ['m0'], onsets=[100], models=['m0'])
    own, deaf = rec.defaults, dataclasses.replace(rec.defaults, det_threshold=2.0)
    s = _scores(rec, [own, deaf])
    # evaluations every 5 steps from k = 4: alarm at 24 (episode), 29/34 quiet -> FALSE_ALARM,
    # 39 NOMINAL; alarm at 104 (delay 4), scores under 0.5 once the window is past the onset,
    # at 114: ANTICIPATED m0 (recognition 14)
    assert s['delay'][0].tolist() == [4.0] and s['recognition'][0].tolist() == [14.0]
    assert s['false_alarms'][0] == 1 and s['left_engaged'][0] == 0
    assert s['misdiagnoses'][0] == 0 and s['switches'][0] == 5
    assert np.isnan(s['delay'][1, 0]) and s['false_alarms'][1] == 0 and s['switches'][1] == 0
    rows = tune.aggregate([s])
    assert rows[0] == {'missed': 0, 'false_alarms': 1, 'left_engaged': 0, 'misdiagnoses': 0,
                       'delay_mean': 4.0, 'delay_max': 4, 'recognition_mean': 14.0,
                       'unrecognized': 0, 'flapping_per_100': 2.5, 'feasible': True}
    assert rows[1]['missed'] == 1 and not rows[1]['feasible'] and rows[1]['delay_mean'] is None
    assert tune.choice_key(rows[0]) < tune.choice_key(rows[1])
    # a second model, first in the bank, that explains the residual as well: the diagnoser takes
    # it (lowest score, first on a tie), every ANTICIPATED evaluation is a misdiagnosis
    rec2 = _recording(det_sq, np.hstack([diag_sq, diag_sq]), ['m1', 'm0'], onsets=[100],
                      models=['m0'])
    s2 = _scores(rec2, [own])
    assert s2['misdiagnoses'][0] == (199 - 114) // 5 + 1
    assert np.isnan(s2['recognition'][0, 0]) and tune.aggregate([s2])[0]['unrecognized'] == 1
    # no failure, an alarm at the end: a false alarm left engaged
    tail = np.zeros(n)
    tail[190:] = 1.0
    s3 = _scores(_recording(tail, np.ones((n, 1)), ['m0']), [own])
    assert s3['false_alarms'][0] == 1 and s3['left_engaged'][0] == 1
    assert not tune.aggregate([s3])[0]['feasible']


def test_pareto_front():
    rows = [{'feasible': True, 'false_alarms': fa, 'delay_mean': d}
            for fa, d in [(0, 9.0), (1, 4.0), (1, 6.0), (3, 2.0), (3, 2.0)]]
    rows.append({'feasible': False, 'false_alarms': 0, 'delay_mean': 1.0})
    assert tune.pareto(rows) == [0, 1, 3, 4]


# -- the acceptance flow on real runs ---------------------------------------------------------

def test_tuning_both_runs_and_reproducing_the_choice(runs, tmp_path, capsys):
    out = tmp_path / 'tune'
    code = tune.main([str(runs[S1]), str(runs[S3] / 'bag'), '--grid',
                      'detector.threshold=3e-5,7e-5,2e-4,1e-3', '--grid',
                      'diagnosis.confirm_windows=2,3', '--out', str(out), '--jobs', '2',
                      '--quiet'])
    text = capsys.readouterr().out
    assert code == 0, text
    assert 'open-loop' in text and text.count('ground truth: bag topic ground_truth') == 2
    assert text.count('reproduces the recorded status at all') == 2
    with open(out / 'scores.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8 and (out / 'tradeoff.png').stat().st_size > 0
    chosen, = [r for r in rows if r['chosen'] == '1']
    assert chosen['missed'] == '0' and chosen['left_engaged'] == '0'
    own, = [r for r in rows if float(r['detector.threshold']) == 7e-5
            and r['diagnosis.confirm_windows'] == '2']
    assert own['feasible'] == '1'
    params = yaml.safe_load((out / 'params.yaml').read_text())
    assert set(params) == {'detector.threshold', 'diagnosis.confirm_windows'}
    assert params['detector.threshold'] == float(chosen['detector.threshold'])
    # the written params reproduce the behaviour in closed-loop runs
    for name in (S1, S3):
        folder = tmp_path / f'again-{name}'
        assert run_main(['--scenario', name, '--params', str(out / 'params.yaml'), '--out',
                         str(folder), '--in-process', '--no-plots']) == 0
        resolved = load_scenario(folder / 'scenario.yaml')
        assert resolved.detector.threshold == params['detector.threshold']
        assert resolved.diagnosis.confirm_windows == params['diagnosis.confirm_windows']
        summary = json.loads((folder / 'summary.json').read_text())
        if name == S3:
            assert summary['status_timeline'][-1][1] == 'NOMINAL'
        else:
            assert summary['first_recognition_step']['f1'] is not None


SMALL_GRID = ['--grid', 'detector.threshold=3e-5,7e-5,2e-4,1e-3', '--grid',
              'diagnosis.confirm_windows=2,3']


def test_a_grid_on_a_local_dask_cluster_gives_the_same_scores_csv(runs, tmp_path, capsys):
    bags = [str(runs[S1]), str(runs[S3])]
    assert tune.main([*bags, *SMALL_GRID, '--out', str(tmp_path / 'pool'), '--jobs', '2',
                      '--quiet']) == 0
    assert '2 process(es): ' in capsys.readouterr().out
    assert tune.main([*bags, *SMALL_GRID, '--out', str(tmp_path / 'dask'), '--jobs', '2',
                      '--quiet', '--cluster', 'local']) == 0
    assert '2 process(es) of a local Dask cluster: ' in capsys.readouterr().out
    pool, dask = ((tmp_path / kind / 'scores.csv').read_bytes() for kind in ('pool', 'dask'))
    assert pool == dask and pool.count(b'\n') == 9
    assert ((tmp_path / 'pool' / 'params.yaml').read_text().splitlines()[-2:]
            == (tmp_path / 'dask' / 'params.yaml').read_text().splitlines()[-2:])


def test_a_grid_shows_plain_progress_lines_where_stderr_is_no_terminal(runs, tmp_path, capsys,
                                                                       monkeypatch):
    monkeypatch.delenv('FDA_PROGRESS', raising=False)
    assert tune.main([str(runs[S1]), str(runs[S3]), *SMALL_GRID, '--out', str(tmp_path),
                      '--jobs', '2']) == 0
    err = capsys.readouterr().err
    assert '\r' not in err
    assert '[tune: reading] 2/2 bags (100 %)' in err
    last = err.splitlines()[-1]
    assert last.startswith('[tune] 16/16 (setting, bag) pairs (100 %), ') and last.endswith('done')


def test_a_cusum_grid_beside_the_runs_own_detector(runs, tmp_path, capsys):
    out = tmp_path / 'tune'
    code = tune.main([str(runs[S1]), str(runs[S3]), '--grid', 'detector.threshold=3e-5,7e-5,2e-4',
                      '--detector', 'residual_cusum', '--grid', 'detector.drift=0,0.005,0.01',
                      '--grid', 'detector.threshold=0.01,0.25,1.0', '--out', str(out),
                      '--jobs', '1', '--quiet'])
    text = capsys.readouterr().out
    assert code == 0, text
    assert text.count('reproduces the recorded status at all') == 2
    assert 'best residual_mse' in text and 'best residual_cusum' in text
    with open(out / 'scores.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3 + 9 and (out / 'tradeoff.png').stat().st_size > 0
    by_type = {kind: [r for r in rows if r['detector.type'] == kind]
               for kind in ('residual_mse', 'residual_cusum')}
    assert len(by_type['residual_mse']) == 3 and len(by_type['residual_cusum']) == 9
    fronts = {kind: [r for r in group if r['type_pareto'] == '1']
              for kind, group in by_type.items()}
    assert fronts['residual_mse'] and fronts['residual_cusum']
    assert all(r['feasible'] == '1' for front in fronts.values() for r in front)
    # the noise bursts of 6.3 raise the windowed MSE on every feasible setting; a CUSUM with a
    # high h sums them up with their signs and lets them pass, at the price of a late alarm on
    # the incipient failure of 6.2.1.1
    mse_fewest = min(int(r['false_alarms']) for r in fronts['residual_mse'])
    cusum_fewest = min(fronts['residual_cusum'], key=lambda r: int(r['false_alarms']))
    assert int(cusum_fewest['false_alarms']) < mse_fewest
    assert float(cusum_fewest['delay_mean']) > min(float(r['delay_mean'])
                                                   for r in fronts['residual_mse'])
    # a chosen CUSUM setting is a params file run.sh takes
    params = tune.params_of({k: (v if k == 'detector.type' else float(v))
                             for k, v in cusum_fewest.items()
                             if k in ('detector.type', 'detector.drift', 'detector.threshold')})
    tune.write_params(out / 'cusum.yaml', params, bags=['a'], why='test')
    assert load_params_file(out / 'cusum.yaml')['detector.type'] == 'residual_cusum'
    resolved = load_scenario(runs[S3] / 'scenario.yaml',
                             overrides=load_params_file(out / 'cusum.yaml'))
    assert resolved.detector.cusum and resolved.diagnosis.enabled


def test_params_file_flags_win_and_bad_files_are_refused(tmp_path, capsys):
    good = tmp_path / 'params.yaml'
    good.write_text('steps: 40\nseed: 3\ndetector.threshold: 1e-4\n')
    assert load_params_file(good) == {'steps': 40, 'seed': 3, 'detector.threshold': 1e-4}
    out = tmp_path / 'run'
    assert run_main(['--scenario', S1, '--params', str(good), '--steps', '30', '--out', str(out),
                     '--in-process', '--no-plots']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['steps'] == 30 and summary['seed'] == 3
    assert load_scenario(out / 'scenario.yaml').detector.threshold == 1e-4
    capsys.readouterr()
    for i, text in enumerate(['- a list\n', 'nope.field: 1\n', 'detector.window: [1, 2]\n',
                              'detector: {window: 3}\n', 'a: [unclosed\n', '']):
        bad = tmp_path / f'bad{i}.yaml'
        bad.write_text(text)
        assert run_main(['--scenario', S1, '--params', str(bad), '--out',
                         str(tmp_path / f'never{i}')]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f'error: {bad}'), err
        assert not (tmp_path / f'never{i}').exists()
    assert run_main(['--scenario', S1, '--params', str(tmp_path / 'missing.yaml')]) == 2
    assert 'missing.yaml' in capsys.readouterr().err


# -- damaged inputs ---------------------------------------------------------------------------

def test_a_truncated_bag_is_scored_up_to_its_last_complete_chunk(runs, tmp_path, capsys):
    cut = tmp_path / 'cut'
    cut.mkdir()
    shutil.copy(runs[S1] / 'scenario.yaml', cut / 'scenario.yaml')
    shutil.copytree(runs[S1] / 'bag', cut / 'bag')
    mcap = next((cut / 'bag').glob('*.mcap'))
    data = mcap.read_bytes()
    # cut between the two onsets (125, 430), far from both: a bag that ends a few steps after
    # an onset scores that failure as missed, and tune exits 1; the bytes per step vary a
    # little from run to run, so the cut keeps a wide margin to either onset
    mcap.write_bytes(data[:int(len(data) * 0.45)])
    messages, _, note = read_raw(cut)
    assert 0 < len(messages) and 'recovered' in note
    assert 200 < tune.load_recording(str(cut)).steps < 400
    for arg in (cut, mcap):
        assert tune.main([str(arg), '--out', str(tmp_path / 'out'), '--quiet']) == 0
        text = capsys.readouterr().out
        assert f'recovered {len(messages)} messages' in text
    rec = tune.load_recording(str(cut))
    assert 0 < rec.steps < 801
    assert any('recovered' in n for n in rec.notes)


def test_ground_truth_falls_back_to_the_scenario_file(runs, monkeypatch):
    with_topic = tune.load_recording(str(runs[S1]))
    assert with_topic.truth_source == 'bag topic ground_truth'
    read = tune.read_topics

    def without_truth(path):
        topics, note = read(path)
        topics.pop('ground_truth')
        return topics, note
    monkeypatch.setattr(tune, 'read_topics', without_truth)
    rec = tune.load_recording(str(runs[S1]))
    assert rec.truth_source.startswith(f'{runs[S1] / "scenario.yaml"} failures')
    assert rec.onsets.tolist() == with_topic.onsets.tolist() == [125, 430]
    assert rec.bank_models == with_topic.bank_models == ['post_failure_1', 'post_failure_2']


@pytest.mark.parametrize('content', [b'', b'\x00\x01garbage' * 50,
                                     b'\x89MCAP0\r\n' + b'\xff' * 64])
def test_an_unreadable_bag_is_one_error_line_and_exit_2(tmp_path, capsys, content):
    path = tmp_path / 'x.mcap'
    path.write_bytes(content)
    assert tune.main([str(path), '--quiet']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: '), err
    assert tune.main([str(tmp_path / 'nothing-here')]) == 2
    assert 'no such run folder' in capsys.readouterr().err


def test_combined_failures_are_scored_as_unanticipated(runs, tmp_path, capsys):
    # From 430 on f1 and f2 act together: no single bank model is right, so matching
    # post_failure_2 there is a misdiagnosis (the loose 1e-4 of section 6.2.1.3 does)
    out = tmp_path / 'tune'
    assert tune.main([str(runs[S1]), '--grid', 'diagnosis.threshold=5e-6,1e-4', '--out',
                      str(out), '--quiet']) == 0
    capsys.readouterr()
    with open(out / 'scores.csv') as fh:
        rows = {float(r['diagnosis.threshold']): r for r in csv.DictReader(fh)}
    assert rows[5e-6]['misdiagnoses'] == '0' and int(rows[1e-4]['misdiagnoses']) > 0
    assert rows[5e-6]['chosen'] == '1'
