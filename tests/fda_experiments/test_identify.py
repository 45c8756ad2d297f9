"""Off-line identification of the motor's nominal model (fda_experiments.identify, chapter V)."""
import math

import numpy as np
import pytest
import yaml
from fda_experiments.identify import (excitation, fit_first_order, fit_first_order_trimmed, main,
                                      noise_std_estimate, residual_threshold, tracking_threshold,
                                      write_params)
from fda_plant.motor import RPM, DcMotor, DcMotorParams


def simulate(f, g, n=2000, noise=0.0, seed=0):
    """(5.3) driven by (5.4), with white equation noise v of (5.5) of std ``noise`` (rpm)."""
    rng = np.random.default_rng(seed)
    v = np.array([excitation(k) for k in range(n)])
    w = np.zeros(n)
    for k in range(n - 1):
        w[k + 1] = f * w[k] + g * v[k] + noise * rng.standard_normal()
    return w, v


def test_excitation_is_5_4_in_volts():
    assert excitation(0) == pytest.approx(30.0)
    assert excitation(1000) == pytest.approx(60.0)
    assert excitation(3000) == pytest.approx(0.0, abs=1e-9)
    assert excitation(1000, scale=1.0) == pytest.approx(0.03)


def test_fit_recovers_f_and_g_exactly_without_noise_and_closely_with_it():
    w, v = simulate(0.7, 6.5)
    np.testing.assert_allclose(fit_first_order(w, v), (0.7, 6.5), rtol=1e-9)
    w, v = simulate(0.7, 6.5, n=20000, noise=2.0)
    f, g = fit_first_order(w, v)
    assert f == pytest.approx(0.7, abs=0.01) and g == pytest.approx(6.5, rel=0.03)
    assert g / (1 - f) == pytest.approx(6.5 / 0.3, rel=0.01)
    # a missing sample (NaN) drops its rows only
    w, v = simulate(0.7, 6.5)
    w[100] = math.nan
    np.testing.assert_allclose(fit_first_order(w, v), (0.7, 6.5), rtol=1e-9)
    with pytest.raises(ValueError):
        fit_first_order(w[:5], v[:4])


def test_residual_threshold_is_window_5_mean_of_absolute_residuals():
    f, g = 0.5, 2.0
    v = np.zeros(12)
    w = np.zeros(12)
    w[6] = -10.0                  # residuals e(5) = 10, e(6) = |0 - 0.5 x (-10)| = 5
    r = residual_threshold(w, v, f, g, window=5, margin=1.5)
    assert r['residual_max'] == 10.0 and r['samples'] == 11
    assert r['windowed_max'] == pytest.approx(3.0)        # (10 + 5) / 5
    assert r['threshold'] == pytest.approx(4.5)
    assert r['windowed_mean'] == pytest.approx(np.mean(np.convolve(
        [0] * 5 + [10, 5] + [0] * 4, np.ones(5) / 5, 'valid')))
    with pytest.raises(ValueError):
        residual_threshold(w[:4], v[:4], f, g)


def test_identification_recovers_the_true_discrete_model_within_2_percent():
    # the acceptance of chapter V's identification: 20,000 samples of (5.4) from the simulated
    # motor with its default 2 rpm of noise, fitted as identify_bag does
    p = DcMotorParams()
    f_true, g_true = p.discrete_model()
    v = np.array([excitation(k) for k in range(20000)])
    for seed in (1, 2, 3):
        w = DcMotor(p, seed=seed).run(v) / RPM      # rpm after each sample
        w = np.concatenate([[0.0], w])[:-1]         # w(k) before V(k)
        noise = noise_std_estimate(w)
        assert noise == pytest.approx(p.noise_std_rpm, rel=0.1)
        f, g = fit_first_order(w, v, noise_std=noise)
        assert f == pytest.approx(f_true, rel=0.02) and g == pytest.approx(g_true, rel=0.02)
        # plain (5.5) is far off on the same data: the noisy regressor's bias
        f_ls, g_ls = fit_first_order(w, v)
        assert abs(g_ls / g_true - 1) > 0.05
        assert g_ls / (1 - f_ls) == pytest.approx(p.dc_gain / RPM, rel=0.02)  # the DC gain is
        r = residual_threshold(w, v, f, g)
        assert r['threshold'] > r['windowed_max'] > 0


def test_noise_estimate_ignores_a_smooth_response():
    k = np.arange(5000)
    smooth = 600 + 500 * np.sin(k / 300)
    assert noise_std_estimate(smooth) < 1e-2
    noisy = smooth + 3.0 * np.random.default_rng(0).standard_normal(len(k))
    assert noise_std_estimate(noisy) == pytest.approx(3.0, rel=0.05)
    with pytest.raises(ValueError):
        fit_first_order(noisy, np.ones(len(k)), noise_std=-1.0)


def test_write_params(tmp_path):
    r = residual_threshold(*simulate(0.7, 6.5, n=50, noise=1.0), 0.7, 6.5)
    path = write_params(tmp_path / 'm.yaml', f=0.7, g=6.5, dt=0.01, residuals=r,
                        provenance={'samples': 50})
    doc = yaml.safe_load(path.read_text())
    assert doc['f_linear'] == 0.7 and doc['g_linear'] == 6.5 and doc['dt'] == 0.01
    assert doc['dc_gain_rpm_per_v'] == pytest.approx(6.5 / 0.3)
    assert doc['detection']['threshold'] == r['threshold'] and doc['detection']['window'] == 5
    assert doc['provenance'] == {'samples': 50}


def test_ros_run_through_the_bridge_recovers_the_model_within_2_percent(tmp_path, capsys):
    # the acceptance end to end: (5.4) through the bridge to the simulated driver in real time
    # at 100 Hz, recorded, fitted from the bag (20 s: the first 2,000 of the text's 20,000)
    pytest.importorskip('rclpy')
    from fda_experiments.identify import identify_bag, run_identification
    from fda_experiments.identify_bridge import main as bridged_main
    bag = run_identification(tmp_path / 'run', steps=2000, rate=100)
    assert (bag / 'metadata.yaml').exists()
    first = identify_bag(bag)
    f_true, g_true = DcMotorParams().discrete_model()
    assert first['dt'] == pytest.approx(0.01) and first['provenance']['samples'] >= 2001
    assert first['f'] == pytest.approx(f_true, rel=0.02)
    assert first['g'] == pytest.approx(g_true, rel=0.02)
    assert main(['--from-bag', str(bag), '--out', str(tmp_path / 'refit')]) == 0
    doc = yaml.safe_load((tmp_path / 'refit' / 'nominal_motor.yaml').read_text())
    assert doc['f_linear'] == pytest.approx(first['f'], rel=1e-12)
    assert doc['g_linear'] == pytest.approx(first['g'], rel=1e-12)
    assert doc['detection']['threshold'] == pytest.approx(first['residuals']['threshold'])
    assert 'threshold on the model residual' in capsys.readouterr().out
    # the same bag through the path of any bridged plant (identify.sh --from-bag --model arx):
    # ARX(1, 1) fitted on 70 % of it agrees with (5.5) within 1 % (issue 19)
    assert bridged_main(['--from-bag', str(bag), '--model', 'arx',
                         '--out', str(tmp_path / 'arx')]) == 0
    arx = yaml.safe_load((tmp_path / 'arx' / 'nominal_model.yaml').read_text())['plant']
    assert arx['params']['a1'] == pytest.approx(first['f'], rel=0.01)
    assert arx['params']['b'] == pytest.approx(first['g'], rel=0.01)
    assert arx['params']['a2'] == 0.0


def test_cli_run_writes_the_params_file_after_the_nominal_check(tmp_path, capsys):
    pytest.importorskip('rclpy')
    assert main(['--steps', '300', '--rate', '50', '--check-steps', '150',
                 '--out', str(tmp_path)]) == 0
    doc = yaml.safe_load((tmp_path / 'nominal_motor.yaml').read_text())
    assert 0 < doc['f_linear'] < 1 and doc['g_linear'] > 0
    assert doc['provenance']['steps'] == 300
    assert (tmp_path / 'bag' / 'metadata.yaml').exists()
    # the nominal check: (5.6) with the fit, through the bridge, as scripts/run.sh --hardware
    check = doc['tracking_detection']
    assert check['threshold'] == pytest.approx(1.5 * check['windowed_max'])
    assert check['window'] == 5
    assert (tmp_path / 'nominal_check' / 'summary.json').exists()
    run_params = yaml.safe_load((tmp_path / 'params.yaml').read_text())
    assert run_params['detector.threshold'] == check['threshold']
    assert run_params['plant.params.f_linear'] == doc['f_linear']
    assert 'suggested detection threshold' in capsys.readouterr().out


def test_tracking_threshold_is_the_window_5_mean_absolute_tracking_error():
    yd = np.full(20, 100.0)
    y = yd.copy()
    y[10:15] -= 8.0                                    # one window of |e| = 8
    r = tracking_threshold(y, yd, margin=2.0)
    assert r['windowed_max'] == pytest.approx(8.0) and r['threshold'] == pytest.approx(16.0)
    assert tracking_threshold(y, yd, skip=15)['windowed_max'] == 0.0


def test_unreadable_bag_is_one_error_line_exit_2(tmp_path, capsys):
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'metadata.yaml').write_text('not: a bag\n')
    assert main(['--from-bag', str(junk)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('error: ') and err.count('\n') == 1


def test_the_start_up_transient_is_left_out_of_the_threshold():
    w, v = simulate(0.7, 6.5, n=200, noise=0.0)
    w = np.array(w, dtype=float)
    w[3] += 50.0                          # a start-up jump
    full = residual_threshold(w, v, 0.7, 6.5)
    later = residual_threshold(w, v, 0.7, 6.5, skip=10)
    assert full['threshold'] > 10 and later['threshold'] < 1e-6 and later['skipped'] == 10


@pytest.mark.parametrize('seed', [1, 2, 3])
@pytest.mark.parametrize('crossed', [[0], [1], [0, 1], [2, 7]])
def test_a_row_whose_command_crossed_its_sample_is_left_out_of_the_fit(seed, crossed):
    # the driver applied the previous voltage over [k, k+1) although the record says V(k):
    # after the start from rest one such row alone pulls g a third low in plain (5.5)
    motor = DcMotor(DcMotorParams(), seed=seed)
    w, v, last = [], [], 0.0
    for k in range(2001):
        w.append(motor.measure() / RPM)
        vk = min(excitation(k), last + 10.0)          # the bridge's slew limit
        motor.step(last if k in crossed else vk, 0.0)
        v.append(vk)
        last = vk
    w, v = np.array(w), np.array(v)
    f_true, g_true = DcMotorParams().discrete_model()
    noise = noise_std_estimate(w)
    f_bad, g_bad = fit_first_order(w, v, noise_std=noise)
    assert abs(g_bad / g_true - 1) > 0.02              # the failure this guards against
    f, g, rejected = fit_first_order_trimmed(w, v, noise_std=noise)
    # the slew-limited start steps 10 V a row; later the voltage hardly moves in a step,
    # so a crossed row there (7) fits as well as any and may stay
    assert {k for k in crossed if k < 3} <= set(rejected.tolist())
    assert len(rejected) <= len(crossed) + 2
    assert f == pytest.approx(f_true, rel=0.02) and g == pytest.approx(g_true, rel=0.02)


def test_the_trimmed_fit_keeps_every_row_of_a_clean_record():
    w, v = simulate(0.7, 6.5, n=500, noise=2.0)
    f, g, rejected = fit_first_order_trimmed(np.array(w), np.array(v), noise_std=2.0)
    assert len(rejected) <= 1
    np.testing.assert_allclose((f, g), fit_first_order(w, v, noise_std=2.0), rtol=0.01)
    with pytest.raises(ValueError, match='noise_std'):
        fit_first_order_trimmed(w, v, noise_std=0.0)
