"""ARX identification (fda_experiments.arx): coefficients of a known ARX system recovered, the
orders chosen on held-out data, the model written as a scenario expression that the project's
expression evaluator reads back to the same predictions."""
import numpy as np
import pytest
from fda_core.models import make_model
from fda_experiments.arx import (ArxModel, fit_arx, free_run_rms, held, regressors,
                                 select_orders)

# y(k+1) = 0.6 y(k) - 0.1 y(k-1) + 0.5 u(k) + 0.2 u(k-1) + 0.05: poles 0.3 ± 0.1j, stable
TRUE = ArxModel(a=np.array([0.6, -0.1]), b=np.array([[0.5, 0.2]]), c=0.05)


def simulate(model, u, noise=0.0, seed=0):
    y = model.free_run(np.zeros(model.lag), u)
    return y + noise * np.random.default_rng(seed).standard_normal(len(y))


def excitation(n, seed=1, channels=1):
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, channels))


def test_the_regressors_of_a_hand_sized_problem():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    u = np.array([10.0, 20.0, 30.0, 40.0])
    phi, target = regressors(y, u, na=2, nb=1)
    # rows k = 1, 2: [y(k), y(k-1), u(k), 1] -> y(k+1)
    np.testing.assert_array_equal(phi, [[2, 1, 20, 1], [3, 2, 30, 1]])
    np.testing.assert_array_equal(target, [3, 4])


def test_a_noise_free_arx_system_is_recovered_to_rounding():
    u = excitation(400)
    y = simulate(TRUE, u)
    model = fit_arx(y, u, na=2, nb=2)
    np.testing.assert_allclose(model.a, TRUE.a, atol=1e-10)
    np.testing.assert_allclose(model.b, TRUE.b, atol=1e-10)
    assert model.c == pytest.approx(0.05, abs=1e-10)
    assert free_run_rms(model, y, u) < 1e-9


def test_two_inputs_and_the_expression_reads_back_to_the_same_predictions():
    from fda_core.expr import compile_expression
    true = ArxModel(a=np.array([0.7]), b=np.array([[0.3, -0.1], [0.2, 0.05]]), c=-0.02)
    u = excitation(300, channels=2)
    y = simulate(true, u)
    model = fit_arx(y, u, na=1, nb=2)
    np.testing.assert_allclose(model.b, true.b, atol=1e-10)
    text = model.expression()
    assert 'u1(k-1)' in text and 'u2(k)' in text and 'y(k)' in text
    expr = compile_expression(text)
    k = 57
    sample = (lambda kind, channel, lag: y[k - lag] if kind == 'y' else u[k - lag, channel])
    # the expression is y(k+1) of sample k: the prediction of y[58]
    assert expr(k, sample) == pytest.approx(model.predict(y, u)[k + 1 - model.lag], abs=1e-12)
    assert expr(k, sample) == pytest.approx(y[k + 1], abs=1e-9)


def test_orders_are_chosen_on_held_out_data_not_the_largest():
    u = excitation(1500)
    y = simulate(TRUE, u, noise=1e-3)
    model, table = select_orders(y, u, max_na=4, max_nb=4)
    assert (model.na, model.nb) == (2, 2)
    assert len(table) == 16
    first_order = next(r for r in table if (r['na'], r['nb']) == (1, 1))
    chosen = next(r for r in table if (r['na'], r['nb']) == (2, 2))
    assert chosen['free_run_rms'] < 0.2 * first_order['free_run_rms']
    # run free on noisy data, the error is of the order of the noise (1e-3), not of y
    assert chosen['free_run_rms'] < 3e-3


@pytest.mark.parametrize('na, nb, says', [(0, 1, 'orders'), (1, 0, 'orders'), (8, 8, 'samples')])
def test_impossible_fits_are_refused(na, nb, says):
    u = excitation(12)
    with pytest.raises(ValueError, match=says):
        fit_arx(simulate(TRUE, u), u, na=na, nb=nb)


# y(k+1) = 0.9 y(k) + 0.2 u(k): a slow first-order plant, DC gain 2
SLOW = ArxModel(a=np.array([0.9]), b=np.array([[0.2]]), c=0.0)


def test_the_bias_of_measurement_noise_is_compensated():
    # A slowly varying input keeps y(k) close to 2 u(k): plain least squares on noisy y(k)
    # then shrinks a towards 0 (here by 0.04) and moves the gain into b. Truth: a = 0.9, b = 0.2.
    k = np.arange(20000)
    u = np.sin(2 * np.pi * k / 400.0) + 1.0
    y = simulate(SLOW, u, noise=0.05, seed=3)
    plain = fit_arx(y, u, na=1, nb=1)
    fixed = fit_arx(y, u, na=1, nb=1, noise_std=0.05)
    assert plain.a[0] < 0.87                                   # biased by the noise
    assert fixed.a[0] == pytest.approx(0.9, abs=3e-3)
    assert fixed.b[0, 0] == pytest.approx(0.2, rel=2e-2)


def test_rows_with_a_missing_sample_are_left_out_of_the_fit():
    u = excitation(400)[:, 0]
    y = simulate(TRUE, u)
    holes = u.copy()
    holes[[50, 51, 200]] = np.nan
    model = fit_arx(y, holes, na=2, nb=2)
    np.testing.assert_allclose(model.a, TRUE.a, atol=1e-10)


def test_held_repeats_the_last_finite_input():
    np.testing.assert_array_equal(held(np.array([np.nan, 1.0, np.nan, np.nan, 3.0])),
                                  [0.0, 1.0, 1.0, 1.0, 3.0])


def test_the_plant_params_are_the_arx_plant_the_regulator_inverts():
    model = ArxModel(a=np.array([1.5, -0.7]), b=np.array([[0.3]]), c=0.1)
    plant = make_model('arx', model.plant_params(0.02))
    y_hist, u = [2.0, 1.0, 0.5, 0.25], 0.4
    # F = 1.5*2 - 0.7*1 + 0.1 = 2.4, G = 0.3: y(k+1) = 2.4 + 0.12
    assert plant.free_response(y_hist)[0] == pytest.approx(2.4, abs=1e-12)
    assert plant.input_gain(y_hist)[0, 0] == 0.3 and plant.dt == 0.02
    # the one-step prediction of y(2) from y(1) = 2, y(0) = 1, u(1) = 0.4: 2.52 both ways
    prediction = model.predict(np.array([1.0, 2.0, 0.0]), np.array([0.0, u, 0.0]))
    assert prediction[0] == pytest.approx(2.52, abs=1e-12)
    assert plant.free_response([2.0, 1.0])[0] + 0.3 * u == pytest.approx(2.52, abs=1e-12)
    with pytest.raises(ValueError, match='nb = 1'):
        TRUE.plant_params(0.01)
