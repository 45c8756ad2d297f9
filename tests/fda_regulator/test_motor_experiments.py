"""Chapter V on the simulated test bed: experiments 1-4 under nominal control (5.6) and under the
first (3.30) and the corrective (3.51)-(3.56) law, lock-step through the offline core (the same
objects the nodes call; tests/e2e covers the real-time hardware-mode graph)."""
from __future__ import annotations

import functools

import numpy as np
import pytest
from fda_bringup.scenario import load_scenario
from fda_bringup.simulate import simulate
from fda_plant.motor import stopped
from fda_regulator.regulator import Regulator

EXPERIMENTS = ('s5_1_sinusoid', 's5_2_constant_1200rpm', 's5_3_constant_500rpm',
               's5_4_sinusoid_low_speed')
SEEDS = (0, 1, 2)


@functools.lru_cache(maxsize=None)
def run(repo_root, name: str, law: str, seed: int) -> dict:
    scenario = load_scenario(repo_root / 'scenarios' / f'{name}.yaml',
                             overrides={'regulator.law': law, 'seed': seed, 'mode': 'lockstep'})
    out = simulate(scenario)
    y, yd = out['y'][:, 0], out['y_desired'][:, 0]
    loaded = slice(scenario.failures[0].onset + 1, None)   # the brake acts from T on
    return {'rms_loaded': float(np.sqrt(np.mean((yd[loaded] - y[loaded]) ** 2))),
            'largest_drop': float(np.max(yd[loaded] - y[loaded])),
            'stopped': int(np.count_nonzero(stopped(y[loaded], yd[loaded]))),
            'first_alarm': out['first_alarm_step'], 'onset': scenario.failures[0].onset,
            'u': out['u'][:, 0], 'limits': scenario.plant.u_limits}


@pytest.mark.parametrize('name', EXPERIMENTS)
def test_both_laws_keep_the_speed_at_least_3x_better_than_nominal(repo_root, name):
    nominal = run(repo_root, name, 'nominal', 0)
    # the load is detected: (3.57) with |.|, window 5, the identified 23 rpm, soon after it comes
    assert nominal['onset'] < nominal['first_alarm'] < nominal['onset'] + 100
    for law in ('first', 'corrective'):
        for seed in SEEDS:
            r = run(repo_root, name, law, seed)
            assert r['rms_loaded'] * 3 <= nominal['rms_loaded'], (law, seed, r['rms_loaded'],
                                                                  nominal['rms_loaded'])
            assert r['stopped'] == 0, (law, seed)
            assert np.all(np.isfinite(r['u']))
            assert np.all((r['u'] >= r['limits'][0]) & (r['u'] <= r['limits'][1]))


@pytest.mark.parametrize('name, stops', [('s5_2_constant_1200rpm', False),
                                         ('s5_3_constant_500rpm', True),
                                         ('s5_4_sinusoid_low_speed', True)])
def test_nominal_control_loses_speed_as_the_text_says(repo_root, name, stops):
    nominal = run(repo_root, name, 'nominal', 0)
    # experiment 2: "drop of rotational speed up to 300 rpm" from 1200 rpm: it never stands;
    # 3 and 4: the motor stops (for 1,350 and 400 + 800 steps in the text)
    if stops:
        assert nominal['stopped'] > 100
    else:
        assert nominal['stopped'] == 0
    assert nominal['rms_loaded'] > 150


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    'known deviation (docs/scenarios.md, Chapter V, "Rated load"): with rated_load 0.8 N m '
    'nominal control loses more than the text\'s 300 rpm in experiment 2'))
def test_experiment_2_nominal_control_drops_about_300_rpm(repo_root):
    # Text (5.2): "the nominal control law results in drop of rotational speed up to 300 rpm";
    # docs/scenarios.md: rated_load is "calibrated so the nominal controller loses about 300
    # rpm in experiment 2 as in the text". "About": the largest drop within 20 % of 300 rpm.
    nominal = run(repo_root, 's5_2_constant_1200rpm', 'nominal', 0)
    np.testing.assert_allclose(nominal['largest_drop'], 300.0, rtol=0.2)


def test_experiment_3_stops_around_the_load_peak(repo_root):
    scenario = load_scenario(repo_root / 'scenarios' / 's5_3_constant_500rpm.yaml',
                             overrides={'mode': 'lockstep'})
    out = simulate(scenario)
    steps = np.flatnonzero(stopped(out['y'][:, 0], out['y_desired'][:, 0]))
    # text: "almost reaches zero from time step 2500 to 3850"; the load peaks at step 3175
    assert 2400 < steps.min() < 3175 < steps.max() < 3950


def test_chapter_5_target_is_the_mean_of_every_10_residuals(repo_root):
    scenario = load_scenario(repo_root / 'scenarios' / 's5_2_constant_1200rpm.yaml',
                             overrides={'regulator.law': 'first', 'mode': 'lockstep'})
    assert scenario.regulator.estimator.target_average == 10
    reg = Regulator(scenario.regulator_setup)
    fy = np.arange(1.0, 26.0)              # fy(k) = 1, 2, ..., 25 (rpm)
    targets = [float(reg.estimator.target.update(np.array([v]))[0]) for v in fy]
    # the first block: the mean so far; then each full block's mean, held for the next ten
    np.testing.assert_allclose(targets[:10], np.cumsum(fy[:10]) / np.arange(1, 11))
    np.testing.assert_allclose(targets[10:19], [5.5] * 9)
    np.testing.assert_allclose(targets[19:25], [15.5] * 6)
