"""The on-line regulator's control laws, at one step of the NARMA plant (4.1) by hand.

The default plant, dt = 0.01, c = 5, k1 = 100, m = 1, at y(k) = 0.5, y(k-1) = 0.3:
F = 0.5 - 0.01 (5 0.5^3 + 100 0.3) = 0.19375 and G = 0.01; a = 10, so a + 1/dt = 110. With
y_d(k+1) = 0.2, y_d(k) = 0.1 the first-law target (3.30) is
((0.2 - 0.1 + 0.5) / 0.01 + 10 0.2) / 110 = 62 / 110.
"""
from types import SimpleNamespace

import numpy as np
import pytest
from fda_bringup.scenario import parse_scenario
from fda_core.nominal import make_nominal
from fda_regulator.online_law import OnlineLaw

F, G, TARGET = 0.19375, 0.01, 62.0 / 110.0
Y, YD, YD_NEXT = np.array([0.5]), np.array([0.1]), np.array([0.2])


class ZeroEstimator:
    """NF with nfy = 0 and no u-dependence."""

    def estimate(self, u, *, jacobian=False):
        return np.zeros(1), (np.zeros((1, 1)) if jacobian else None)


def law(text):
    scenario = parse_scenario('steps: 10\n' + text)
    nominal, model = make_nominal(
        scenario.regulator.nominal, model=scenario.plant.make_model(),
        y_initial=scenario.plant.y_initial, dt=scenario.plant.dt, path=scenario.run.path)
    for y in (0.3, 0.5):
        nominal.observe(np.array([y]))
    model.begin(7, None)      # the analytic model reads the controller's history
    return OnlineLaw(scenario.regulator_setup, nominal=nominal, nominal_model=model,
                     controlled=[0], n_outputs=1)


def command(online, surface, u_nominal, estimate, errors=(), estimator=None):
    decision = SimpleNamespace()
    u = online.command(7, Y, YD, YD_NEXT, surface, u_nominal=u_nominal,
                       held_estimate=np.array([estimate]), errors=list(errors),
                       estimator=estimator, u_held=np.array([0.0]), decision=decision)
    return u, decision


def test_first_law_inverts_the_nominal_model_at_the_target_less_the_estimate():
    online = law('regulator: {law: first}\n')
    online.start(Y)
    assert online.corrective is None
    u, decision = command(online, [0.0], np.array([0.0]), 0.05)
    assert u[0] == pytest.approx((TARGET - F - 0.05) / G, rel=1e-12)
    assert decision.estimator_output == [0.05]


def test_corrective_law_adds_u2_of_3_51_to_the_nominal_command():
    online = law('regulator: {law: corrective}\n')
    online.start(Y)
    # eta0 = 0.5, epsilon = 0.01: phi = 0.51, K = 0.52; D starts at a + 1/dt = 110. S = 0.102
    # gives sat(S / phi) = 0.2 and u2 = 0.52 / (110 0.01) 0.2; before T_c no compensation
    u_nominal = np.array([3.0])
    u, decision = command(online, [0.102], u_nominal, 0.05)
    assert u[0] == pytest.approx(3.0 + 0.52 / 1.1 * 0.2, rel=1e-12)
    assert u is u_nominal                 # u1 + u2 in place
    assert decision.boundary_layer == [pytest.approx(0.51)]
    assert decision.convergence_step == -1 and not decision.converged
    online.stop()
    assert online.corrective is None


def test_corrective_eta0_from_the_output_is_the_level_bound_of_4_1_3():
    online = law('regulator: {law: corrective, corrective: {eta0_from_output: true}}\n')
    online.start(Y)
    assert online.corrective[0].eta == pytest.approx(110 * 0.5)


def test_search_from_the_compensated_start_holds_at_once_on_an_exact_model():
    online = law('regulator: {law: search}\n')
    # the compensated start inverts N^y at Desire(k) - nfy = 62/110: the prediction lands on
    # Desire(k), strictly inside the band |S| / 110 for any S != 0
    u, decision = command(online, [0.5], np.array([0.0]), 0.0, estimator=ZeroEstimator())
    assert u[0] == pytest.approx((TARGET - F) / G, rel=1e-12)
    assert decision.inequality_held and decision.search_iterations == 0
    assert decision.estimator_output == [0.0]
