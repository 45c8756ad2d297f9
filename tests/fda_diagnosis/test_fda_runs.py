"""Section 6.2.1 over whole runs with the offline core (the same objects the nodes call)."""
import pathlib

import numpy as np
import pytest
from fda_bringup.simulate import compute_saving, simulate
from fda_diagnosis.diagnosis import (ANTICIPATED, FALSE_ALARM, NOMINAL, UNANTICIPATED,
                                     status_changes)
from fda_plant.scenario import load_scenario

ROOT = pathlib.Path(__file__).resolve().parents[2]


def run(name, **overrides):
    s = load_scenario(ROOT / 'scenarios' / f'{name}.yaml', overrides=overrides)
    return s, simulate(s)


def timeline(out):
    return status_changes(out['status'], out['matched'])


def test_6_2_1_1_unanticipated_then_post_failure_1_then_unanticipated_after_430():
    s, out = run('s6_2_1_1_anticipated_then_combined')
    changes = timeline(out)
    alarm = out['first_alarm_step']
    assert changes[0] == (0, NOMINAL, '')
    assert changes[1] == (alarm, UNANTICIPATED, '')      # before any signature can match
    k, status, model = changes[2]
    assert status == ANTICIPATED and model == 'post_failure_1' and k - alarm <= 20
    k, status, model = changes[3]
    assert status == UNANTICIPATED and 430 < k <= 440     # f1 + f2 matches no bank model
    assert len(changes) == 4
    assert np.all(np.abs(out['y']) < s.output_limit)
    # the pre-stored action (6.4) drives the plant while anticipated, the regulator otherwise
    assert np.all(out['source'][changes[2][0]:changes[3][0]] == 1)
    assert np.all(out['source'][changes[3][0]:] == 2)


def test_6_2_1_1_bank_saves_compute_and_regulator_steps():
    s = load_scenario(ROOT / 'scenarios' / 's6_2_1_1_anticipated_then_combined.yaml')
    saving = compute_saving(s, repeats=1)
    assert saving['baseline_bounded']
    # text: about 43 % of the cost saved; steps are exact, times are machine-dependent
    assert 0.3 < saving['step_saving_vs_unanticipated'] < 0.6
    assert saving['unanticipated_steps'] < saving['unanticipated_steps_baseline']
    assert saving['compute_saving_vs_unanticipated'] is not None  # a time: reported, not judged


def test_6_2_1_2_post_failure_3_within_15_steps_then_unanticipated():
    s, out = run('s6_2_1_2_anticipated_then_unanticipated')
    changes = timeline(out)
    recognized = [k for k, st, m in changes if st == ANTICIPATED and m == 'post_failure_3']
    assert recognized and recognized[0] - 70 <= 15
    assert changes[-1][1] == UNANTICIPATED and changes[-1][0] > 367
    assert np.all(np.abs(out['y']) < s.output_limit)


def test_6_2_1_3_larger_threshold_bounces_between_post_failure_2_and_unanticipated():
    # text: "bouncing around between post failure 2 and the unanticipated situation, three
    # times after time step 550"
    s, out = run('s6_2_1_3_threshold_1e-4')
    late = [(k, st, m) for k, st, m in timeline(out) if k > 550]
    to_pf2 = [c for c in late if c[1] == ANTICIPATED and c[2] == 'post_failure_2']
    assert len(to_pf2) >= 2
    assert {c[1] for c in late} <= {ANTICIPATED, UNANTICIPATED}
    assert np.all(np.abs(out['y']) < s.output_limit)


@pytest.mark.parametrize('name', ['s6_2_1_1_anticipated_then_combined'])
def test_no_false_alarm_status_without_noise(name):
    _, out = run(name)
    assert not np.any(out['status'] == FALSE_ALARM)


@pytest.mark.parametrize('name, onset, model, second', [
    ('s6_2_2_1_nn_anticipated_then_unanticipated', 70, 'post_failure_3', 314),
    ('s6_2_2_3_nn_anticipated_then_unanticipated', 68, 'post_failure_1', 523),
])
def test_6_2_2_nn_bank_recognizes_the_anticipated_then_the_unanticipated(name, onset, model,
                                                                         second):
    s, out = run(name)
    changes = timeline(out)
    recognized = [k for k, st, m in changes if st == ANTICIPATED and m == model]
    assert recognized and recognized[0] - onset <= 15     # text: "within 10 time steps"
    after = [c for c in changes if c[0] > second]
    assert after and after[0][1] == UNANTICIPATED and after[0][0] - second <= 15
    assert np.all(np.abs(out['y']) < s.output_limit)


def test_6_2_2_2_slow_incipient_failure_is_recognized_near_step_300():
    # text: "can not be sure of the actual failure situation until the time step almost
    # reaches 300 ... some diagnostic oscillation before time step 290"
    s, out = run('s6_2_2_2_nn_slow_incipient_then_abrupt')
    settled = [k for k, st, m in timeline(out) if st == ANTICIPATED and m == 'post_failure_2']
    last_before_601 = [k for k in settled if k < 601][-1]
    assert 250 <= last_before_601 <= 320
    assert np.all(out['status'][last_before_601:601] == ANTICIPATED)
    assert np.all(np.abs(out['y']) < s.output_limit)


def test_6_3_every_noise_burst_ends_in_a_false_alarm_then_nominal():
    s, out = run('s6_3_false_alarm_noise_bursts')
    changes = timeline(out)
    for start, end, _ in s.noise_bursts:
        burst = [c for c in changes if start <= c[0] <= end + 40]
        kinds = [c[1] for c in burst]
        assert kinds[:1] == [UNANTICIPATED] and kinds[-2:] == [FALSE_ALARM, NOMINAL], burst
    assert out['status'][-1] == NOMINAL
    assert np.all(out['source'][-50:] == 0)     # no post-failure action left engaged
