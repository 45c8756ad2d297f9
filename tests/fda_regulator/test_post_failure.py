"""The post-failure actions of the bank (section 6.1), against the case-1 law (6.4) by hand."""
import math
import pathlib

import numpy as np
import pytest
from fda_bringup.scenario import load_scenario, parse_scenario
from fda_core.history import SignalHistory
from fda_core.nominal import make_nominal
from fda_regulator.post_failure import PostFailureBank

ROOT = pathlib.Path(__file__).resolve().parents[2]


def bank_with_history(scenario, y_prev, y_now):
    nominal, _ = make_nominal(
        scenario.regulator.nominal, model=scenario.plant.make_model(),
        y_initial=scenario.plant.y_initial, dt=scenario.plant.dt, path=scenario.run.path)
    history = SignalHistory(4, 1, 1, scenario.plant.y_initial)
    for y in (y_prev, y_now):
        nominal.observe(np.array([y]))
        history.y.appendleft(np.array([y]))
    return PostFailureBank(scenario.regulator_setup, n_outputs=1, n_inputs=1, nominal=nominal,
                           history=history, free_gain=lambda: None)


# The NARMA plant (4.1) of section 6.2.1, dt = 0.01, c = 5, k1 = 100, m = 1, at y(k) = 0.5,
# y(k-1) = 0.3: F = 0.5 - 0.01 (5 0.5^3 + 100 0.3) = 0.19375 and G = 0.01; the deadbeat law
# (4.3) aimed at y_d(k+1) - pf(k+1) = 0.2 - pf gives u = (0.2 - pf - 0.19375) / 0.01 (6.4).
@pytest.mark.parametrize('name, pf', [('post_failure_1', 1.0 - math.exp(-0.7 * 0.2)),
                                      ('post_failure_2', 0.46 * 0.5 * 0.3),
                                      ('post_failure_3', 0.5 * math.sin(0.15)),
                                      ('post_failure_4', 0.6 * math.cos(0.15))])
def test_compensating_action_is_the_nominal_law_aimed_at_the_target_minus_pf(name, pf):
    scenario = load_scenario(ROOT / 'scenarios' / 's6_2_1_1_anticipated_then_combined.yaml')
    bank = bank_with_history(scenario, 0.3, 0.5)
    assert sorted(bank.actions) == [f'post_failure_{i}' for i in range(1, 5)]
    u = bank.action(name)(200, np.array([0.2]), np.array([0.1]))
    assert u.shape == (1,)
    assert u[0] == pytest.approx((0.2 - pf - 0.19375) / 0.01, rel=1e-12, abs=1e-12)


def test_without_the_diagnosis_the_bank_is_empty():
    bank = bank_with_history(parse_scenario('steps: 10\n'), 0.0, 0.0)
    assert bank.actions == {} and bank.controllers == []
    assert bank.action('post_failure_1') is None
