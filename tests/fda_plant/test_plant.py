import math

import numpy as np
import pytest
from fda_core.expr import compile_expression
from fda_plant.loop import PlantLoop
from fda_core.models import ExpressionModel, NarmaPlant
from fda_plant.plant import Failure, SimulatedPlant
from fda_plant.profiles import FailureProfile
from fda_plant.reference import filtered_reference

DT, C, K1, M = 0.01, 5.0, 100.0, 1.0


def narma_by_hand(y0, y1, u):
    # (4.1) written out
    return y0 - DT / M * (C * y0 ** 3 + K1 * y1) + DT / M * u


def test_narma_step_matches_hand_computation():
    plant = SimulatedPlant(model=NarmaPlant(), y_initial=[0.3, 0.1])
    y1 = plant.step([2.0])
    np.testing.assert_allclose(y1, [narma_by_hand(0.3, 0.1, 2.0)], rtol=0, atol=1e-15)
    y2 = plant.step([-1.0])
    np.testing.assert_allclose(y2, [narma_by_hand(y1[0], 0.3, -1.0)], rtol=0, atol=1e-15)
    assert plant.k == 2


def test_failure_4_2_adds_after_onset_only():
    f = Failure('f1', FailureProfile('abrupt', 2), compile_expression('0.5*sin(y(k)*y(k-1))'))
    plant = SimulatedPlant(model=NarmaPlant(), failures=[f], y_initial=[0.3, 0.1])
    ys = [0.3, 0.1]
    for k in range(4):
        expected = narma_by_hand(ys[0], ys[1], 1.0)
        if k >= 2:  # beta(k - T) = U(k - T), U(0) = 1
            expected += 0.5 * math.sin(ys[0] * ys[1])
        got = plant.step([1.0])[0]
        assert got == pytest.approx(expected, abs=1e-15)
        assert plant.last_failure_output[0] == pytest.approx(expected - narma_by_hand(
            ys[0], ys[1], 1.0), abs=1e-15)
        ys = [got, ys[0]]


def test_multiple_failures_sum_4_5():
    fs = [Failure('a', FailureProfile('abrupt', 0), compile_expression('0.1')),
          Failure('b', FailureProfile('abrupt', 1), compile_expression('0.2*k'))]
    plant = SimulatedPlant(model=NarmaPlant(), failures=fs)
    assert plant.step([0.0])[0] == pytest.approx(0.1)
    np.testing.assert_allclose(plant.last_failure_output, [0.1])
    plant.step([0.0])
    np.testing.assert_allclose(plant.last_failure_output, [0.1 + 0.2 * 1])


@pytest.mark.parametrize('kind, k, expected', [
    ('abrupt', 99, 0.0), ('abrupt', 100, 1.0), ('abrupt', 5000, 1.0),
    ('incipient', 99, 0.0), ('incipient', 100, 0.0),
    ('incipient', 120, 1 - math.exp(-0.05 * 20)), ('incipient', 10_000, 1.0),
])
def test_profiles(kind, k, expected):
    assert FailureProfile(kind, 100, 0.05)(k) == pytest.approx(expected, abs=1e-12)


def test_unknown_profile_is_rejected():
    with pytest.raises(ValueError, match='unknown profile'):
        FailureProfile('sudden', 1)


def test_noise_is_seeded_and_measurement_only():
    a = SimulatedPlant(model=NarmaPlant(), noise_std=0.02, seed=7)
    b = SimulatedPlant(model=NarmaPlant(), noise_std=0.02, seed=7)
    c = SimulatedPlant(model=NarmaPlant(), noise_std=0.02, seed=8)
    ma = [a.measure()[0] for _ in range(200)]
    assert ma == [b.measure()[0] for _ in range(200)]
    assert ma != [c.measure()[0] for _ in range(200)]
    assert np.std(ma) == pytest.approx(0.02, rel=0.2)
    # the state is untouched by measurement noise: same commands, same true outputs
    clean = SimulatedPlant(model=NarmaPlant(), seed=7)
    for u in (1.0, -2.0, 0.5):
        np.testing.assert_array_equal(a.step([u]), clean.step([u]))


def test_actuator_limits_and_non_finite_commands():
    plant = SimulatedPlant(model=NarmaPlant(), u_limits=(-1.0, 1.0))
    np.testing.assert_array_equal(plant.clip([5.0]), [1.0])
    np.testing.assert_array_equal(plant.clip([float('nan')]), [0.0])
    np.testing.assert_array_equal(plant.clip([-float('inf')]), [0.0])


def test_diverging_plant_stays_finite_and_is_counted():
    f = Failure('f2', FailureProfile('abrupt', 0), compile_expression('5*y(k)*y(k-1)'))
    plant = SimulatedPlant(model=NarmaPlant(), failures=[f], y_initial=[1.0, 1.0],
                           state_limit=1e3)
    for _ in range(50):
        y = plant.step([0.0])
    assert np.all(np.isfinite(y)) and abs(y[0]) <= 1e3
    assert plant.state_clipped > 0


def test_reference_model_of_4_1_1():
    r = compile_expression('0.2*sin(k*pi/100)', allow_signals=False)
    yd = filtered_reference(r, (0.6, 0.2), steps=5)
    expected = [0.0]
    hist = [0.0, 0.0]
    for k in range(6):
        nxt = 0.6 * hist[0] + 0.2 * hist[1] + 0.2 * math.sin(k * math.pi / 100)
        expected.append(nxt)
        hist = [nxt, hist[0]]
    np.testing.assert_allclose(yd, expected, rtol=0, atol=1e-15)
    assert yd.shape == (7,)


class TestPlantLoop:
    def make(self, realtime):
        return PlantLoop(SimulatedPlant(model=NarmaPlant()), steps=3, realtime=realtime)

    def test_lockstep_advances_only_on_the_current_step(self):
        loop = self.make(False)
        assert loop.last_sample.step == 0 and loop.last_sample.command_step == -1
        assert loop.on_command(1, [1.0]) is None and loop.stale_commands == 1
        s = loop.on_command(0, [1.0])
        assert s.step == 1 and s.command_step == 0 and s.u_applied.tolist() == [1.0]
        assert loop.on_command(0, [1.0]) is None  # duplicate
        loop.on_command(1, [0.0])
        s = loop.on_command(2, [0.0])
        assert s.final and loop.done
        assert loop.on_command(3, [0.0]) is None

    def test_realtime_holds_and_counts_a_late_command(self):
        loop = self.make(True)
        assert loop.on_command(0, [2.0]) is None  # stored until the tick
        s = loop.on_tick()
        assert s.command_step == 0 and s.u_applied.tolist() == [2.0]
        s = loop.on_tick()  # no command for step 1: hold u = 2 and count
        assert s.command_step == -1 and s.u_applied.tolist() == [2.0]
        assert s.deadline_misses == 1
        loop.on_command(1, [5.0])  # late: step 1 is gone
        assert loop.stale_commands == 1


def test_case3_plant_4_12_with_failures_matches_hand_computation():
    model = ExpressionModel(equations=(compile_expression(
        '0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 20*u(k)'),), n_inputs=1)
    f1 = Failure('f1', FailureProfile('abrupt', 1), compile_expression('0.05*k/20*cos(y(k))'))
    f2 = Failure('f2', FailureProfile('incipient', 2, 0.05, origin=0),
                 compile_expression('0.6*sqrt(abs(y(k)*y(k-1)))'))
    plant = SimulatedPlant(model=model, failures=[f1, f2], y_initial=[0.2, -0.1])
    y, y1 = 0.2, -0.1
    for k, u in enumerate([0.1, -0.2, 0.3, 0.05]):
        expected = 0.3 * y + 0.6 * y1 + u ** 2 - 20 * u
        if k >= 1:
            expected += 0.05 * k / 20 * math.cos(y)
        if k >= 2:  # (1 - exp(-0.05 (k - origin))) U(k - T)
            expected += (1 - math.exp(-0.05 * k)) * 0.6 * math.sqrt(abs(y * y1))
        got = plant.step([u])
        np.testing.assert_allclose(got, [expected], rtol=0, atol=1e-14)
        y, y1 = expected, y


def test_mimo_plant_4_14_matches_hand_computation():
    model = ExpressionModel(equations=(
        compile_expression('y1(k)/(1 + y2(k)**2) + u1(k)**2 + u2(k)**2 - 16*u1(k) - 20*u2(k)'),
        compile_expression('y1(k)*y2(k)/(1 + y2(k)**2) + u1(k)*u2(k) + 20*u1(k) - 5*u2(k)')),
        n_inputs=2)
    assert (model.n_outputs, model.n_inputs, model.controlled_outputs) == (2, 2, (0, 1))
    f20 = Failure('f20', FailureProfile('abrupt', 0), compile_expression('0.1*y1(k)*y2(k)'),
                  channel=1)
    plant = SimulatedPlant(model=model, failures=[f20], y_initial=[[0.3, -0.2]])
    y1, y2, u1, u2 = 0.3, -0.2, 0.1, -0.05
    got = plant.step([u1, u2])
    expected = [y1 / (1 + y2 ** 2) + u1 ** 2 + u2 ** 2 - 16 * u1 - 20 * u2,
                y1 * y2 / (1 + y2 ** 2) + u1 * u2 + 20 * u1 - 5 * u2 + 0.1 * y1 * y2]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(plant.last_failure_output, [0.0, 0.1 * y1 * y2], atol=1e-15)


def test_expression_plant_outside_its_domain_is_held_finite():
    model = ExpressionModel(equations=(compile_expression('log(y(k)) + u(k)'),), n_inputs=1)
    plant = SimulatedPlant(model=model, y_initial=[-1.0], state_limit=100.0)
    assert np.all(np.isfinite(plant.step([0.0])))
    assert plant.state_clipped == 1


def test_noise_bursts_touch_only_their_steps():
    plant = SimulatedPlant(model=NarmaPlant(), noise_bursts=[(2, 3, 0.3)], seed=5)
    measured = []
    for k in range(6):
        measured.append(plant.measure()[0] - plant.y[0])
        plant.step([0.0])
    assert measured[0] == measured[1] == measured[4] == measured[5] == 0.0
    assert 0 < abs(measured[2]) <= 0.3 and 0 < abs(measured[3]) <= 0.3
