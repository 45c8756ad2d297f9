"""Laws 'tde' and 'adrc' in the regulator over whole runs (offline, the same objects the nodes
call): what they estimate, where they act, how they fail safe, and on which plants.

Rule: every expected value comes from the plant's own ground truth (the failure output it
adds), a hand calculation or the theory, or an independent run (nominal control); never from
an earlier output of these laws. No assertion depends on the last bits."""
import math
import pathlib

import numpy as np
import pytest
from fda_bringup.scenario import load_scenario, parse_scenario
from fda_bringup.simulate import simulate
from fda_core.codes import (SOURCE_NOMINAL, SOURCE_POST_FAILURE, SOURCE_REGULATOR,
                            STATUS_UNANTICIPATED)
from fda_regulator.regulator import Regulator
from run_metrics import bounded, rms_after_fault

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / 'scenarios'
LAWS = ('tde', 'adrc')
NARMA_FAULT = 'failures: [{T: 100, expression: "0.5*sin(y(k)*y(k-1))"}]\n'


def test_tde_estimate_is_the_failure_output_that_entered_y():
    # The NARMA model is the plant's own nominal part, so rho(k) = y(k) - N(k-1) is the
    # failure output the plant added to y(k) (its ground truth, failure_output[k]).
    s = parse_scenario('steps: 300\nregulator: {law: tde}\n' + NARMA_FAULT)
    out = simulate(s)
    alarm = out['first_alarm_step']
    assert alarm > 100
    np.testing.assert_allclose(out['estimator_output'][alarm:, 0],
                               out['failure_output'][alarm:-1, 0], rtol=0, atol=1e-9)


@pytest.mark.parametrize('law', LAWS)
def test_a_constant_failure_is_cancelled_exactly(law):
    # d(k) = 0.3 from step 50: with the deadbeat target y_d(k+1) and an exact inversion,
    # y(k+1) = y_d(k+1) + d(k) - d_hat(k). TDE: d_hat(k) = d(k-1) = 0.3 from the step after
    # the onset, so the error is zero from the alarm's next step on; the ESO (order 2, all
    # poles at exp(-1)): d_hat - d decays as k e^-k, below 1e-9 after ~30 steps.
    s = parse_scenario(f'steps: 200\nregulator: {{law: {law}}}\n'
                       'failures: [{T: 50, expression: "0.3"}]\n')
    out = simulate(s)
    alarm = out['first_alarm_step']
    err = np.abs(out['y_desired'] - out['y'])[:, 0]
    settled = alarm + 1 if law == 'tde' else alarm + 60
    assert np.max(err[settled:]) < 1e-9, (law, alarm)
    np.testing.assert_allclose(out['estimator_output'][settled:, 0], 0.3, rtol=0, atol=1e-9)


@pytest.mark.parametrize('law', LAWS)
def test_no_nn_estimator_runs_and_the_law_acts_from_the_first_alarm(law):
    s = parse_scenario(f'steps: 200\nregulator: {{law: {law}}}\n' + NARMA_FAULT)
    reg = Regulator(s.regulator_setup)
    out = simulate(s)
    alarm = out['first_alarm_step']
    assert out['estimator_start_step'] == alarm
    assert np.all(out['source'][:alarm] == SOURCE_NOMINAL)
    assert np.all(out['source'][alarm:] == SOURCE_REGULATOR)
    assert np.all(np.isnan(out['estimator_output'][:alarm]))
    # before the alarm the plant is driven exactly as under the nominal law alone
    nominal = simulate(parse_scenario('steps: 200\n' + NARMA_FAULT))
    np.testing.assert_array_equal(out['u'][:alarm], nominal['u'][:alarm])
    assert reg.estimators is None and reg.disturbance is not None


@pytest.mark.parametrize('law', LAWS)
def test_a_non_finite_estimate_hands_the_plant_to_the_nominal_law(law):
    # As after NF's divergence: the nominal controller drives, latched, and the emergency is
    # raised; no NaN reaches the actuator.
    s = parse_scenario(f'steps: 50\nregulator: {{law: {law}}}\n')
    reg = Regulator(s.regulator_setup)
    for k in range(10):
        d = reg.decide(k, [0.01 * k], alarm=k >= 5)
    assert d.source == SOURCE_REGULATOR and not d.estimator_fallback
    reg._predicted = np.array([math.nan])   # the nominal model's prediction of y(10) overflowed
    for k in range(10, 15):
        d = reg.decide(k, [0.01 * k], alarm=True)
        assert d.source == SOURCE_NOMINAL and d.estimator_fallback, k
        assert np.all(np.isfinite(d.u))
    assert 'not finite at step 10' in d.fallback_reason
    assert d.emergency and reg.fallback_step == 10


@pytest.mark.parametrize('law', LAWS)
def test_a_sensor_fault_holds_the_command_and_the_estimate(law):
    s = parse_scenario(f'steps: 400\nregulator: {{law: {law}}}\n' + NARMA_FAULT +
                       'sensor_faults: [{step: 200, duration: 5, kind: nan}]\n')
    out = simulate(s)
    assert np.all(out['held'][200:205]) and not out['held'][199] and not out['held'][205]
    # the held command is the last one sent
    np.testing.assert_array_equal(out['u'][200:205], np.repeat(out['u'][199:200], 5, axis=0))
    y = out['y'][:, 0]
    assert np.all(np.isnan(y[200:205])) and np.all(np.abs(np.delete(y, range(200, 205))) < 10)
    # and the law tracks again: the last 100 steps as well as the 100 before the fault
    err = np.abs(out['y_desired'][:, 0] - y)
    assert np.max(err[-100:]) < 2.0 * np.max(err[100:200]) + 1e-6


# A short run over each plant family (case 1: NARMA, three tanks, the DC motor; case 3; case 4
# and the MIMO plant of 4.4.3) with an abrupt failure: bounded under both laws, the regulator
# driving from the alarm on, and below nominal control's RMS error after the fault. Cases 3/4
# stop before their second failures (f2 of 4.4.1 at 201, f11 of 4.4.3 at 123): see
# test_the_delayed_estimate_loses_case_4_once_the_failure_outgrows_it.
PLANTS = [('s4_1_2_1_consecutive_abrupt', 400), ('s4_1_3_three_tank', 600),
          ('s5_2_constant_1200rpm', 1500), ('s4_3_2_abrupt', 150), ('s4_4_1_abrupt', 150),
          ('s4_4_3_mimo', 120)]


@pytest.mark.parametrize('name, steps', PLANTS, ids=[p[0] for p in PLANTS])
@pytest.mark.parametrize('law', LAWS)
def test_each_plant_stays_bounded_after_an_abrupt_failure(name, steps, law):
    path = SCENARIOS / f'{name}.yaml'
    s = load_scenario(path, overrides={'regulator.law': law, 'steps': steps})
    out = simulate(s)
    assert bounded(out, s), law
    alarm = out['first_alarm_step']
    assert 0 <= alarm and np.all(out['source'][alarm:] == SOURCE_REGULATOR)
    nominal_s = load_scenario(path, overrides={'regulator.law': 'nominal', 'steps': steps})
    nominal = simulate(nominal_s)
    if bounded(nominal, nominal_s):
        assert rms_after_fault(out, s) < rms_after_fault(nominal, nominal_s)


def test_the_delayed_estimate_loses_case_4_once_the_failure_outgrows_it():
    # Known limitation (docs/scenarios.md): d_hat(k) = d(k-1) leaves d(k) - d(k-1) in the
    # loop. 4.4.1's f1 = c(k) y(k) cos(u(k)), c(k) = 0.1 (k - 25)/20, adds c (e(k) - e(k-1))
    # to e(k+1) = lambda e(k) + ...: z^2 - (lambda + c) z + c has |z|^2 = c, unstable once c
    # passes 1 (step 225); f2 = 0.6 y(k) y(k-1) from 201 (|y| near 1) comes on top. Bounded
    # up to f2's onset, unbounded by the end of the run.
    s = load_scenario(SCENARIOS / 's4_4_1_abrupt.yaml', overrides={'regulator.law': 'tde'})
    out = simulate(s)
    outside = np.flatnonzero(np.abs(out['y'][:, 0]) >= s.plant.output_limit)
    assert outside.size and outside[0] > 201


@pytest.mark.parametrize('law', LAWS)
def test_chapter_6_the_law_acts_only_while_the_diagnosis_says_unanticipated(law):
    s = load_scenario(SCENARIOS / 's6_2_1_2_anticipated_then_unanticipated.yaml',
                      overrides={'regulator.law': law})
    out = simulate(s)
    assert bounded(out, s)
    source, status = out['source'], out['status'][:-1]
    unanticipated = status == STATUS_UNANTICIPATED
    assert np.any(source == SOURCE_POST_FAILURE)   # post failure 3 recognized
    assert np.all(source[unanticipated] == SOURCE_REGULATOR)
    assert np.all(source[~unanticipated] != SOURCE_REGULATOR)
    # the regulator engaged again after the post-failure episode (the failure at 367)
    engaged = np.flatnonzero(np.diff((source == SOURCE_REGULATOR).astype(int)) == 1)
    assert engaged.size >= 2 and engaged[-1] > 367
