"""The emergency monitor (Fig. 3.2), step by step, against counts worked out by hand."""
import math

import numpy as np
import pytest
from fda_regulator.emergency import EmergencyMonitor


def monitor(**kw):
    settings = dict(surface_bound=5.0, saturation_steps=3, u_limits=(-1.0, 1.0))
    settings.update(kw)
    return EmergencyMonitor(**settings)


INSIDE, AT_LIMIT, BEYOND = np.array([0.5]), np.array([1.0]), np.array([-3.0])


def test_trips_after_exactly_saturation_steps_saturated_steps_and_not_before():
    m = monitor()
    # steps 10, 11 at the limit: runs of 1 and 2 < 3, no emergency yet
    for k in (10, 11):
        assert m.update(k, [0.0], AT_LIMIT) == ''
        assert not m.active and m.step == -1
    assert m.update(12, [0.0], BEYOND) == 'actuator at its limit for 3 steps at step 12'
    assert m.active and m.step == 12 and m.saturated_run == 3


def test_a_step_inside_the_limits_starts_the_run_over():
    m = monitor()
    for k, u in enumerate([AT_LIMIT, AT_LIMIT, INSIDE, AT_LIMIT, AT_LIMIT]):
        assert m.update(k, [0.0], u) == ''
    assert m.saturated_run == 2      # steps 3 and 4
    assert m.update(5, [0.0], AT_LIMIT).endswith('for 3 steps at step 5')


def test_any_input_at_a_limit_counts_and_nan_counts_as_beyond():
    m = monitor(saturation_steps=2)
    m.update(0, [0.0], np.array([0.0, -1.0]))
    assert m.saturated_run == 1
    assert m.update(1, [0.0], np.array([math.nan, 0.0])) == (
        'actuator at its limit for 2 steps at step 1')


def test_the_surface_bound_is_inclusive_and_nan_is_beyond_it():
    m = monitor()
    assert m.update(0, [5.0, -5.0], INSIDE) == ''      # |S| = 5 is within the bound
    assert m.update(1, [0.0, -5.5], INSIDE) == '|S| exceeded 5 at step 1'
    m = monitor()
    assert m.update(4, [math.nan], INSIDE) == '|S| exceeded 5 at step 4'


def test_divergence_of_the_estimator_is_an_emergency():
    m = monitor()
    assert m.update(8, [0.0], INSIDE, diverged_step=-1) == ''
    assert m.update(9, [0.0], INSIDE, diverged_step=7) == 'estimator diverged at step 7'
    assert m.step == 9


def test_of_several_signs_the_reason_names_the_surface_first_then_saturation():
    m = monitor(saturation_steps=1)
    assert m.update(3, [9.0], AT_LIMIT, diverged_step=1).startswith('|S| exceeded')
    m = monitor(saturation_steps=1)
    assert m.update(3, [0.0], AT_LIMIT, diverged_step=1).startswith('actuator at its limit')


@pytest.mark.parametrize('later', [([99.0], INSIDE, -1), ([0.0], AT_LIMIT, 5)])
def test_the_first_emergency_stays_latched(later):
    m = monitor()
    m.update(2, [6.0], INSIDE)
    surface, u, diverged = later
    for k in range(3, 7):
        assert m.update(k, surface, u, diverged_step=diverged) == '|S| exceeded 5 at step 2'
    assert m.step == 2
    # the saturation run goes on counting behind the latch
    assert m.saturated_run == (4 if u is AT_LIMIT else 0)
