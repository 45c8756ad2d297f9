"""The simulated DC motor of chapter V (fda_plant.motor) and its driver node."""
import dataclasses
import math
import time

import numpy as np
import pytest
from fda_plant.motor import (EXPERIMENTS, RPM, DcMotor, DcMotorParams, excitation_voltage,
                             experiment_load)

QUIET = DcMotorParams(noise_std_rpm=0.0)


def settle(motor, voltage, torque=0.0, steps=300):
    for _ in range(steps):
        motor.step(voltage, torque)
    return motor.speed


def test_steady_speed_matches_the_dc_gain_of_5_1():
    p = QUIET
    for volts in (10.0, 45.0, 90.0):
        w = settle(DcMotor(p), volts)
        expected = p.km / (p.ra * p.f + p.kb * p.km) * volts
        np.testing.assert_allclose(w, expected, rtol=1e-9)
    # the assumed motor: about 1900 rpm no-load and 1760 rpm at rated load at 90 V
    assert 1850 < p.steady_speed(90.0) / RPM < 1950
    assert 1700 < p.steady_speed(90.0, p.rated_torque) / RPM < 1800


def test_brake_lowers_the_steady_speed_by_the_analytic_amount():
    p = QUIET
    free = settle(DcMotor(p), 60.0)
    for torque in (0.3, 1.0, p.rated_torque):
        braked = settle(DcMotor(p), 60.0, torque)
        drop = p.ra / (p.ra * p.f + p.kb * p.km) * torque
        np.testing.assert_allclose(free - braked, drop, rtol=1e-9)


def test_brake_stops_but_never_reverses_the_shaft():
    p = QUIET
    stall = p.km * 10.0 / p.ra                    # motor torque at rest at 10 V
    motor = DcMotor(p)
    settle(motor, 10.0)
    for _ in range(200):
        motor.step(10.0, 1.5 * stall)
        assert motor.speed >= 0.0
    assert motor.speed == 0.0
    np.testing.assert_allclose(motor.current, 10.0 / p.ra, rtol=1e-9)
    # released: it starts again
    assert settle(motor, 10.0, 0.5 * stall) == pytest.approx(p.steady_speed(10.0, 0.5 * stall))


def test_automatic_and_finer_substeps_agree():
    runs = []
    for substeps in (0, 600):
        motor = DcMotor(DcMotorParams(noise_std_rpm=0.0, substeps=substeps))
        w = []
        for k in range(600):
            motor.step(excitation_voltage(10 * k), experiment_load(4, k) * 2.0)
            w.append(motor.speed)
        runs.append(np.array(w))
    # RK4 at h = 67 us vs 17 us: the largest gap is the first sample's voltage step
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-4, atol=1e-6)


def test_unstable_substeps_are_refused():
    with pytest.raises(ValueError, match='RK4 step'):
        DcMotorParams(substeps=10)                # h = 1 ms, La/Ra = 0.13 ms


def test_instant_velocity_is_the_speed_at_the_sample_rounded():
    p = QUIET
    motor = DcMotor(p)
    step = p.velocity_resolution_rpm * RPM
    for k in range(200):
        motor.step(80.0 * math.sin(k / 50.0))
        measured = motor.measure()
        assert abs(measured - motor.speed) <= step / 2 + 1e-12
        assert measured / step == pytest.approx(round(measured / step), abs=1e-6)


def test_true_discrete_model_is_the_zoh_of_5_1():
    p = QUIET
    f, g = p.discrete_model()
    assert f == pytest.approx(math.exp(-p.dt / p.mechanical_time_constant))
    assert g / (1 - f) == pytest.approx(p.dc_gain / RPM)
    motor = DcMotor(p)
    w = 0.0
    for k in range(50):                            # (5.3) holds sample to sample
        v = 40.0 + 20.0 * math.sin(k / 7.0)
        motor.step(v)
        # the 0.13 ms armature lag is the rest
        assert motor.speed_rpm == pytest.approx(f * w + g * v, rel=1e-2)
        w = motor.speed_rpm


def test_encoder_quantization_bounds_the_measurement_error():
    p = dataclasses.replace(QUIET, velocity='count_difference')
    motor = DcMotor(p)
    quantum = 2 * math.pi / (p.encoder_counts * p.dt)     # rad/s per count per sample
    angle = 0.0
    for k in range(1000):
        motor.step(80.0 * math.sin(k / 50.0))
        mean_speed = (motor.angle - angle) / p.dt
        angle = motor.angle
        measured = motor.measure()
        assert abs(measured - mean_speed) < quantum
        # a whole number of counts
        assert measured / quantum == pytest.approx(round(measured / quantum), abs=1e-6)
        assert abs(motor.position - motor.angle) < 2 * math.pi / p.encoder_counts


def test_encoder_decodes_the_24_bit_counter_across_its_wrap():
    p = dataclasses.replace(QUIET, velocity='count_difference')
    motor = DcMotor(p)
    settle(motor, 90.0)
    # 2^24 counts of 1024 per rev: 16384 revs, 8.6 min at 1900 rpm; jump the shaft near the wrap
    motor.x[2] = (2 ** 24 - 100) / p.encoder_counts * 2 * math.pi
    motor.step(90.0)                              # the jump itself: one garbage difference
    start = motor.position
    for _ in range(5):
        motor.step(90.0)
        assert motor.measure() == pytest.approx(motor.speed, abs=2 * math.pi / (1024 * 0.01))
    assert motor._counter < 3000                  # the counter wrapped
    np.testing.assert_allclose(motor.position - start, 5 * 0.01 * motor.speed, rtol=1e-2)


def test_noise_is_deterministic_with_a_seed():
    def run(seed):
        motor = DcMotor(seed=seed)
        return motor.run(np.full(200, 50.0))
    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))
    # noise of the stated size (2 rpm) around the noise-free reading
    noise = run(3)[100:] - DcMotor(QUIET).run(np.full(200, 50.0))[100:]
    assert 1.5 < np.std(noise) / RPM < 2.5


def test_voltage_is_clamped():
    p = QUIET
    motor = DcMotor(p)
    settle(motor, 500.0)
    assert motor.voltage == p.rated_voltage and motor.clamped == 300
    np.testing.assert_allclose(motor.speed, p.steady_speed(p.rated_voltage), rtol=1e-9)
    low = DcMotor(p, v_max=24.0)
    np.testing.assert_allclose(settle(low, -100.0), p.steady_speed(-24.0), rtol=1e-9)
    with pytest.raises(ValueError, match='finite'):
        motor.step(float('nan'))


@pytest.mark.parametrize('n, low, high', [(1, 0.15, 0.17), (2, 0.18, 0.22), (3, 0.18, 0.30),
                                          (4, 0.15, 0.28)])
def test_each_experiment_load_stays_in_its_range_after_onset(n, low, high):
    loads = np.array([experiment_load(n, k) for k in range(5000)])
    onset = round(EXPERIMENTS[n].onset / 0.01)
    assert onset == 500
    assert np.all(loads[:onset] == 0.0)
    after = loads[onset:]
    assert np.all((after >= low - 1e-12) & (after <= high + 1e-12))
    assert after.min() == pytest.approx(low) and after.max() == pytest.approx(high, abs=1e-4)
    assert np.max(np.abs(np.diff(after))) < 1e-3            # turned smoothly, by hand
    assert experiment_load(0, 3000) == 0.0
    with pytest.raises(ValueError):
        experiment_load(5, 0)


def identify(params, seed=1):
    motor = DcMotor(params, seed=seed)
    v = np.array([excitation_voltage(k) for k in range(1, 20000)])   # (5.4), k = 1..19,999
    assert v.min() >= 0.0 and v.max() == pytest.approx(60.0)
    w = np.concatenate([[0.0], motor.run(v)])                       # w(1) = 0, ..., w(20,000)
    h = np.column_stack([w[:-1], v])                                # (5.5)
    (f_lin, g_lin), *_ = np.linalg.lstsq(h, w[1:], rcond=None)
    return f_lin, g_lin, np.std(w[1:] - h @ [f_lin, g_lin])


def test_first_order_model_5_3_fits_by_least_squares_5_5():
    p = DcMotorParams()
    f_lin, g_lin, residual = identify(p)
    assert 0.0 < f_lin < 1.0 and g_lin > 0.0
    # the model's DC gain is the motor's; the slow excitation pins it down well
    np.testing.assert_allclose(g_lin / (1.0 - f_lin), p.dc_gain, rtol=0.01)
    assert residual / RPM < 1.5 * p.noise_std_rpm
    # without noise the pole is near the motor's dominant (mechanical) one, exp(-dt / 26 ms);
    # with noise in the regressor w(k) (errors in variables) least squares biases f low
    f_quiet, g_quiet, _ = identify(QUIET)
    dominant = np.max(np.linalg.eigvals([[-p.ra / p.la, -p.kb / p.la],
                                         [p.km / p.j, -p.f / p.j]]).real)
    np.testing.assert_allclose(f_quiet, math.exp(dominant * p.dt), rtol=0.03)
    np.testing.assert_allclose(g_quiet / (1.0 - f_quiet), p.dc_gain, rtol=1e-3)
    assert 0.4 < f_lin < f_quiet


def test_5000_step_run_is_fast():
    motor = DcMotor()
    start = time.perf_counter()
    for k in range(5000):
        motor.step(60.0, experiment_load(3, k) * 2.0)
        motor.measure()
    assert time.perf_counter() - start < 0.2


def test_driver_node_publishes_joint_states_and_follows_the_command():
    rclpy = pytest.importorskip('rclpy')
    from fda_ros.executor import make_executor
    from fda_plant.motor_driver_node import MotorDriverNode
    from fda_ros.qos import DRIVER_QOS
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    rclpy.init(args=['--ros-args', '-p', 'joint:=test_joint', '-p', 'noise_std_rpm:=0.0'])
    nodes = []
    try:
        driver = MotorDriverNode()
        probe = Node('probe')
        nodes = [driver, probe]
        states = []
        probe.create_subscription(JointState, 'joint_states', states.append, DRIVER_QOS)
        command = probe.create_publisher(Float64MultiArray, 'voltage_controller/commands',
                                         DRIVER_QOS)
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        target = DcMotorParams().steady_speed(30.0)
        start = time.monotonic()
        while not driver.held.received:
            command.publish(Float64MultiArray(data=[30.0]))
            executor.spin_once(timeout_sec=0.05)
            assert time.monotonic() - start < 1.0, 'no command received'
        first = len(states)
        command.publish(Float64MultiArray(data=[float('nan')]))
        while len(states) < first + 50:
            executor.spin_once(timeout_sec=0.05)
            assert time.monotonic() - start < 2.0, f'{len(states)} joint states'
        assert driver.held.ignored == 1 and driver.held.value == 30.0  # NaN ignored, 30 V held
        received = states[first:]
        assert all(list(m.name) == ['test_joint'] for m in received)
        assert all(len(m.velocity) == len(m.position) == 1 for m in received)
        speeds = np.array([m.velocity[0] for m in received])
        quantum = 2 * math.pi / (1024 * 0.01)
        assert abs(speeds[-1] - target) < 2 * quantum             # settled at the 30 V speed
        assert speeds[0] < speeds[-1]
        assert received[-1].position[0] > received[0].position[0] > 0.0
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


def test_driver_node_rejects_an_unknown_experiment():
    rclpy = pytest.importorskip('rclpy')
    from fda_core.errors import FdaError
    from fda_plant.motor_driver_node import MotorDriverNode
    rclpy.init(args=['--ros-args', '-p', 'experiment:=5'])
    try:
        with pytest.raises(FdaError, match='experiment'):
            MotorDriverNode()
    finally:
        rclpy.try_shutdown()
