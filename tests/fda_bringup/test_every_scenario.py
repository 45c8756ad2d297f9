"""Every scenario of the text runs briefly through the node graph in this process
(``fda_bringup.run.main``, the entry point of scripts/run.sh), every law over the set of
files, and writes the summary its experiment is read from. The script itself, started as a
user types it, is tests/e2e/test_run_script.py."""
import json
import pathlib

import pytest

pytest.importorskip('rclpy')
from fda_bringup.run import main as run_main  # noqa: E402
from fda_bringup.scenario import load_scenario  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]


def run(*args) -> None:
    assert run_main(list(args)) == 0, args


SECTION_4_1 = sorted(p.stem for p in (ROOT / 'scenarios').glob('s4_1_*.yaml'))


@pytest.mark.parametrize('index, name', list(enumerate(SECTION_4_1)))
def test_each_section_4_1_scenario_runs_briefly(tmp_path, index, name):
    law = ('nominal', 'first', 'corrective')[index % 3]  # every law over the set of files
    out = tmp_path / 'run'
    run('--scenario', name, '--law', law, '--steps', '150', '--seed', '1', '--out', str(out),
        '--no-plots')
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['law'] == law and summary['seed'] == 1 and summary['steps'] == 150
    for key in ('estimator_start_step', 'estimator_converged_step', 'estimator_rms_error',
                'regulator_us_p50', 'regulator_us_p99'):
        assert key in summary
    if law != 'nominal' and summary['first_alarm_step'] is not None:
        assert summary['estimator_start_step'] == summary['first_alarm_step']


GENERAL = sorted(p.stem for p in (ROOT / 'scenarios').glob('s4_[234]_*.yaml'))


@pytest.mark.parametrize('index, name', list(enumerate(GENERAL)))
def test_each_case_2_to_4_scenario_runs_briefly(tmp_path, index, name):
    law = ('search', 'nominal')[index % 2]
    out = tmp_path / 'run'
    run('--scenario', name, '--law', law, '--steps', '120', '--out', str(out), '--no-plots')
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['law'] == law and summary['steps'] == 120
    s = load_scenario(out / 'scenario.yaml')
    # the alarm: where it is forced (4.4.4), there; without noise after the first failure's
    # onset T (a tracking detector sees a failure first in y(T + 1)); with noise (4.2.3) the
    # noise itself may raise it earlier (test_general_cases.py,
    # test_4_2_3_threshold_sits_above_the_fault_free_loop); within the run in any case
    alarm = summary['first_alarm_step']
    if s.detector.forced_alarm_step >= 0:
        assert alarm == s.detector.forced_alarm_step
    elif s.noise.std == 0:
        assert min(f.onset for f in s.failures) < alarm <= 120
    else:
        assert 0 < alarm <= 120
    if law == 'search':
        # the search runs, and never past its cap (regulator.search.max_iterations)
        assert summary['search_steps'] > 0
        assert 0 <= summary['search_iterations_max'] <= s.regulator.search.max_iterations
        assert summary['bounded'] is True


CHAPTER_6 = sorted(p.stem for p in (ROOT / 'scenarios').glob('s6_*.yaml'))


@pytest.mark.parametrize('name', CHAPTER_6)
def test_each_chapter_6_scenario_runs_briefly(tmp_path, name):
    out = tmp_path / 'run'
    run('--scenario', name, '--steps', '150', '--out', str(out), '--no-plots')
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['steps'] == 150 and summary['bounded'] is True
    assert summary['status_timeline'][0] == [0, 'NOMINAL', '']
    assert abs(sum(summary['status_fractions'].values()) - 1.0) < 1e-3


CHAPTER_5 = sorted(p.stem for p in (ROOT / 'scenarios').glob('s5_*.yaml'))


@pytest.mark.parametrize('name', CHAPTER_5)
def test_each_chapter_5_scenario_runs_briefly_lockstep(tmp_path, name):
    out = tmp_path / 'run'
    run('--scenario', name, '--law', 'corrective', '--steps', '150', '--mode', 'lockstep',
        '--out', str(out), '--no-plots')
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['steps'] == 150 and summary['bounded'] is True
    assert summary['stopped_steps'] == 0 and summary['first_alarm_step'] is None
