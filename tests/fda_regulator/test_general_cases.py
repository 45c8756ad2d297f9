"""Cases 2-4 (sections 4.2-4.4) over whole runs, with the offline core the nodes call."""
import math
import pathlib

import numpy as np
import pytest
from fda_bringup.simulate import simulate
from fda_plant.scenario import load_scenario

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / 'scenarios'


def run(name, **overrides):
    s = load_scenario(SCENARIOS / f'{name}.yaml', overrides=overrides)
    return s, simulate(s)


def rms_after_fault(out, scenario):
    first = min(f.onset for f in scenario.failures)
    err = (out['y_desired'] - out['y'])[first + 1:]
    return math.sqrt(float(np.mean(np.sum(err ** 2, axis=1))))


def bounded(out, scenario):
    return bool(np.all(np.abs(out['y']) < scenario.output_limit))


def test_4_2_1_twenty_samples_track_better_than_ten_both_bounded():
    # Text: "a much better performance can be obtained if we increase ... j from 10 to 20".
    # Seeds 0-4 of both windows measured; with 10 samples some runs of the text lose control.
    for seed in range(5):
        s10, o10 = run('s4_2_1_window10_abrupt', seed=seed)
        s20, o20 = run('s4_2_1_window20_abrupt', seed=seed)
        assert bounded(o10, s10) and bounded(o20, s20), seed
        assert rms_after_fault(o20, s20) < rms_after_fault(o10, s10), seed


def test_4_2_1_nominal_alone_goes_unbounded_and_the_search_starts_when_the_window_is_full():
    s, nominal = run('s4_2_1_window20_abrupt', **{'regulator.law': 'nominal'})
    assert not bounded(nominal, s)
    s, out = run('s4_2_1_window10_abrupt')
    alarm = out['first_alarm_step']
    assert alarm == 21                       # "almost being detected immediately"
    searched = np.flatnonzero(out['searched'])
    # the first training sample is fy(alarm) itself; 10 are in at alarm + 9 (text: "after
    # the time step 32")
    assert searched[0] == alarm + 9
    assert np.all(out['source'][searched] == 2)
    assert np.all(out['source'][:alarm] == 0)


def test_4_2_3_noisy_runs_stay_bounded_over_five_seeds():
    for name in ('s4_2_3_noise_example1_abrupt', 's4_2_3_noise_example2_incipient'):
        for seed in range(5):
            s, out = run(name, seed=seed)
            assert bounded(out, s), (name, seed)


@pytest.mark.parametrize('name', ['s4_2_2_abrupt', 's4_2_2_incipient',
                                  's4_2_1_window20_incipient'])
def test_4_2_search_beats_nominal_control_five_fold(name):
    s, nominal = run(name, **{'regulator.law': 'nominal'})
    s, out = run(name)
    assert bounded(out, s)
    base = rms_after_fault(nominal, s) if bounded(nominal, s) else math.inf
    assert rms_after_fault(out, s) * 5 < base, (rms_after_fault(out, s), base)


def test_search_reports_iterations_and_the_inequality():
    s, out = run('s4_2_2_abrupt')
    searched = out['searched']
    iterations = out['search_iterations'][searched]
    assert iterations.max() <= s.search.max_iterations
    # once tracking again the inequality (3.8)/(3.9) holds on almost every step
    late = searched & (np.arange(len(searched)) > 150)
    assert np.mean(out['inequality_held'][late]) > 0.95


def test_a_general_run_is_reproducible_bit_for_bit():
    _, a = run('s4_2_2_abrupt', steps=200)
    _, b = run('s4_2_2_abrupt', steps=200)
    np.testing.assert_array_equal(a['y'], b['y'])
    np.testing.assert_array_equal(a['u'], b['u'])
    np.testing.assert_array_equal(a['estimator_output'], b['estimator_output'])
