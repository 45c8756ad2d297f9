"""Cases 2-4 (sections 4.2-4.4) over whole runs, with the offline core the nodes call."""
import copy
import math
import pathlib

import numpy as np
import pytest
from fda_bringup.simulate import simulate
from fda_plant.build import make_plant, make_reference
from fda_plant.scenario import load_scenario
from fda_regulator.laws import first_law_target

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
    # Text: "a much better performance can be obtained if we increase ... j from 10 to 20";
    # the issue: lower rms_error_after_first_fault, both bounded. Measured over seeds 0-9:
    # 20 is lower on the scenario's seed, on average and at the worst seed, and on 8 of the
    # 10 seeds; on the other two it is about 2 % higher (docs/scenarios.md, "4.2.1").
    rms = {10: [], 20: []}
    for seed in range(10):
        for j in (10, 20):
            s, out = run(f's4_2_1_window{j}_abrupt', seed=seed)
            assert bounded(out, s), (j, seed)
            rms[j].append(rms_after_fault(out, s))
    ten, twenty = np.array(rms[10]), np.array(rms[20])
    assert twenty[0] < ten[0]
    assert twenty.mean() < ten.mean() and twenty.max() < ten.max()
    assert np.count_nonzero(twenty < ten) >= 7 and np.all(twenty < 1.05 * ten)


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


@pytest.mark.parametrize('name', ['s4_3_1_abrupt_incipient', 's4_3_2_abrupt', 's4_4_1_abrupt'])
def test_cases_3_and_4_bounded_under_the_regulator_while_nominal_control_is_not(name):
    s, nominal = run(name, **{'regulator.law': 'nominal'})
    assert not bounded(nominal, s)
    for seed in range(3):
        s, out = run(name, seed=seed)
        assert bounded(out, s), seed
        assert rms_after_fault(out, s) < 0.4, seed


def test_4_4_2_regulator_recovers_from_the_replaced_dynamics():
    # Nominal control stays bounded here but barely follows (|y| < 0.6 for |y_d| up to 1).
    # The issue: where nominal control stays bounded, 5x lower RMS error after the first fault
    # (measured over seeds 0-29: 5.2-5.7x on seeds 0-9, 27 of 30 above 5x, the lowest 4.4x)
    for seed in range(5):
        s, nominal = run('s4_4_2_abrupt', seed=seed, **{'regulator.law': 'nominal'})
        assert bounded(nominal, s)
        s, out = run('s4_4_2_abrupt', seed=seed)
        assert bounded(out, s)
        assert rms_after_fault(out, s) * 5 < rms_after_fault(nominal, s), seed
        if seed == 0:
            err = np.abs(out['y_desired'] - out['y'])[:, 0]
            # "within 25 time steps, the failure condition has been properly controlled": back
            # within 0.1 of the reference 25 steps after the failure at 25 and until the second
            # one; after that one within 0.2 from 260 (docs/reproduction.md, 4.4.2-search)
            assert err[50:171].max() < 0.1 and err[260:].max() < 0.2


def _oracle_rms(scenario, start, u_before):
    """RMS error after the first fault of an oracle that knows the failed plant exactly and,
    from step ``start`` on, puts y(k+1) on Desire(k) of (3.10); before, it applies
    ``u_before`` (the nominal run's commands: what the regulator applies during warm-up)."""
    plant = make_plant(scenario)
    yd = make_reference(scenario)[:, 0]
    y = [float(plant.measure()[0])]
    grid = np.linspace(*scenario.u_limits, 13)
    for k in range(scenario.steps):
        u = float(u_before[k])
        if k >= start:
            target = first_law_target(y_desired_next=yd[k + 1], y_desired=yd[k], y=y[k],
                                      a=scenario.sliding_a, dt=scenario.dt)

            def miss(v):
                return float(copy.deepcopy(plant).step(np.array([v]))[0]) - target
            values = np.array([miss(v) for v in grid])
            u = float(grid[np.argmin(np.abs(values))])
            change = np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:]))
            if change.size:   # bisect the first bracket
                low, high = grid[change[0]], grid[change[0] + 1]
                low_positive = values[change[0]] > 0
                for _ in range(30):
                    mid = 0.5 * (low + high)
                    if (miss(mid) > 0) == low_positive:
                        low = mid
                    else:
                        high = mid
                u = 0.5 * (low + high)
        y.append(float(plant.step(np.array([u]))[0]))
    first = min(f.onset for f in scenario.failures)
    return math.sqrt(float(np.mean((yd[:len(y)] - np.array(y))[first + 1:] ** 2)))


def test_4_4_2_oracle_bound_of_the_first_searched_step():
    # Why s4_4_2 searches after 7 samples, not 10 (docs/scenarios.md): the sliding surface
    # lets the error shrink only 9 % per step, so the first searched step bounds the run. An
    # oracle that is exact from that step on (nominal control before, as during the warm-up):
    # alarm at 26, warmup 10 -> search from 35, 5.67x; warmup 7 -> 32, 6.35x. Against 5x,
    # warmup 10 leaves the estimator 12 % of slack from its tenth sample, warmup 7 21 %.
    s, nominal = run('s4_4_2_abrupt', **{'regulator.law': 'nominal'})
    base = rms_after_fault(nominal, s)
    # the oracle's loop replays the nominal run exactly when it never searches
    np.testing.assert_allclose(_oracle_rms(s, s.steps, nominal['u'][:, 0]), base, rtol=1e-12)
    at_35, at_32 = (base / _oracle_rms(s, start, nominal['u'][:, 0]) for start in (35, 32))
    assert 5.5 < at_35 < 5.8 and 6.2 < at_32 < 6.5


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
    from fda_plant.errors import ScenarioError
    with pytest.raises(ScenarioError, match='regulator.nominal_model') as info:
        run('s4_4_1_abrupt', **{'regulator.nominal_model': 'mimo_nominal_model'})
    assert 's4_4_1_abrupt.yaml' in str(info.value)
    with pytest.raises(ScenarioError, match='regulator.nominal_controller'):
        run('s4_4_1_abrupt', **{'regulator.nominal_controller': str(tmp_path / 'none.json')})


def test_the_regulator_trains_on_the_command_the_plant_applied():
    # real time: over a missed deadline the plant holds u(k-2); the regulator must predict
    # y(k) with what was applied, not with its own late command
    from fda_regulator.regulator import Regulator
    s = load_scenario(SCENARIOS / 's4_2_2_abrupt.yaml')
    a, b = Regulator(s), Regulator(s)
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
    import json

    from fda_regulator.nn_models import MODELS_DIR
    from fda_regulator.nominal import NnNominalController
    data = json.loads((MODELS_DIR / 'case4_nominal_controller.json').read_text())
    data['inputs'][1] = 'u(k-1)'
    path = tmp_path / 'c.json'
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match='only past outputs'):
        NnNominalController.load(str(path), n_outputs=1, n_inputs=1)
