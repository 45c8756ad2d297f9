"""Page's two-sided CUSUM (``detector.type: tracking_cusum | residual_cusum``): a series worked
by hand, the behaviours it shares with the windowed detectors (sensor faults, held inputs, the
schedule, the forced alarm, the start step, the latched first alarm), and its theory: the delay
h / (delta - nu) of a large shift, and Siegmund's approximations of the mean run length with
and without a shift (Basseville & Nikiforov 1993, section 5.2)."""
import math

import numpy as np
import pytest
from fda_core.codes import MEASUREMENT_NON_FINITE, MEASUREMENT_OUT_OF_RANGE
from fda_diagnosis.detectors import CusumDetector, cusum_metric, cusum_step, make_detector


def _run(det, signal, *, reference=0.0):
    """Feed s(k) of a tracking detector: y_d = reference + s, y = reference."""
    return [det.update(k, [reference], [reference + s]) for k, s in enumerate(signal)]


def test_a_short_series_worked_by_hand():
    # nu = 0.5, h = 1.2, s(k):   0.2  0.9  1.0  -0.3  0.0  -2.0  -1.0  3.0  0.0  0.0  0.0
    # g+ = max(0, g+ + s - nu):  0    0.4  0.9   0.1  0     0     0    2.5  2.0  1.5  1.0
    # g- = max(0, g- - s - nu):  0    0    0     0    0     1.5   2.0  0    0    0    0
    # max(g+, g-) > 1.2 from k = 5 (g- of the negative shift); at k = 7 g- resets at 0 while
    # g+ takes over; the alarm ends at k = 10 once g+ has drained below h (by nu a step)
    det = make_detector(kind='tracking_cusum', window=1, threshold=1.2, evaluate_every=1,
                        drift=0.5)
    signal = [0.2, 0.9, 1.0, -0.3, 0.0, -2.0, -1.0, 3.0, 0.0, 0.0, 0.0]
    pluses, minuses, out = [], [], []
    for k, s in enumerate(signal):
        out.append(det.update(k, [0.0], [s]))
        pluses.append(float(det.g_plus[0]))
        minuses.append(float(det.g_minus[0]))
    np.testing.assert_allclose(pluses, [0, 0.4, 0.9, 0.1, 0, 0, 0, 2.5, 2.0, 1.5, 1.0],
                               atol=1e-12)
    np.testing.assert_allclose(minuses, [0, 0, 0, 0, 0, 1.5, 2.0, 0, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose([d.metric for d in out],
                               [0, 0.4, 0.9, 0.1, 0, 1.5, 2.0, 2.5, 2.0, 1.5, 1.0], atol=1e-12)
    assert [d.alarm for d in out] == [False] * 5 + [True] * 5 + [False]
    assert [d.first_alarm_step for d in out] == [-1] * 5 + [5] * 6   # latched
    # what FaultStatus carries: s(k) and its (3.57) term
    assert out[5].signal == (-2.0,) and out[5].error == 4.0


def test_the_signs_of_3_57_and_6_1():
    # tracking: s = y_d - y (a plant below its reference raises g+); residual: s = y - ny (a
    # failure adding to y raises g+)
    tracking = make_detector(kind='tracking_cusum', window=1, threshold=1.0, evaluate_every=1)
    residual = make_detector(kind='residual_cusum', window=1, threshold=1.0, evaluate_every=1)
    tracking.update(0, [0.0], [0.25])
    residual.update(0, [0.25], [0.0])
    assert tracking.g_plus[0] == residual.g_plus[0] == 0.25
    assert tracking.g_minus[0] == residual.g_minus[0] == 0.0


def test_mimo_one_statistic_per_output_alarm_on_any():
    det = make_detector(kind='tracking_cusum', window=1, threshold=1.2, evaluate_every=1,
                        drift=0.1)
    out = [det.update(k, [0.0, 0.0], [0.05, -0.6]) for k in range(3)]
    # output 1 stays at 0 (|s| < nu); output 2: g- = 0.5, 1.0, 1.5
    np.testing.assert_allclose(det.g_plus, [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(det.g_minus, [0.0, 1.5], atol=1e-12)
    np.testing.assert_allclose([d.metric for d in out], [0.5, 1.0, 1.5], atol=1e-12)
    assert [d.alarm for d in out] == [False, False, True]


def test_sensor_faults_are_held_not_accumulated():
    det = make_detector(kind='tracking_cusum', window=1, threshold=1.0, evaluate_every=1,
                        drift=0.0, output_range=(-5.0, 5.0))
    ys = [0.0, math.nan, 9.0, math.inf, 0.0]        # y_d = 0.6 throughout
    out = [det.update(k, [y], [0.6]) for k, y in enumerate(ys)]
    # only samples 0 and 4 enter: g+ = 0.6, then 1.2; the bad ones hold 0.6 and no alarm
    np.testing.assert_allclose([d.metric for d in out], [0.6, 0.6, 0.6, 0.6, 1.2], atol=1e-12)
    assert [d.alarm for d in out] == [False] * 4 + [True]
    assert [d.measurement for d in out][1:4] == [MEASUREMENT_NON_FINITE,
                                                 MEASUREMENT_OUT_OF_RANGE,
                                                 MEASUREMENT_NON_FINITE]
    assert out[-1].sensor_fault_steps == 3 and out[2].signal == ()


def test_without_a_sensor_range_a_non_finite_output_raises_the_alarm_for_good():
    det = make_detector(kind='residual_cusum', window=1, threshold=1.0, evaluate_every=1,
                        drift=0.5)
    out = [det.update(k, [y], [0.0]) for k, y in enumerate([0.0, math.nan, -math.inf, 0.0])]
    assert [d.alarm for d in out] == [False, True, True, True]
    assert out[-1].metric == math.inf


@pytest.mark.parametrize('kind,alarms', [('tracking_cusum', False), ('residual_cusum', True)])
def test_a_sample_of_a_held_input_is_left_out_of_the_tracking_statistic(kind, alarms):
    # as for (3.57): y(3) came from a held input; the tracking CUSUM leaves its error of 1.0
    # out, the residual one keeps it (g+ = 1.0 - 0.2 = 0.8 > 0.5)
    det = make_detector(kind=kind, window=1, threshold=0.5, evaluate_every=1, drift=0.2)
    held = [False, False, False, True, False]
    out = [det.update(k, [1.0 if k == 3 else 0.0], [0.0], input_held=h)
           for k, h in enumerate(held)]
    assert out[3].alarm is alarms and out[4].alarm is alarms
    assert out[3].sensor_fault_steps == 0


def test_the_schedule_start_step_and_forced_alarm():
    # window 2, every 3: decisions at the 2nd, 5th, 8th taken sample; the statistic takes
    # every sample from start_step 2 on (steps 0, 1 are not accumulated: s = 5 there)
    det = make_detector(kind='tracking_cusum', window=2, threshold=1.0, evaluate_every=3,
                        drift=0.0, start_step=2, forced_alarm_step=4)
    signal = [5.0, 5.0, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3]
    out = _run(det, signal)
    # taken samples are steps 2..9; decisions at steps 3 (g = 0.6), 6 (1.5), 9 (2.4)
    assert math.isnan(out[2].metric)
    np.testing.assert_allclose([d.metric for d in out[3:]],
                               [0.6, 0.6, 0.6, 1.5, 1.5, 1.5, 2.4], atol=1e-12)
    # the forced alarm at 4 holds until the next decision (6), which alarms on its own
    assert [d.alarm for d in out] == [False] * 4 + [True, True, True, True, True, True]
    assert out[-1].first_alarm_step == 4


def test_bad_parameters():
    for kwargs in (dict(threshold=1.0, drift=-0.1), dict(threshold=0.0, drift=0.1),
                   dict(threshold=1.0, drift=math.inf), dict(threshold=1.0, drift=0.0,
                                                             window=0)):
        with pytest.raises(ValueError):
            CusumDetector(**kwargs)


# -- theory -----------------------------------------------------------------------------------

def test_delay_of_a_large_shift_is_h_over_shift_minus_drift():
    # a shift delta = 1 at step T = 50 in white noise of std 0.01 << delta - nu: g+ grows by
    # about delta - nu = 0.5 a sample, so it crosses h = 5.25 after h / (delta - nu) = 10.5
    # samples: the alarm comes with the 11th shifted sample, step T + 10; before T the drift
    # nu = 0.5 (50 standard deviations) keeps both statistics at 0
    h, nu, delta, T = 5.25, 0.5, 1.0, 50
    for seed in range(5):
        rng = np.random.default_rng(seed)
        s = 0.01 * rng.standard_normal(120) + np.where(np.arange(120) >= T, delta, 0.0)
        det = make_detector(kind='tracking_cusum', window=1, threshold=h, evaluate_every=1,
                            drift=nu)
        out = _run(det, s)
        assert not any(d.alarm for d in out[:T])
        delay = out[-1].first_alarm_step - T
        assert abs(delay - h / (delta - nu)) <= 1.0, (seed, delay)


def _siegmund(mean: float, h: float) -> float:
    """Siegmund's approximation of a one-sided CUSUM's mean run length for unit-variance
    increments of mean ``mean`` (shift minus drift): (e^{-2 m b} + 2 m b - 1) / (2 m^2) with
    b = h + 1.166 (Basseville & Nikiforov 1993, (5.2.44))."""
    b = h + 1.166
    return (math.exp(-2 * mean * b) + 2 * mean * b - 1) / (2 * mean * mean)


def test_mean_run_lengths_on_white_noise_with_and_without_a_shift():
    # unit white noise, nu = 0.5, h = 4: the two sides alarm independently, 1/ARL adds:
    # without a shift ARL0 = 338.1 / 2 = 169 samples between false alarms; a shift of 1 (two
    # nu) is found after ARL1 = 8.34 samples. Both measured over independent runs, by the
    # recursion both of the detector's forms call (cusum_step) over 4000 runs at once
    nu, h = 0.5, 4.0
    arl0 = 1 / (1 / _siegmund(-nu, h) + 1 / _siegmund(-nu, h))
    arl1 = 1 / (1 / _siegmund(1.0 - nu, h) + 1 / _siegmund(-1.0 - nu, h))
    assert 165 < arl0 < 173 and 8.2 < arl1 < 8.5
    rng = np.random.default_rng(0)
    for shift, want in ((0.0, arl0), (1.0, arl1)):
        n = 4000
        g_plus = g_minus = np.zeros((n, 1))
        length = np.zeros(n, dtype=np.int64)
        for k in range(1, 5000):
            g_plus, g_minus = cusum_step(g_plus, g_minus,
                                         shift + rng.standard_normal((n, 1)), nu)
            hit = (length == 0) & (cusum_metric(g_plus, g_minus) > h)
            length[hit] = k
            if length.all():
                break
        assert length.all()
        # standard errors: 2.7 (1.6 %) and 0.05 (0.6 %); Siegmund's approximation is within a
        # few per cent here
        assert abs(length.mean() / want - 1) < 0.08, (shift, length.mean(), want)
    # the scalar detector on the shifted case, 300 runs: the same mean delay
    delays = []
    for _ in range(300):
        det = make_detector(kind='tracking_cusum', window=1, threshold=h, evaluate_every=1,
                            drift=nu)
        k = 0
        while not det.update(k, [0.0], [1.0 + rng.standard_normal()]).alarm:
            k += 1
        delays.append(k + 1)
    assert abs(np.mean(delays) / arl1 - 1) < 0.12
