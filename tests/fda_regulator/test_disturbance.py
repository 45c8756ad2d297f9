"""The training-free disturbance estimates of laws 'tde' and 'adrc' (fda_regulator.disturbance).

Rule: every expected value comes from a hand calculation or the theory (the characteristic
polynomial, the steady state of a linear observer), never from an earlier output of the code;
each comment says which. Tolerances are explicit and far above rounding."""
import math

import numpy as np
import pytest
from fda_regulator.disturbance import (ExtendedStateObserver, TimeDelayEstimator,
                                       bandwidth_pole, observer_gains)

# A by hand: the ESO's model y(k+1) = N(k) + d(k), d(k+1) = d(k) (+ r(k)), r(k+1) = r(k)
A_BY_HAND = {2: np.array([[0.0, 1.0], [0.0, 1.0]]),
             3: np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])}


def linear_plant_residuals(d, *, steps, a=0.8, b=0.5):
    """rho(k) = y(k) - N(k-1) of the linear plant y(k+1) = a y(k) + b u(k) + d(k) under an
    open-loop u(k) = sin(k/7), N(k) = a y(k) + b u(k) its known part: by (D.2) rho(k) is
    d(k-1) whatever a, b and u; computed through the plant so that the test goes through the
    same subtraction the regulator makes."""
    y, residuals = 0.0, []
    for k in range(steps):
        u = math.sin(k / 7.0)
        n = a * y + b * u
        y_next = n + d(k)
        residuals.append(y_next - n)   # rho(k+1), the residual of step k+1
        y = y_next
    return residuals


def test_tde_estimate_is_last_steps_residual_without_filter():
    # beta = 0: d_hat(k) = rho(k) (Youcef-Toumi & Ito), sample by sample, two channels
    tde = TimeDelayEstimator(2)
    for rho in ([0.3, -1.0], [0.25, 2.0], [-4.0, 0.0]):
        np.testing.assert_allclose(tde.update(rho), rho, rtol=0, atol=1e-15)


def test_tde_on_a_linear_plant_gives_the_disturbance_of_one_step_ago():
    # y(k+1) = 0.8 y + 0.5 u + d(k) with d(k) = 0.1 k: rho(k+1) = d(k) exactly (D.2)
    tde = TimeDelayEstimator(1)
    residuals = linear_plant_residuals(lambda k: 0.1 * k, steps=30)
    for k, rho in enumerate(residuals):
        np.testing.assert_allclose(tde.update([rho]), [0.1 * k], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('beta', [0.3, 0.7, 0.95])
def test_tde_filter_step_response(beta):
    # d_f(n) = beta d_f(n-1) + (1 - beta), d_f(0) = 0: d_f(n) = 1 - beta^n (geometric sum)
    tde = TimeDelayEstimator(1, beta=beta)
    for n in range(1, 60):
        np.testing.assert_allclose(tde.update([1.0]), [1.0 - beta ** n], rtol=0, atol=1e-12)


def test_tde_hold_keeps_the_estimate():
    tde = TimeDelayEstimator(1, beta=0.5)
    tde.update([2.0])
    tde.hold()
    np.testing.assert_allclose(tde.estimate, [1.0], atol=1e-15)   # (1 - 0.5) * 2


@pytest.mark.parametrize('beta', [-0.1, 1.0, 1.5])
def test_tde_filter_pole_outside_zero_one_is_refused(beta):
    with pytest.raises(ValueError):
        TimeDelayEstimator(1, beta=beta)


def test_gains_by_hand():
    # n = 2: l1 = 1 - 2p, l2 = (1 - p)^2; n = 3: 2 - 3p, 3(1 - p)^2, (1 - p)^3 at p = 0.5
    np.testing.assert_allclose(observer_gains(2, 0.5), [0.0, 0.25], atol=1e-15)
    np.testing.assert_allclose(observer_gains(3, 0.5), [0.5, 0.75, 0.125], atol=1e-15)


@pytest.mark.parametrize('order', [2, 3])
@pytest.mark.parametrize('pole', [0.0, math.exp(-1.0), 0.8, 0.95])
def test_eso_error_matrix_has_every_eigenvalue_at_the_pole(order, pole):
    eso = ExtendedStateObserver(1, order=order, pole=pole)
    L = eso.gains.reshape(-1, 1)
    C = np.eye(order)[:1]
    error = A_BY_HAND[order] - L @ C
    np.testing.assert_allclose(eso.error_matrix(), error, atol=1e-15)
    # the characteristic polynomial is (z - p)^n (coefficients: exact up to rounding) ...
    np.testing.assert_allclose(np.poly(error), np.poly([pole] * order), atol=1e-12)
    # ... so every eigenvalue is p (a repeated root moves by ~eps^(1/n) under rounding)
    np.testing.assert_allclose(np.linalg.eigvals(error), [pole] * order, atol=1e-4)


def test_bandwidth_pole():
    # z = exp(-omega_o dt): 100 rad/s at 10 ms is exp(-1)
    assert bandwidth_pole(100.0, 0.01) == pytest.approx(math.exp(-1.0), rel=1e-12)


@pytest.mark.parametrize('order', [2, 3])
def test_eso_estimates_a_constant_disturbance_exactly_in_steady_state(order):
    # constant d = 0.37 on the linear plant: the error decays as p^k (poles at p = e^-1), so
    # after 200 steps it is below 200^2 e^-200 of its start: D(k) = d to rounding
    eso = ExtendedStateObserver(1, order=order, pole=math.exp(-1.0))
    for rho in linear_plant_residuals(lambda k: 0.37, steps=200):
        estimate = eso.update([rho])
    np.testing.assert_allclose(estimate, [0.37], rtol=0, atol=1e-9)


def test_eso_of_order_three_follows_a_ramp_exactly_in_steady_state():
    # d(k) = 0.2 + 0.01 k is in the order-3 model (r = 0.01 per step): D(k), the estimate of
    # d(k) used in u(k), converges to it exactly. Residual rho(k) = d(k-1) arrives at step k.
    eso = ExtendedStateObserver(1, order=3, pole=math.exp(-1.0))
    residuals = linear_plant_residuals(lambda k: 0.2 + 0.01 * k, steps=300)
    for k, rho in enumerate(residuals, start=1):
        estimate = eso.update([rho])
    np.testing.assert_allclose(estimate, [0.2 + 0.01 * k], rtol=0, atol=1e-9)
    np.testing.assert_allclose(eso.state[2], [0.01], rtol=0, atol=1e-9)


def test_eso_of_order_two_lags_a_ramp_by_its_steady_state_error():
    # Order 2 models d constant. On a ramp of slope r its innovation settles where the d row
    # gains l2 e = r per step: e = r / (1 - p)^2; D(k) = y_hat(k+1) - N(k) predicts y(k+1)
    # with that error, so D(k) = d(k) - e (hand calculation of the fixed point).
    pole, r = 0.5, 0.01
    eso = ExtendedStateObserver(1, order=2, pole=pole)
    for k, rho in enumerate(linear_plant_residuals(lambda k: r * k, steps=300), start=1):
        estimate = eso.update([rho])
    np.testing.assert_allclose(estimate, [r * k - r / (1 - pole) ** 2], rtol=0, atol=1e-9)


def test_eso_of_order_two_at_pole_zero_is_the_time_delay_estimate():
    # p = 0: l1 = l2 = 1, and D(k) = d_hat(k) + e(k) = rho(k) from the first step (hand
    # calculation: d_hat(k) = D(k-1), e(k) = rho(k) - D(k-1))
    eso = ExtendedStateObserver(2, order=2, pole=0.0)
    tde = TimeDelayEstimator(2)
    rng = np.random.default_rng(1)
    for rho in rng.normal(size=(40, 2)):
        np.testing.assert_allclose(eso.update(rho), tde.update(rho), rtol=0, atol=1e-12)


def test_eso_hold_predicts_without_correction():
    # order 3 after a ramp: held, the d row goes on along the ramp, r stays
    eso = ExtendedStateObserver(1, order=3, pole=0.3)
    eso.state = np.array([[1.0], [1.5], [0.25]])    # D(k-1), d_hat(k), r_hat(k)
    eso.hold()
    np.testing.assert_allclose(eso.state, [[1.5], [1.75], [0.25]], atol=1e-15)


@pytest.mark.parametrize('order, pole', [(1, 0.5), (4, 0.5), (2, -0.1), (2, 1.0)])
def test_eso_refuses_orders_and_poles_outside_its_theory(order, pole):
    with pytest.raises(ValueError):
        ExtendedStateObserver(1, order=order, pole=pole)
