"""The estimator's supervision: the innovation test, the restart on the recent window."""
import math
import pathlib

import numpy as np
import pytest
from fda_bringup.scenario import load_scenario
from fda_bringup.simulate import simulate
from fda_core.codes import SOURCE_REGULATOR
from fda_plant.build import make_plant
from fda_plant.loop import PlantLoop
from fda_regulator.regulator import Regulator
from fda_regulator.spec import SupervisorSpec
from fda_regulator.supervisor import EstimatorSupervisor, InnovationTest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def fires(errors, **spec):
    test = InnovationTest(SupervisorSpec(**spec))
    return [test.update([e]) for e in errors]


# By hand, with the defaults (factor 4, 3 samples in a row, memory 50, settle 5): five errors of
# 0.01 set the running RMS to 0.01; the bound is then 4 x 0.01 = 0.04, and it moves only by
# 1/50 of the clipped e^2 per sample (0.04 -> 0.0404 after one sample of 0.05).
SETTLED = [0.01] * 5


@pytest.mark.parametrize('tail, expected', [
    ([0.05, 0.06, 0.07], [False, False, True]),          # beyond and growing: a runaway
    ([0.05, 0.045, 0.042], [False, False, False]),       # a jump that the estimator learns
    ([0.05, 0.06, 0.01, 0.07, 0.08], [False] * 5),       # the run broken by a quiet sample
    ([0.035, 0.037, 0.039], [False, False, False]),      # growing but inside 4 x RMS
    ([-0.05, 0.06, -0.07], [False, False, True]),        # the sign does not matter
])
def test_innovation_test_fails_on_errors_beyond_4_rms_growing_3_in_a_row(tail, expected):
    assert fires(SETTLED + tail) == [False] * 5 + expected


def test_innovation_test_starts_over_after_it_fired_and_can_be_switched_off():
    assert fires(SETTLED + [0.05, 0.06, 0.07, 0.08, 0.09, 0.1])[-3:] == [False, False, True]
    assert not any(fires(SETTLED + [1.0, 2.0, 3.0, 4.0], innovation_factor=0.0))
    # a running mean of 0 (a failure-free start) fails on any growing error
    assert fires([0.0] * 5 + [1e-9, 2e-9, 3e-9])[-1]


def test_command_beyond_the_limits_for_divergence_steps_steps():
    supervisor = EstimatorSupervisor(SupervisorSpec(), divergence_steps=2, u_limits=(-1.0, 1.0))
    verdicts = [supervisor.check_command(np.array([u])) for u in (2.0, 0.5, 2.0, math.nan)]
    assert verdicts[:3] == ['', '', ''] and 'beyond the actuator limits for 2' in verdicts[3]
    assert EstimatorSupervisor(SupervisorSpec()).check_command(np.array([1e300])) == ''


def _poisoned_run(name, law, poison_step, steps):
    """A run whose on-line estimator gets NaN weights at ``poison_step``: the scenario, its
    decisions and its outputs y (N+1, ny)."""
    scenario = load_scenario(ROOT / 'scenarios' / f'{name}.yaml',
                             overrides={'regulator.law': law, 'steps': steps})
    clean = simulate(scenario)   # for its alarm step
    regulator = Regulator(scenario.regulator_setup)
    loop = PlantLoop(make_plant(scenario.plant_setup), steps=scenario.run.steps, realtime=False)
    sample, decisions, y = loop.last_sample, [], [loop.last_sample.y]
    for k in range(scenario.run.steps):
        if k == poison_step:
            net = regulator.estimators[0]
            if hasattr(net, 'network'):         # the LM window estimator
                net.network.set_parameters(np.full_like(net.network.parameters, np.nan))
            else:                               # back-propagation: its weight buffers
                for block in net.weights + net.biases:
                    block[...] = np.nan
        decisions.append(regulator.decide(k, sample.y, k >= clean['first_alarm_step']))
        sample = loop.on_command(k, decisions[-1].u)
        y.append(sample.y)
    return scenario, decisions, np.array(y)


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
@pytest.mark.parametrize('name, law', [('s4_1_1_1_abrupt', 'corrective'),
                                       ('s4_2_2_abrupt', 'search')])
def test_an_estimator_with_nan_weights_restarts_on_its_window_and_keeps_control(name, law):
    scenario, decisions, y = _poisoned_run(name, law, poison_step=300, steps=400)
    d = decisions[300]
    # the same step: a fresh network fitted on the window drives, no NaN reaches the plant
    assert d.estimator_restarts == 1 and 'not finite at step 300' in d.restart_reason
    assert d.source == SOURCE_REGULATOR and not d.estimator_fallback
    assert all(np.all(np.isfinite(x.u)) for x in decisions)
    assert all(x.source == SOURCE_REGULATOR for x in decisions[300:])
    # and it keeps tracking: within a tenth of the reference's amplitude (1) from 350 on
    y_desired = np.array([x.y_desired_next for x in decisions])     # y_d(k+1)
    err = np.abs(y_desired[349:] - y[350:])
    assert err.max() < 0.1
