"""Cases 2-4 (sections 4.2-4.4) over whole runs, with the offline core the nodes call.

Rule: every expected value comes from the text, a hand calculation or an independent
reference (never from an earlier output of the code); each comment says which."""
import functools
import json
import math
import pathlib

import numpy as np
import pytest
from fda_bringup.scenario import load_scenario
from fda_bringup.simulate import simulate
from fda_core.errors import ScenarioError
from fda_core.nn_models import MODELS_DIR
from fda_core.nominal import NnNominalController
from fda_regulator.regulator import Regulator
from run_metrics import bounded, rms_after_fault

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / 'scenarios'


def run(name, **overrides):
    s = load_scenario(SCENARIOS / f'{name}.yaml', overrides=overrides)
    return s, simulate(s)


@functools.lru_cache(maxsize=None)
def cached_run(name, seed=None, law=None):
    """The same run for several tests of this file (the outputs are only read)."""
    overrides = {} if seed is None else {'seed': seed}
    if law is not None:
        overrides['regulator.law'] = law
    return run(name, **overrides)


def _window_rms(j):
    """RMS error after the first fault of the j-sample window runs, seeds 0-9 (bounded each)."""
    rms = []
    for seed in range(10):
        s, out = cached_run(f's4_2_1_window{j}_abrupt', seed)
        assert bounded(out, s), (j, seed)
        rms.append(rms_after_fault(out, s))
    return np.array(rms)


def test_4_2_1_twenty_samples_track_better_than_ten_both_bounded():
    # Text (4.2.1): "a much better performance can be obtained if we increase ... j from 10
    # to 20". The direction of that claim: lower RMS error after the first fault on the
    # scenario's seed (the text shows one run) and on average over seeds 0-9, both bounded
    # on every seed (issue 15: accommodated runs stay bounded). "Much" is judged below.
    ten, twenty = _window_rms(10), _window_rms(20)
    assert twenty[0] < ten[0]
    assert twenty.mean() < ten.mean()


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    'known deviation (issue 15 point 4, docs/reproduction.md 4.2.1-window20): 20 samples '
    'track only a few per cent better than 10 on average, not "much better"'))
def test_4_2_1_twenty_samples_track_much_better_than_ten():
    # "Much better" (text 4.2.1; "significantly improved", Fig. 4.43 against Fig. 4.40),
    # read as: the mean RMS error after the first fault over seeds 0-9 at least 20 % lower
    ten, twenty = _window_rms(10), _window_rms(20)
    assert twenty.mean() <= 0.8 * ten.mean(), (twenty.mean(), ten.mean())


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
    assert iterations.max() <= s.regulator.search.max_iterations
    # once tracking again the inequality (3.8)/(3.9) holds on almost every step
    late = searched & (np.arange(len(searched)) > 150)
    assert np.mean(out['inequality_held'][late]) > 0.95


def test_a_general_run_is_reproducible_bit_for_bit():
    _, a = run('s4_2_2_abrupt', steps=200)
    _, b = run('s4_2_2_abrupt', steps=200)
    np.testing.assert_array_equal(a['y'], b['y'])
    np.testing.assert_array_equal(a['u'], b['u'])
    np.testing.assert_array_equal(a['estimator_output'], b['estimator_output'])


@pytest.mark.parametrize('name', ['s4_3_1_abrupt_incipient', 's4_3_2_abrupt', 's4_4_1_abrupt'])
def test_cases_3_and_4_bounded_under_the_regulator_while_nominal_control_is_not(name):
    s, nominal = run(name, **{'regulator.law': 'nominal'})
    assert not bounded(nominal, s)
    for seed in range(3):
        s, out = run(name, seed=seed)
        assert bounded(out, s), seed
        assert rms_after_fault(out, s) < 0.4, seed


def test_4_4_2_regulator_beats_nominal_control_five_fold():
    # Nominal control stays bounded here but barely follows (|y| < 0.6 for |y_d| up to 1).
    # The issue: where nominal control stays bounded, 5x lower RMS error after the first fault
    # (measured over seeds 0-29: 5.2-5.7x on seeds 0-9, 27 of 30 above 5x, the lowest 4.4x)
    for seed in range(5):
        s, nominal = cached_run('s4_4_2_abrupt', seed, 'nominal')
        assert bounded(nominal, s)
        s, out = cached_run('s4_4_2_abrupt', seed)
        assert bounded(out, s)
        assert rms_after_fault(out, s) * 5 < rms_after_fault(nominal, s), seed


def _steps_to_recover(err, onset, end, tolerance):
    """Steps after ``onset`` until |e| is below ``tolerance`` at every step up to ``end``
    (exclusive): the first k > onset with max |e(k..end-1)| < tolerance, minus onset; None if
    it never is."""
    inside = err[onset + 1:end] < tolerance
    # still_inside[i]: every step from onset + 1 + i to end - 1 is inside
    still_inside = np.logical_and.accumulate(inside[::-1])[::-1]
    return int(np.argmax(still_inside)) + 1 if still_inside.any() else None


# Text (4.4.2): "within 25 time steps, the failure condition has been properly controlled such
# that the system output is driven back to the desired trajectory until the second failure
# happens at time step 171. It takes almost the same time" after the second failure.
# Tolerances, stated: "driven back to the desired trajectory" is |y_d - y| < 0.1, a tenth of
# the reference's peak (about 1: 0.2 sin(k pi / 100) through the 4.1.1 reference model, DC
# gain 1 / (1 - 0.6 - 0.2) = 5), held from then until the next failure (or the end); "within
# 25 time steps" is <= 25; "almost the same time" is within 20 % of it, <= 30. The text shows
# one run: the scenario's seed.
@pytest.mark.parametrize('failure, within', [
    (0, 25),
    pytest.param(1, 30, marks=pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
        'known deviation (docs/scenarios.md 4.4.2, docs/reproduction.md 4.4.2-search): after '
        'the second failure the 20-sample window still holds the old dynamics until step 191 '
        'and the recovery takes longer than after the first'))),
])
def test_4_4_2_recovers_within_the_texts_25_steps_after_each_failure(failure, within):
    s, out = cached_run('s4_4_2_abrupt')
    err = np.max(np.abs(out['y_desired'] - out['y']), axis=1)
    onsets = sorted(f.onset for f in s.failures)
    assert onsets == [25, 171]                                  # T1, T2 of the text
    end = (onsets + [len(err)])[failure + 1]
    steps = _steps_to_recover(err, onsets[failure], end, 0.1)
    assert steps is not None and steps <= within, (onsets[failure], steps)


def test_steps_to_recover_by_hand():
    err = np.array([0.0, 0.5, 0.05, 0.3, 0.05, 0.05, 0.2])
    assert _steps_to_recover(err, 0, 6, 0.1) == 4       # inside from step 4 to 5
    assert _steps_to_recover(err, 0, 7, 0.1) is None     # out again at the last step
    assert _steps_to_recover(err, 3, 6, 0.1) == 1


def _plant_4_4_2(k, y, y1, u):
    """y(k+1) of (4.13) under the failures of section 4.4.2, written here from the text (an
    independent re-implementation, not the core's expression engine): beta1 = U(k - 25),
    beta2 = U(k - 171); the text's beta1 {... + beta2 0.6 y y1 ...} is the same sum."""
    nominal = 0.3 * y + 0.6 * y1 + u * u - 5.0 * u
    f1 = -(0.3 * y + 0.6 * y1 + 2.0 * u * u + 5.0 * u) + 0.05 * k / 20.0 * y * y + 4.0 * u
    f2 = 0.6 * y * y1
    return nominal + (k >= 25) * f1 + (k >= 171) * f2


def _oracle_4_4_2(scenario, y_desired, u_before, start):
    """y(0..N) of an oracle that knows the failed plant exactly and from step ``start`` on puts
    y(k+1) on Desire(k) of (3.10); before, it applies ``u_before`` (the nominal run's commands:
    what the regulator applies during its warm-up). From step 25 on the plant is
    y(k+1) = -u^2 - 6u + g(k), g = 0.05 (k/20) y(k)^2 + U(k - 171) 0.6 y(k) y(k-1), monotone
    in u on [-1.5, 1.5] (derivative -2u - 6 < 0), so Desire(k) is solved exactly:
    u = -3 + sqrt(9 - (Desire - g)). Returns y and whether every u stayed in the limits."""
    a, dt = scenario.regulator.nominal.a, scenario.plant.dt
    low, high = scenario.plant.u_limits
    assert start >= 25
    y, reachable = [0.0], True                      # y(0) = y(-1) = 0 (y_initial: [])
    for k in range(scenario.run.steps):
        y_k, y_1 = y[k], (y[k - 1] if k else 0.0)
        u = float(u_before[k])
        if k >= start:
            y_bar = (y_desired[k + 1] - y_desired[k] + y_k) / dt + a * y_desired[k + 1]
            desire = y_bar / (a + 1.0 / dt)                           # (3.10)
            g = _plant_4_4_2(k, y_k, y_1, 0.0)
            u = -3.0 + math.sqrt(9.0 - (desire - g))
            reachable &= low <= u <= high
        y.append(_plant_4_4_2(k, y_k, y_1, u))
    return np.array(y), reachable


def test_4_4_2_oracle_bound_of_the_first_searched_step():
    # Why s4_4_2 searches after 7 samples, not 10 (docs/scenarios.md): the sliding surface
    # lets the error shrink only 9 % per step, so the first searched step bounds the run. The
    # reference: an oracle, re-implemented here from the text, exact from that step on.
    s, nominal = cached_run('s4_4_2_abrupt', law='nominal')
    yd, y_nominal = nominal['y_desired'][:, 0], nominal['y'][:, 0]
    u_nominal = nominal['u'][:, 0]
    # the re-implementation is the plant the core simulates: it replays the nominal run
    replay, _ = _oracle_4_4_2(s, yd, u_nominal, start=s.run.steps)
    np.testing.assert_allclose(replay, y_nominal, rtol=1e-12, atol=1e-12)
    # the regulator's first searched step: the alarm (the failure at 25 shows in y(26)) plus
    # the warm-up samples, the first of which is fy(alarm) itself (as in 4.2.1)
    _, out = cached_run('s4_4_2_abrupt')
    assert out['first_alarm_step'] == 26
    first_searched = int(np.flatnonzero(out['searched'])[0])
    assert first_searched == 26 + s.regulator.estimator.warmup - 1 == 32
    first = min(f.onset for f in s.failures)
    base = rms_after_fault(nominal, s)
    ratio = {}
    for start in (32, 35):                       # warmup 7 (shipped) and 10 (section 4.2)
        y, reachable = _oracle_4_4_2(s, yd, u_nominal, start)
        assert reachable, start                  # so the oracle is exact at every step
        # hand calculation: y(k+1) = Desire(k) gives e(k+1) = e(k) / (1 + a dt), so
        # e(k) = e(start) (1 + a dt)^-(k - start) from start on; before start the nominal run's
        e = yd - y
        decay = (1.0 + s.regulator.nominal.a * s.plant.dt) ** -np.arange(len(e) - start)
        np.testing.assert_allclose(e[:start + 1], (yd - y_nominal)[:start + 1], atol=1e-12)
        np.testing.assert_allclose(e[start:], e[start] * decay, rtol=1e-9, atol=1e-12)
        ratio[start] = base / math.sqrt(float(np.mean(e[first + 1:] ** 2)))
    # both starts leave room for the 5x; the earlier one more (docs: 6.35x against
    # 5.67x, i.e. 21 % against 12 % of slack)
    assert ratio[32] > ratio[35] > 5.0, ratio


def test_4_4_3_mimo_both_outputs_return_to_their_references_after_each_failure():
    s, nominal = run('s4_4_3_mimo', **{'regulator.law': 'nominal'})
    assert not bounded(nominal, s)
    s, out = run('s4_4_3_mimo')
    assert bounded(out, s)
    err = np.abs(out['y_desired'] - out['y'])
    assert err.shape[1] == 2
    assert err[100:123].max() < 0.05          # before the third failure (T11 = 123)
    assert err[-100:].max() < 0.05            # and at the end
    assert np.all(np.isfinite(out['estimator_output'][30:]))   # one shared 3-4-2 estimator


def test_4_4_4_false_alarm_keeps_tracking():
    s, out = run('s4_4_4_false_alarm')
    assert out['first_alarm_step'] == 26
    assert np.any(out['searched'])
    err = (out['y_desired'] - out['y'])[26:]
    assert math.sqrt(float(np.mean(err ** 2))) < 1e-3


def test_nn_artifact_that_does_not_fit_the_plant_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match='regulator.nominal_model') as info:
        run('s4_4_1_abrupt', **{'regulator.nominal_model': 'mimo_nominal_model'})
    assert 's4_4_1_abrupt.yaml' in str(info.value)
    with pytest.raises(ScenarioError, match='regulator.nominal_controller'):
        run('s4_4_1_abrupt', **{'regulator.nominal_controller': str(tmp_path / 'none.json')})


def test_the_regulator_trains_on_the_command_the_plant_applied():
    # real time: over a missed deadline the plant holds u(k-2); the regulator must predict
    # y(k) with what was applied, not with its own late command
    s = load_scenario(SCENARIOS / 's4_2_2_abrupt.yaml')
    a, b = Regulator(s.regulator_setup), Regulator(s.regulator_setup)
    ys = [0.0, 0.01, 0.03]
    for k, y in enumerate(ys[:2]):
        a.decide(k, [y], False)
        b.decide(k, [y], False)
    held = a.history.u[1].copy()            # u(0): what a plant would hold over step 1
    a.decide(2, [ys[2]], False, u_applied=held)
    b.decide(2, [ys[2]], False)
    np.testing.assert_array_equal(a.history.u[1], held)
    assert not np.array_equal(b.history.u[1], held)


def test_an_nn_controller_reading_past_inputs_is_refused(tmp_path):
    data = json.loads((MODELS_DIR / 'case4_nominal_controller.json').read_text())
    data['inputs'][1] = 'u(k-1)'
    path = tmp_path / 'c.json'
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match='only past outputs'):
        NnNominalController.load(str(path), n_outputs=1, n_inputs=1)
