"""Gradient search of u(k) (3.10)-(3.15) and the input maps it moves u(k) through."""
import numpy as np
import pytest
from fda_core.expr import compile_expression
from fda_core.input_map import InputMap
from fda_regulator.search import inequality_holds, search_control
from fda_regulator.spec import SearchSpec


def spec(**changes):
    values = dict(learning_rate=1.0, rate_min=1e-6, rate_max=1e6, increase=1.5, decrease=0.5,
                  max_iterations=50, u_tolerance=1e-12, start='nominal')
    values.update(changes)
    return SearchSpec(**values)


def linear(gain, offset):
    gain = np.atleast_2d(gain)

    def predict(u):
        return gain @ u + offset, gain
    return predict


def test_one_step_rate_solves_a_linear_model_at_once():
    # Error = D - (G u + c): with alpha = 1/(2 G^2) the first step lands on the solution.
    g = 0.01
    result = search_control(linear([[g]], np.array([0.3])), [0.0], desire=[0.5], band=[1e-9],
                            spec=spec(learning_rate=1 / (2 * g * g), increase=1.01))
    np.testing.assert_allclose(result.u, [20.0], rtol=1e-9)
    assert result.held and result.iterations == 1


def test_stops_as_soon_as_the_inequality_holds():
    # band 0.1 around the desired point: the start is already inside, no iteration
    result = search_control(linear([[1.0]], np.array([0.0])), [0.45], desire=[0.5],
                            band=[0.1], spec=spec())
    assert result.held and result.iterations == 0
    np.testing.assert_array_equal(result.u, [0.45])


def test_worse_step_restores_the_position_and_shrinks_the_rate():
    # rate far too large: the first step overshoots, is refused, the rate halves until it works
    seen = []

    def predict(u):
        seen.append(float(u[0]))
        return np.array([2.0 * u[0]]), np.array([[2.0]])
    result = search_control(predict, [0.0], desire=[1.0], band=[1e-6],
                            spec=spec(learning_rate=10.0, max_iterations=200))
    assert seen[1] == pytest.approx(40.0)   # 0 + 10 * 2 * 1 * 2: overshoot
    assert seen[2] == pytest.approx(20.0)   # restored to 0, half the rate
    np.testing.assert_allclose(result.u, [0.5], atol=1e-6)
    assert result.held


def test_iteration_limit_and_actuator_limits():
    result = search_control(linear([[1.0]], np.array([0.0])), [0.0], desire=[5.0],
                            band=[1e-9], spec=spec(learning_rate=0.01, rate_max=0.01,
                                                   max_iterations=3),
                            u_limits=(-1.0, 1.0))
    assert result.iterations == 3 and not result.held
    assert -1.0 <= result.u[0] <= 1.0
    stuck = search_control(linear([[1.0]], np.array([0.0])), [0.0], desire=[5.0], band=[1e-9],
                           spec=spec(learning_rate=10.0), u_limits=(-1.0, 1.0))
    np.testing.assert_array_equal(stuck.u, [1.0])   # the best the actuator allows
    assert not stuck.held


def test_mimo_direction_is_the_mean_of_the_per_output_gradients():
    gain = np.array([[-16.0, -20.0], [20.0, -5.0]])  # (4.14) at u = 0
    seen = []

    def predict(u):
        seen.append(u.copy())
        return gain @ u, gain
    error = np.array([0.1, -0.2])
    search_control(predict, [0.0, 0.0], desire=error, band=[1e-9, 1e-9],
                   spec=spec(learning_rate=1e-3, max_iterations=1))
    mean_gradient = np.mean([-2 * error[i] * gain[i] for i in range(2)], axis=0)
    np.testing.assert_allclose(seen[1], -1e-3 * mean_gradient, rtol=1e-12)


def test_mimo_search_converges_on_a_coupled_model():
    gain = np.array([[-16.0, -20.0], [20.0, -5.0]])
    desire = np.array([0.3, -0.4])
    result = search_control(linear(gain, np.zeros(2)), [0.0, 0.0], desire=desire,
                            band=[1e-6, 1e-6], spec=spec(learning_rate=1e-3, rate_max=2e-3,
                                                         max_iterations=500))
    assert result.held
    np.testing.assert_allclose(gain @ result.u, desire, atol=1e-6)


def test_inequality_3_8_is_strict():
    assert inequality_holds(np.array([0.09]), np.array([0.1]))
    assert not inequality_holds(np.array([0.1]), np.array([0.1]))
    assert not inequality_holds(np.array([0.0, 0.2]), np.array([1.0, 0.1]))
    assert not inequality_holds(np.array([np.nan]), np.array([1.0]))


def test_input_map_moves_only_u_k():
    sources = ('y(k)', 'y(k-1)', '0.01*u(k)', 'u(k-1)', 'u(k)**2')
    exprs = [compile_expression(s) for s in sources]
    history = {'y': [0.5, 0.4], 'u': [7.0]}   # y(k), y(k-1); u(k-1)

    def sampler(kind, channel, lag, u_now):
        if kind == 'u' and lag == 0:
            return float(u_now[channel])
        return history[kind][lag - 1 if kind == 'u' else lag]
    m = InputMap(exprs, 1)
    m.begin(3, sampler)
    assert m.depends_on_u
    np.testing.assert_allclose(m.values(np.array([2.0])), [0.5, 0.4, 0.02, 7.0, 4.0])
    np.testing.assert_allclose(m.u_jacobian(np.array([2.0])), [[0], [0], [0.01], [0], [4.0]],
                               atol=1e-6)
    assert not InputMap(exprs[:2], 1).depends_on_u
