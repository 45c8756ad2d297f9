"""The regulator core over whole runs (offline, the same objects the nodes call)."""
import math
import pathlib

import numpy as np
import pytest
from fda_bringup.scenario import load_scenario, parse_scenario
from fda_bringup.simulate import simulate
from fda_core.models import ThreeTank

ROOT = pathlib.Path(__file__).resolve().parents[2]
SECTION_4_1 = sorted(p.stem for p in (ROOT / 'scenarios').glob('s4_1_[12]_*.yaml'))


def rms_after_fault(out, scenario):
    first = min(f.onset for f in scenario.failures)
    err = (out['y_desired'] - out['y'])[first + 1:]
    return math.sqrt(float(np.mean(np.sum(err ** 2, axis=1))))


def test_nominal_passes_through_until_the_alarm():
    s = parse_scenario('steps: 200\nregulator: {law: corrective}\n'
                       'failures: [{T: 100, expression: "0.5*sin(y(k)*y(k-1))"}]\n')
    out = simulate(s)
    alarm = out['first_alarm_step']
    assert alarm == 101
    assert out['estimator_start_step'] == alarm
    assert np.all(np.isnan(out['estimator_output'][:alarm]))
    assert np.all(np.isfinite(out['estimator_output'][alarm:]))
    # before the alarm the plant tracks like the nominal law alone
    nominal = simulate(parse_scenario('steps: 200\nfailures: [{T: 100, expression: '
                                      '"0.5*sin(y(k)*y(k-1))"}]\n'))
    np.testing.assert_array_equal(out['u'][:alarm], nominal['u'][:alarm])


@pytest.mark.parametrize('name', ['s4_1_1_1_abrupt', 's4_1_1_2_incipient'])
def test_4_1_1_both_laws_beat_nominal_over_five_seeds(name):
    path = ROOT / 'scenarios' / f'{name}.yaml'
    nominal = load_scenario(path, overrides={'regulator.law': 'nominal'})
    base = rms_after_fault(simulate(nominal), nominal)
    for seed in range(5):
        for law, factor in (('first', 0.5), ('corrective', 0.25)):
            s = load_scenario(path, overrides={'regulator.law': law, 'seed': seed})
            got = rms_after_fault(simulate(s), s)
            assert got <= factor * base, (law, seed, got, base)


@pytest.mark.parametrize('name', [n for n in SECTION_4_1 if n.startswith('s4_1_2')])
def test_4_1_2_regulated_runs_stay_bounded_over_five_seeds(name):
    path = ROOT / 'scenarios' / f'{name}.yaml'
    for seed in range(5):
        for law in ('first', 'corrective'):
            s = load_scenario(path, overrides={'regulator.law': law, 'seed': seed})
            out = simulate(s)
            assert np.all(np.abs(out['y']) < s.plant.output_limit), (law, seed)


# The step |y| first reaches the output limit under nominal control, from the text: 4.1.2.1
# "goes unbounded after time step 230", 4.1.2.3 "becomes unstable at time step 240", each
# within +-10 steps (a step read off the text's figure); 4.1.2.2 gives no step, only that the
# output is "eventually out of control" after the second failure (T2 = 60), so: after 60 and
# within the run.
@pytest.mark.parametrize('name, leaves', [('s4_1_2_1_consecutive_abrupt', (220, 240)),
                                          ('s4_1_2_2_consecutive_incipient', None),
                                          ('s4_1_2_3_incipient_then_abrupt', (230, 250))])
def test_4_1_2_nominal_only_goes_unbounded(name, leaves):
    s = load_scenario(ROOT / 'scenarios' / f'{name}.yaml', overrides={'regulator.law': 'nominal'})
    y = simulate(s)['y'][:, 0]
    out_of_bounds = np.flatnonzero(np.abs(y) >= s.plant.output_limit)
    assert out_of_bounds.size, 'bounded under nominal control'
    first = int(out_of_bounds[0])
    if leaves is None:
        assert max(f.onset for f in s.failures) == 60 < first
    else:
        assert leaves[0] <= first <= leaves[1]


def test_4_1_4_false_alarm_both_laws_keep_tracking():
    path = ROOT / 'scenarios' / 's4_1_4_false_alarm.yaml'
    for law in ('first', 'corrective'):
        s = load_scenario(path, overrides={'regulator.law': law})
        out = simulate(s)
        assert out['first_alarm_step'] == 100 and out['estimator_start_step'] == 100
        err = (out['y_desired'] - out['y'])[101:]
        assert math.sqrt(float(np.mean(err ** 2))) < 0.05, law


def test_4_1_3_three_tanks_first_law_holds_the_levels():
    path = ROOT / 'scenarios' / 's4_1_3_three_tank.yaml'
    nominal = simulate(load_scenario(path, overrides={'regulator.law': 'nominal'}))
    assert np.all(nominal['y'][-50:, :2].mean(axis=0) < 0.15)
    for seed in range(5):
        for law in ('first', 'corrective'):
            out = simulate(load_scenario(path, overrides={'regulator.law': law, 'seed': seed}))
            np.testing.assert_allclose(out['y'][-50:, :2].mean(axis=0), [0.2, 0.2], atol=0.01)
            assert 0.0 <= out['u'].min() and out['u'].max() <= 0.01  # pumps within limits
            assert out['emergency'] is None


def test_three_tank_model_by_hand():
    m = ThreeTank()
    x = np.array([0.3, 0.1, 0.2])
    q13 = 1.0 * 5e-5 * math.sqrt(2 * 9.81 * 0.1)
    q32 = 1.0 * 5e-5 * math.sqrt(2 * 9.81 * 0.1)
    q20 = 0.8 * 5e-5 * math.sqrt(2 * 9.81 * 0.1)
    k = 0.1 / 0.0154
    np.testing.assert_allclose(m.free_response([x]), [0.3 - k * q13, 0.1 + k * (q32 - q20),
                                                      0.2 + k * (q13 - q32)], rtol=1e-12)
    np.testing.assert_allclose(m.input_gain([x]), [[k, 0], [0, k], [0, 0]])


@pytest.mark.parametrize('name', sorted(p.stem for p in (ROOT / 'scenarios').glob('s4_1_5_*')))
def test_4_1_5_noisy_runs_stay_bounded_over_five_seeds(name):
    path = ROOT / 'scenarios' / f'{name}.yaml'
    for seed in range(5):
        for law in ('first', 'corrective'):
            s = load_scenario(path, overrides={'regulator.law': law, 'seed': seed})
            assert s.noise.std == pytest.approx(0.02)
            out = simulate(s)
            assert np.all(np.abs(out['y']) < s.plant.output_limit), (law, seed)
