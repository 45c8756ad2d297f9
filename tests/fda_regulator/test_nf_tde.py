"""Law 'nf_tde': NF plus the filtered time-delay estimate of what NF misses
(fda_regulator.disturbance.ResidualCorrection, (D.3)-(D.4)).

Rule: every expected value comes from a hand calculation or the theory (the Riccati recursion
of the Kalman filter, the sample variance, the algebra of (D.3)-(D.4)), or from an independent
run of another law; never from an earlier output of this law. No assertion depends on the
last bits of a float."""
import math
import pathlib

import numpy as np
import pytest
from fda_bringup.scenario import load_scenario
from fda_bringup.simulate import simulate
from fda_regulator.disturbance import (ChangeWeight, NoiseVariance, ResidualCorrection,
                                       local_level_gain)
from numpy.testing import assert_allclose

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / 'scenarios'


def kalman_steady_gain(q, r, steps=20_000):
    """The Kalman gain of the local-level model after iterating the Riccati recursion of the
    prior variance, P <- P - P^2 / (P + r) + q, from P = 1: the theory's steady state."""
    p = 1.0
    for _ in range(steps):
        p = p - p * p / (p + r) + q
    return p / (p + r)


@pytest.mark.parametrize('q, r', [(1e-4, 2e-3), (1e-4, 4e-4), (1e-2, 1e-4), (1e-6, 1.0)])
def test_gain_is_the_kalman_steady_state(q, r):
    assert local_level_gain(q, r) == pytest.approx(kalman_steady_gain(q, r), rel=1e-9)


def test_gain_limits():
    # no noise: the identity filter (the raw time-delay estimate); nothing to track: frozen;
    # small q / r: K ~ sqrt(q / r) (P ~ sqrt(q r))
    assert local_level_gain(1e-4, 0.0) == 1.0
    assert local_level_gain(0.0, 1e-3) == 0.0
    assert local_level_gain(1e-10, 1.0) == pytest.approx(1e-5, rel=1e-4)


def test_noise_variance_is_the_variance_of_gaussian_noise_and_robust():
    # (1.4826 MAD)^2 estimates sigma^2 of Gaussian noise: 5000 samples, sigma = 0.02 and 0.05;
    # the MAD's relative standard error is 1.167 / sqrt(n) = 1.65 %, 3.3 % on the variance,
    # so 15 % is > 4 standard errors. Five samples of a failure (0.8) before the alarm do
    # not move it by more than that either (the sample variance would, ~5-fold at 0.02).
    rng = np.random.default_rng(0)
    samples = rng.normal(0.3, [0.02, 0.05], size=(5000, 2))
    noise = NoiseVariance(2, memory=5000)
    for row in samples:
        noise.add(row)
    noise.add([math.nan, 0.0])   # a non-finite residual is skipped
    assert noise.count == 5000
    np.testing.assert_allclose(noise.variance, [0.02 ** 2, 0.05 ** 2], rtol=0.15)
    for _ in range(5):
        noise.add([0.8, 0.8])
    np.testing.assert_allclose(noise.variance, [0.02 ** 2, 0.05 ** 2], rtol=0.15)
    exact = NoiseVariance(1)
    for _ in range(30):
        exact.add([0.0])
    exact.add([0.5])   # noise-free: the one faulty residual before the alarm
    assert exact.variance.tolist() == [0.0]


def test_an_early_alarm_keeps_calibrating_until_min_samples():
    # an alarm at the 4th residual: the estimate goes on over the next residuals until 20
    corr = ResidualCorrection(1, change_variance=1e-4, min_samples=20)
    rng = np.random.default_rng(1)
    for _ in range(4):
        corr.calibrate([rng.normal(0.0, 0.05)])
    corr.start()
    for _ in range(16):
        corr.calibrate([rng.normal(0.0, 0.05)])
    frozen = corr.gain.copy()
    corr.calibrate([100.0])   # the 21st: not taken
    assert corr.gain.tolist() == frozen.tolist()
    assert corr.noisy and 0.0 < frozen[0] < 0.62


def test_noise_free_correction_is_the_exact_residual_of_nf():
    # residuals of a healthy, noise-free loop are exactly 0: r = 0, K = 1, and
    # c(k) = rho(k) - NF_prev(k) sample by sample
    corr = ResidualCorrection(1, change_variance=1e-4)
    for _ in range(50):
        corr.calibrate([0.0])
    corr.start()
    assert corr.gain.tolist() == [1.0] and not corr.noisy
    for rho, nf in ((0.3, 0.1), (0.5, 0.45), (-0.2, 0.7)):
        corr.update([rho], [nf])
        assert corr.estimate[0] == pytest.approx(rho - nf, abs=1e-15)


def test_constant_failure_is_cancelled_exactly_whatever_nf_holds():
    # d = 0.4 constant, NF stuck at 0.1: by (D.3) d_hat = NF + c = 0.1 + (0.4 - 0.1) = d,
    # also with a filtering gain; the first step with NF after
    # steps of the time-delay estimate alone starts c at rho - NF_prev (no double count)
    corr = ResidualCorrection(1, change_variance=1e-4, noise_variance=1e-3)
    corr.start()
    k = local_level_gain(1e-4, 1e-3)
    assert corr.noisy and corr.gain[0] == pytest.approx(k)
    c = 0.0
    for _ in range(5):   # NF warming up: the filtered TDE, c <- c + K (0.4 - c)
        c += k * (0.4 - c)
        assert corr.update([0.4])[0] == pytest.approx(c, abs=1e-12)
    for _ in range(3):   # d_hat = NF(k+1) + s = d while NF holds its value
        shift = corr.update([0.4], [0.1], [0.1])
        assert 0.1 + shift[0] == pytest.approx(0.4, abs=1e-12)


def test_noise_free_weighted_change():
    # (D.5) noise-free (K = 1): d_hat = NF(k+1) + c - (1 - w) x = rho + w x, x the change
    # NF predicts; w = 0 before any evidence (the time-delay estimate rho itself), w = 1 once
    # the residual's changes followed NF's predictions exactly
    corr = ResidualCorrection(1)
    corr.start()
    rho, nf_prev = 0.0, 0.0
    for step, nf_next in enumerate((0.1, 0.25, 0.45, 0.7)):
        shift = corr.update([rho], [nf_prev], [nf_next])[0]
        w = 0.0 if step == 0 else 1.0
        assert nf_next + shift == pytest.approx(rho + w * (nf_next - nf_prev), abs=1e-12)
        rho, nf_prev = rho + (nf_next - nf_prev), nf_next   # the change came true


def test_relative_change_variance_gives_a_fixed_gain_under_noise():
    # q = r / 10: P / r = (0.1 + sqrt(0.01 + 0.4)) / 2, K = P / (P + r) ~ 0.27 for any r > 0
    p = (0.1 + math.sqrt(0.41)) / 2.0
    for r in (1e-6, 4e-4, 16.0):
        corr = ResidualCorrection(1, noise_variance=r)
        corr.start()
        assert corr.gain[0] == pytest.approx(p / (p + 1.0), rel=1e-9) and corr.noisy
    quiet = ResidualCorrection(1, noise_variance=0.0)
    quiet.start()
    assert quiet.gain[0] == 1.0 and not quiet.noisy


def test_filter_step_response():
    # z jumps from 0 to 1: c(n) = 1 - (1 - K)^n, the first-order filter with beta = 1 - K
    corr = ResidualCorrection(1, change_variance=1e-4, noise_variance=4e-4)
    corr.start()
    k = local_level_gain(1e-4, 4e-4)
    for n in range(1, 20):
        corr.update([1.0])
        assert corr.estimate[0] == pytest.approx(1.0 - (1.0 - k) ** n, abs=1e-12)


def test_without_nf_the_level_is_the_adrc_observer():
    # (D.4) at w = 0: order 2, p_o = 0.5, so l1 = 1 - 2p = 0, l2 = (1 - p)^2 = 0.25; from
    # x_hat = 0 on rho = 1: e = 1, D = 0, d = 0.25; e = 1, D = 0.25, d = 0.5;
    # e = 0.75, D = 0.5, d = 0.6875; e = 0.5, D = 0.6875, d = 0.8125
    corr = ResidualCorrection(1, observer_pole=0.5)
    corr.start()
    assert not corr.noisy
    levels = [corr.update([1.0])[0] for _ in range(4)]
    assert_allclose(levels, [0.0, 0.25, 0.5, 0.6875], rtol=0, atol=1e-15)
    # NF drives with its change taken whole (w = 1): this step still at p_o (e = 0.3125,
    # D = 0.8125, d = 0.890625), then p = 0, deadbeat: e = 0.1875, D = d = 1.078125;
    # e = -0.078125, D = 1 = rho. c = D - NF_prev
    shifts = [corr.update([1.0], [0.25])[0] for _ in range(3)]
    assert_allclose(shifts, [0.8125 - 0.25, 1.078125 - 0.25, 1.0 - 0.25], rtol=0, atol=1e-15)


@pytest.mark.parametrize('std, noisy', [(1e-4, False), (1e-2, True)])
def test_a_residual_variance_below_the_floor_is_not_noise(std, noisy):
    # floor 1e-6: a residual of std 1e-4 (variance 1e-8) is rounding, K = 1; std 1e-2
    # (1e-4) is noise, K < 1
    rng = np.random.default_rng(0)
    corr = ResidualCorrection(1, noise_floor=1e-6)
    for x in rng.normal(0.0, std, 200):
        corr.calibrate([x])
    corr.start()
    assert corr.noisy == noisy
    assert (corr.noise_variance[0] == 0.0) == (not noisy)
    assert (corr.gain[0] == 1.0) == (not noisy)


@pytest.mark.parametrize('ratio, expected', [(1.0, 1.0), (0.5, 0.5), (0.0, 0.0),
                                             (-1.0, 0.0), (3.0, 1.0)])
def test_change_weight_is_the_clipped_slope_of_the_change_on_its_prediction(ratio, expected):
    # rho(k+1) - rho(k) = ratio * x(k) on every step: the least-squares slope is ratio,
    # whatever the forgetting; clipped to [0, 1]. ratio 0: a false alarm, nothing changes
    weight = ChangeWeight(1, memory=0.9)
    predictions = [0.2, -0.1, 0.3, 0.05, -0.4]
    assert weight.update([0.0], [predictions[0]])[0] == 0.0   # no evidence yet
    rho = 0.0
    for previous, following in zip(predictions, predictions[1:] + [None]):
        rho += ratio * previous
        w = weight.update([rho], None if following is None else [following])
    assert w[0] == pytest.approx(expected, abs=1e-12)


def run(name, law, **overrides):
    s = load_scenario(SCENARIOS / f'{name}.yaml',
                      overrides={'regulator.law': law, 'seed': 0, **overrides})
    with np.errstate(all='ignore'):
        out = simulate(s)
    first = min(f.onset for f in s.failures)
    ok = bool(np.all(np.abs(out['y']) < s.plant.output_limit))
    err = (out['y_desired'] - out['y'])[first + 1:]
    return ok, math.sqrt(float(np.mean(np.sum(err ** 2, axis=1)))) if ok else math.inf


def test_case_1_bounded_and_below_the_time_delay_estimate():
    # s4_1_1_1: noise-free, NF's predicted change removes most of TDE's one-step lag
    # (measured 0.0026 against TDE's 0.0094); the bound here leaves > 1.5x room
    ok, rms = run('s4_1_1_1_abrupt', 'nf_tde', steps=600)
    ok_tde, rms_tde = run('s4_1_1_1_abrupt', 'tde', steps=600)
    assert ok and ok_tde
    assert rms < 0.5 * rms_tde


def test_case_4_bounded_where_the_time_delay_estimate_is_not():
    # s4_4_1 (4.13): f1 = c(k) y cos u with c(k) growing past 1; NF carries the dependence
    # on u(k) inside the search, the correction is constant in u
    ok, rms = run('s4_4_1_abrupt', 'nf_tde')
    ok_tde, _ = run('s4_4_1_abrupt', 'tde')
    assert ok and not ok_tde
    assert rms < 0.1   # measured 0.030
