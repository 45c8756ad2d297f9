"""fda_experiments.compare: the rows, the random failure family, one run, the table."""
import math
import re

import numpy as np
import pytest
from fda_bringup.run import resolve_scenario
from fda_bringup.scenario import load_scenario
from fda_core.errors import ScenarioError
from fda_experiments import compare
from fda_experiments.compare import Cell, Row, load_comparison, random_failures, run_task
from fda_experiments.robustness import documented_combinations

NUMBER = r'(-?[0-9.]+(?:e-?[0-9]+)?)'
SMOOTH = re.compile(rf'^{NUMBER}\*(tanh|sin)\({NUMBER}\*(y\(k\)|y\(k-1\)|u\(k\))\)$')
POLY = re.compile(rf'^{NUMBER}\*(y\(k\)|y\(k-1\))\*(y\(k\)|y\(k-1\))$')   # none of u


def test_the_spec_lists_every_accommodated_scenario():
    listed = {row.scenario for row in load_comparison().rows if not row.group.startswith('random')}
    assert listed == {name for name, _ in documented_combinations()}


def test_every_row_runs_noise_free_and_under_each_variance():
    rows = [r for r in load_comparison().rows if r.label == 's4_1_1_1_abrupt']
    assert [r.overrides['noise.variance'] for r in rows] == [0.0, 1e-4, 4e-4]
    assert all(r.seeds == tuple(range(20)) and r.overrides['steps'] == 600 for r in rows)


def test_random_failures_are_the_family_reproducible_and_disjoint():
    a, b = (random_failures(seed, 50, input_slope=0.006) for seed in (101, 202))
    assert a == random_failures(101, 50, input_slope=0.006)
    exprs_a = {f['expression'] for fs in a for f in fs}
    assert not exprs_a & {f['expression'] for fs in b for f in fs}
    failures = [f for fs in a for f in fs]
    assert any(len(fs) == 2 for fs in a) and any(len(fs) == 1 for fs in a)   # consecutive, single
    assert {f.get('profile', 'abrupt') for f in failures} == {'abrupt', 'incipient'}
    for fs in a:
        assert 50 <= fs[0]['T'] < 200
        if len(fs) == 2:
            assert 100 <= fs[1]['T'] - fs[0]['T'] < 200
        for failure in fs:
            terms = failure['expression'].split(' + ')
            assert 1 <= len(terms) <= 3 and all(
                SMOOTH.match(t) or POLY.match(t) for t in terms), failure
    # a list's terms of u(k) change the input gain by at most input_slope together: <= 1/6
    # each (at most two failures of three terms); slope of a*tanh(b*u) and a*sin(b*u): |a b|
    slopes = [abs(float(m[1]) * float(m[3])) for fs in a for f in fs
              for m in map(SMOOTH.match, f['expression'].split(' + ')) if m and m[4] == 'u(k)']
    assert slopes and max(slopes) <= 0.006 / 6 * (1 + 1e-3)   # 4 significant digits printed
    # each draw is a valid scenario failure block of the NARMA and the case-4 plant
    for name in ('s4_1_0_no_failure', 's4_4_1_abrupt'):
        scenario = load_scenario(resolve_scenario(name), overrides={'failures': a[0]})
        assert len(scenario.failures) == len(a[0])


def test_a_fault_free_deadbeat_run_tracks_exactly():
    # §4.1: the nominal controller (4.3) inverts the exact model, so y(k) = y_d(k)
    row = Row(group='g', label='l', scenario='s4_1_0_no_failure', overrides={'steps': 100})
    result = run_task(row, 'nominal', 0)
    assert result['admitted'] and result['bounded']
    assert result['rms'] < 1e-12 and result['us'] > 0


def test_a_law_the_scenario_refuses_is_not_admitted():
    row = Row(group='g', label='l', scenario='s4_4_1_abrupt', overrides={'steps': 50})
    assert run_task(row, 'first', 0)['admitted'] is False


def test_cells_count_bounded_runs_and_pick_the_best_bounded_law():
    runs = {'a': [(True, 0.1), (True, 0.5)], 'b': [(True, 0.05), (False, None)],
            'c': [(True, 0.2), (True, 0.2)]}
    line = {}
    for law, results in runs.items():
        cell = line.setdefault(law, Cell())
        for bounded, rms in results:
            cell.add({'admitted': True, 'bounded': bounded, 'rms': rms, 'us': 10.0})
    line['d'] = Cell()
    line['d'].add({'admitted': False, 'reason': 'x'})
    assert (line['a'].bounded, line['a'].runs) == (2, 2)
    assert line['a'].mean == pytest.approx(0.3) and line['a'].worst == 0.5
    assert math.isinf(line['b'].worst)            # an unbounded run: no worst RMS
    assert compare.best_law(line) == 'c'          # b's lower mean does not count
    assert compare.format_cell(line['d'], best=False) == 'n/a'
    assert compare.format_cell(line['b'], best=False) == '1/2 · 0.05 / unb. · 10 µs'


@pytest.mark.parametrize('text,field', [
    ('laws: [nominal, magic]\n', 'laws[1]'),
    ('laws: [nominal]\nrows: [{steps: 5}]\n', 'rows[0].scenario'),
    ('laws: [nominal]\nnoise_variances: [-1.0]\n', 'noise_variances'),
    ('laws: [nominal]\nrandom_sets: [{name: x, scenario: s4_1_0_no_failure, failures: 2, '
     'seeds: [1, 1]}]\n', 'random_sets[0].seeds'),
])
def test_a_bad_spec_names_the_field(tmp_path, text, field):
    path = tmp_path / 'comparison.yaml'
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_comparison(path)
    assert err.value.field == field and err.value.path == str(path)


def test_quick_report_end_to_end(tmp_path):
    out = tmp_path / 'comparison.md'
    assert compare.main(['--quick', '--jobs', '2', '--out', str(out),
                         '--laws', 'nominal,first']) == 0
    text = out.read_text()
    assert '| s4_1_1_1_abrupt | 2/2 · ' in text and '| s4_4_1_abrupt | 0/2 · ' in text
    assert text.count('.png)') == len(list((tmp_path / 'comparison').glob('*.png'))) == 4
    assert np.isin(['n/a'], text.split()).all()   # 'first' on case 4


def test_seed_free_laws_run_twice_on_a_row_with_nothing_random_and_stand_for_every_seed():
    quiet = Row(group='g', label='quiet', scenario='s4_1_1_1_abrupt',
                overrides={'steps': 150, 'noise.variance': 0.0, 'noise.std': None},
                seeds=(0, 1, 2, 3))
    noisy = Row(group='g', label='noisy', scenario='s4_1_1_1_abrupt',
                overrides={'steps': 150, 'noise.variance': 1e-4, 'noise.std': None},
                seeds=(0, 1, 2, 3))
    comparison = compare.Comparison(laws=('tde',), rows=(quiet, noisy))
    results = compare.run_all(comparison, jobs=1)
    replicated = {(t.row, t.seed) for t, r in results.items() if r.get('replicated')}
    assert replicated == {(0, 2), (0, 3)}           # the noisy row ran every seed
    # what stands for seed 3 is what seed 3 gives when it runs
    assert run_task(quiet, 'tde', 3)['digest'] == results[compare.Task(0, 'tde', 3)]['digest']
    digests = {results[compare.Task(1, 'tde', s)]['digest'] for s in noisy.seeds}
    assert len(digests) == 4


def test_case_1_rows_leave_the_search_to_the_rows_that_document_it():
    row = Row(group='g', label='l', scenario='s4_1_1_1_abrupt', overrides={'steps': 50})
    assert run_task(row, 'search', 0)['admitted'] is False
    assert run_task(row, 'corrective', 0)['admitted'] is True
    # §4.2 runs the search on the NARMA plant (case 2)
    row = Row(group='g', label='l', scenario='s4_2_2_abrupt', overrides={'steps': 120})
    assert run_task(row, 'search', 0)['admitted'] is True
