import math

import numpy as np
import pytest
from fda_diagnosis.detectors import TrackingMseDetector, make_detector


def test_psi_of_3_57_over_a_sliding_window():
    det = TrackingMseDetector(window=3, threshold=0.5)
    errors = [0.0, 1.0, 0.0, 0.0, 0.0, 2.0]
    decisions = [det.update(k, [0.0], [e]) for k, e in enumerate(errors)]
    assert math.isnan(decisions[0].metric) and math.isnan(decisions[1].metric)
    np.testing.assert_allclose([d.metric for d in decisions[2:]],
                               [1 / 3, 1 / 3, 0.0, 4 / 3], rtol=1e-15)
    assert [d.alarm for d in decisions] == [False] * 5 + [True]
    assert decisions[-1].first_alarm_step == 5


def test_first_alarm_latches():
    det = TrackingMseDetector(window=1, threshold=0.1)
    det.update(0, [0.0], [1.0])
    d = det.update(1, [0.0], [0.0])
    assert not d.alarm and d.first_alarm_step == 0


def test_every_omega_steps_as_in_6_1():
    det = TrackingMseDetector(window=2, threshold=0.1, evaluate_every=2)
    out = [det.update(k, [0.0], [e]) for k, e in enumerate([0, 0, 0, 1, 0, 0])]
    # evaluated at k = 1, 3, 5; held in between
    assert [d.alarm for d in out] == [False, False, False, True, True, False]
    assert out[2].metric == 0.0 and out[4].metric == 0.5


def test_non_finite_output_raises_the_alarm():
    det = TrackingMseDetector(window=1, threshold=1.0)
    assert det.update(0, [float('nan')], [0.0]).alarm


@pytest.mark.parametrize('kwargs', [dict(window=0, threshold=1.0),
                                    dict(window=1, threshold=0.0),
                                    dict(window=1, threshold=1.0, evaluate_every=0)])
def test_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        TrackingMseDetector(**kwargs)


def test_forced_false_alarm_of_4_1_4():
    det = TrackingMseDetector(window=2, threshold=1.0, forced_alarm_step=3)
    out = [det.update(k, [0.0], [0.0]) for k in range(6)]
    assert [d.alarm for d in out] == [False, False, False, True, False, False]
    assert out[-1].first_alarm_step == 3


@pytest.mark.parametrize('kind', ['tracking_abs', 'residual_abs'])
def test_chapter_5_absolute_value_instead_of_the_square(kind):
    det = make_detector(kind=kind, window=5, threshold=100.0, evaluate_every=1)
    errors = [0.0, 30.0, -60.0, 90.0, -120.0, 500.0]     # rpm
    metrics = [det.update(k, [1200.0 - e], [1200.0]).metric for k, e in enumerate(errors)]
    assert np.isnan(metrics[3])
    np.testing.assert_allclose(metrics[4:], [60.0, 160.0], rtol=1e-12)   # mean |e|, not e^2
    assert det.update(6, [1200.0], [1200.0]).first_alarm_step == 5


@pytest.mark.parametrize('kind,alarms', [('tracking_mse', False), ('residual_mse', True)])
def test_a_sample_of_a_held_input_is_left_out_of_the_tracking_window(kind, alarms):
    # Real time: y(3) came from u(1) held over a missed deadline. Its tracking error (1.0 here)
    # is the schedule's, not a failure's: (3.57) leaves it out and holds its last decision (by
    # hand: at k = 4 the window holds y(2) and y(4): Psi = 0). (6.1)'s ny(3) is predicted from
    # the held input, so a residual of 1.0 is the plant's and counts: Psi = 1/2 > 0.1 at 3, 4.
    det = make_detector(kind=kind, window=2, threshold=0.1, evaluate_every=1)
    held = [False, False, False, True, False]
    out = [det.update(k, [1.0 if k == 3 else 0.0], [0.0], input_held=h)
           for k, h in enumerate(held)]
    assert out[3].alarm is alarms and out[3].measurement == 0 and out[3].sensor_fault_steps == 0
    assert out[4].alarm is alarms
