"""Section 6.2.1 over whole runs with the offline core (the same objects the nodes call).

Rule: every expected step comes from the text (or from how (6.1) is evaluated: every
omega_f = 5 steps, so a status can change only on that grid); each comment says which. A step
the text only shows in a figure ("after the time step 530") is granted one evaluation period,
5 steps, either way; a bound the text states ("within 10 time steps") is taken as written."""
import functools
import pathlib

import numpy as np
import pytest
from fda_bringup.scenario import load_scenario
from fda_bringup.simulate import compute_saving, simulate
from fda_core.codes import (STATUS_ANTICIPATED, STATUS_FALSE_ALARM, STATUS_NOMINAL,
                            STATUS_UNANTICIPATED)
from fda_diagnosis.diagnosis import status_changes

ROOT = pathlib.Path(__file__).resolve().parents[2]


def run(name, **overrides):
    s = load_scenario(ROOT / 'scenarios' / f'{name}.yaml', overrides=overrides)
    return s, simulate(s)


@functools.lru_cache(maxsize=None)
def cached_run(name):
    """The scenario's own run, shared by the tests below (its outputs are only read)."""
    return run(name)


def timeline(out):
    return status_changes(out['status'], out['matched'])


def test_6_2_1_1_unanticipated_then_post_failure_1_then_unanticipated_after_430():
    s, out = run('s6_2_1_1_anticipated_then_combined')
    changes = timeline(out)
    alarm = out['first_alarm_step']
    assert changes[0] == (0, STATUS_NOMINAL, '')
    assert changes[1] == (alarm, STATUS_UNANTICIPATED, '')      # before any signature can match
    # text: "Approximately 10 to 15 time steps later [after the alarm], the fault diagnosis
    # process recognizes that the failure situation matches with the anticipated failure 1"
    k, status, model = changes[2]
    assert status == STATUS_ANTICIPATED and model == 'post_failure_1' and k - alarm <= 15
    # text: at 430 "the second failure occurs ... the system status is diagnosed and changes
    # to the unanticipated condition" (f1 + f2 matches no bank model): (6.1) is evaluated every
    # 5 steps, so the first evaluation whose window holds y(431) comes by 435
    k, status, model = changes[3]
    assert status == STATUS_UNANTICIPATED and 430 < k <= 435
    assert len(changes) == 4
    assert np.all(np.abs(out['y']) < s.plant.output_limit)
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
    # The compute saving is a time: judged by the reproduction report (6.2.1.1-saving), never
    # by a test; here its bookkeeping: 1 - with / without over the steps from the alarm on
    cost, base = saving['regulator_compute_s_offline'], saving['regulator_compute_s_baseline']
    assert cost > 0 and base > 0 and saving['compute_repeats'] == 1
    # the summary rounds the times to 1 µs and the saving to 4 digits: equal within that
    assert saving['compute_saving_vs_unanticipated'] == pytest.approx(1.0 - cost / base,
                                                                      abs=2e-4)
    assert -1.0 < saving['online_compute_saving_vs_unanticipated'] < 1.0


def test_6_2_1_3_larger_threshold_bounces_between_post_failure_2_and_unanticipated():
    # text: "bouncing around between post failure 2 and the unanticipated situation, three
    # times after time step 550"
    s, out = run('s6_2_1_3_threshold_1e-4')
    late = [(k, st, m) for k, st, m in timeline(out) if k > 550]
    to_pf2 = [c for c in late if c[1] == STATUS_ANTICIPATED and c[2] == 'post_failure_2']
    assert len(to_pf2) == 3                                      # "three times"
    assert {c[1] for c in late} <= {STATUS_ANTICIPATED, STATUS_UNANTICIPATED}
    assert np.all(np.abs(out['y']) < s.plant.output_limit)


@pytest.mark.parametrize('name', ['s6_2_1_1_anticipated_then_combined'])
def test_no_false_alarm_status_without_noise(name):
    _, out = run(name)
    assert not np.any(out['status'] == STATUS_FALSE_ALARM)


# Scenarios where an anticipated failure is followed by an unanticipated one, with the text's
# statements: (scenario, bank model it must be recognized as, the last step the text allows
# for that recognition, the last step it allows for the unanticipated status after the second
# failure). The first failure's and the second's onsets are the scenario's (the text's T).
# - 6.2.1.2: failure 3 at 70 "recognized as the post failure 3 and properly accommodated
#   within 10 time steps" (by 80); after the second failure (367) "the control strategy is
#   switched to the unanticipated situation" (no step given: the first evaluation, by 372).
# - 6.2.2.1: failure 3 at 70 "quickly recognized"; the signatures of the failure and of post
#   failure 3 "are almost indistinguishable from time step 80 to 320" (Fig. 6.14: recognized
#   by 80, unanticipated once they part after 320; figure readings, +5 each).
# - 6.2.2.3: failure 1 at 68 "identified as post failure 1 within 10 time steps" (by 78);
#   "signature discrepancies ... after the time step 530 which corresponds to an
#   unanticipated failure situation" (a figure reading, +5: by 535).
RECOGNITION = [
    pytest.param('s6_2_1_2_anticipated_then_unanticipated', 'post_failure_3', 80, 372,
                 id='6.2.1.2'),
    pytest.param('s6_2_2_1_nn_anticipated_then_unanticipated', 'post_failure_3', 85, 325,
                 id='6.2.2.1'),
    pytest.param('s6_2_2_3_nn_anticipated_then_unanticipated', 'post_failure_1', 78, 535,
                 id='6.2.2.3'),
]
# Known deviation: the text counts its "within 10 time steps" from the failure; here the
# diagnosis needs two evaluation periods after the alarm, which itself comes 1-4 steps after
# the onset. Judged as written (xfail, strict: it flips when it is reproduced).
LATE_BY_THE_ONSET = pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    'known deviation (issue 15 point 4, "within 10 time steps"): recognized 10 steps after '
    'the alarm, more than 10 after the failure'))


def _recognized(name, model):
    s, out = cached_run(name)
    changes = timeline(out)
    recognized = [k for k, st, m in changes if st == STATUS_ANTICIPATED and m == model]
    assert recognized, changes
    assert np.all(np.abs(out['y']) < s.plant.output_limit)
    return s, out, changes, recognized[0]


@pytest.mark.parametrize('name, model, by, unanticipated_by', RECOGNITION)
def test_6_2_anticipated_failure_recognized_within_10_steps_of_the_alarm(
        name, model, by, unanticipated_by):
    # the lenient reading of the text's "within 10 time steps": counted from the alarm, when
    # the diagnosis process starts (Fig. 6.2)
    s, out, _, recognized = _recognized(name, model)
    assert s.failures[0].onset < out['first_alarm_step'] < recognized
    assert recognized - out['first_alarm_step'] <= 10


@pytest.mark.parametrize('name, model, by, unanticipated_by', [
    pytest.param(*p.values, marks=LATE_BY_THE_ONSET, id=p.id)
    if p.id in ('6.2.1.2', '6.2.2.3') else p for p in RECOGNITION])
def test_6_2_anticipated_failure_recognized_when_the_text_says(
        name, model, by, unanticipated_by):
    _, _, _, recognized = _recognized(name, model)
    assert recognized <= by, recognized


@pytest.mark.parametrize('name, model, by, unanticipated_by', RECOGNITION)
def test_6_2_unanticipated_after_the_second_failure_when_the_text_says(
        name, model, by, unanticipated_by):
    s, _, changes, recognized = _recognized(name, model)
    second = max(f.onset for f in s.failures)
    # anticipated from the recognition until the second failure, then unanticipated
    after = [c for c in changes if c[0] > recognized]
    assert after and after[0][1] == STATUS_UNANTICIPATED, changes
    assert second < after[0][0] <= unanticipated_by, (second, after[0])


def test_6_2_2_2_slow_incipient_failure_is_recognized_near_step_300():
    # text: "can not be sure of the actual failure situation until the time step almost
    # reaches 300 ... some diagnostic oscillation before time step 290"
    s, out = run('s6_2_2_2_nn_slow_incipient_then_abrupt')
    settled = [k for k, st, m in timeline(out)
               if st == STATUS_ANTICIPATED and m == 'post_failure_2']
    last_before_601 = [k for k in settled if k < 601][-1]
    # settled between the end of the oscillation (290) and "almost 300", +-5 (figure readings)
    assert 285 <= last_before_601 <= 305
    assert np.all(out['status'][last_before_601:601] == STATUS_ANTICIPATED)
    assert np.all(np.abs(out['y']) < s.plant.output_limit)


def test_6_3_every_noise_burst_ends_in_a_false_alarm_then_nominal():
    s, out = run('s6_3_false_alarm_noise_bursts')
    changes = timeline(out)
    for start, end, _ in s.noise.bursts:
        burst = [c for c in changes if start <= c[0] <= end + 40]
        kinds = [c[1] for c in burst]
        assert kinds[:1] == [STATUS_UNANTICIPATED], burst
        assert kinds[-2:] == [STATUS_FALSE_ALARM, STATUS_NOMINAL], burst
    assert out['status'][-1] == STATUS_NOMINAL
    assert np.all(out['source'][-50:] == 0)     # no post-failure action left engaged
