"""The simulated damped pendulum joint (fda_plant.pendulum) and its driver node.

Every expected value comes from the physics of m l^2 theta'' = tau - b theta' - c sign(theta')
- m g l sin(theta) worked by hand (periods, energy, steady angles, decay rates), never from the
model's own output."""
import dataclasses
import math
import time

import numpy as np
import pytest
from fda_plant.pendulum import FieldValueError, Pendulum, PendulumFailures, PendulumParams

M, L, G = 1.0, 0.5, 9.81          # the defaults, written out: kg, m, m/s^2
J = M * L ** 2                    # 0.25 kg*m^2
MGL = M * G * L                   # 4.905 N*m
# the physics tests below take a lightly damped pendulum, b = 0.1 N*m*s/rad (zeta = 0.045)
QUIET = PendulumParams(damping=0.1, noise_std_position=0.0, noise_std_velocity=0.0)


def quiet(**changes):
    return dataclasses.replace(QUIET, **changes)


def swing(params, seconds, *, torque=0.0, **kwargs):
    """True (t, theta, omega) over ``seconds`` s, initial state included, shape (n + 1,)."""
    pend = Pendulum(params, **kwargs)
    n = round(seconds / params.dt)
    theta, omega = [pend.theta], [pend.omega]
    for _ in range(n):
        pend.step(torque)
        theta.append(pend.theta)
        omega.append(pend.omega)
    return np.arange(n + 1) * params.dt, np.array(theta), np.array(omega)


def upward_crossings(t, theta):
    """Times theta crosses 0 upwards, linearly interpolated between samples (s)."""
    i = np.nonzero((theta[:-1] < 0.0) & (theta[1:] >= 0.0))[0]
    return t[i] + (t[1] - t[0]) * theta[i] / (theta[i] - theta[i + 1])


def peaks(t, theta):
    """(times, values) of the positive local maxima of the sampled theta."""
    i = np.nonzero((theta[1:-1] > theta[:-2]) & (theta[1:-1] >= theta[2:])
                   & (theta[1:-1] > 0.0))[0] + 1
    return t[i], theta[i]


def decay_rate(t, theta, start, stop):
    """Rate (1/s) of the exponential envelope of the peaks between ``start`` and ``stop`` s:
    minus the least-squares slope of ln(peak) over time."""
    tp, ap = peaks(t, theta)
    keep = (tp >= start) & (tp <= stop)
    assert keep.sum() >= 3
    return -np.polyfit(tp[keep], np.log(ap[keep]), 1)[0]


def agm(a, b):
    while abs(a - b) > 1e-15 * a:
        a, b = (a + b) / 2, math.sqrt(a * b)
    return a


def test_small_angle_period_is_2_pi_sqrt_l_over_g():
    t, theta, _ = swing(quiet(damping=0.0), 10.0, angle=0.01)
    period = np.mean(np.diff(upward_crossings(t, theta)))
    assert period == pytest.approx(2 * math.pi * math.sqrt(L / G), rel=0.01)   # 1.4185 s
    # a light damping moves it by gamma^2 / (2 omega_n^2) = 0.1 %, still within 1 %
    t, theta, _ = swing(QUIET, 10.0, angle=0.01)
    assert np.mean(np.diff(upward_crossings(t, theta))) == pytest.approx(
        2 * math.pi * math.sqrt(L / G), rel=0.01)


def test_a_large_swing_has_the_elliptic_period_clearly_nonlinear():
    # T = 4 sqrt(l/g) K(k), k = sin(theta0 / 2), K(k) = pi / (2 AGM(1, sqrt(1 - k^2)));
    # at theta0 = 2 rad: 1.329 x the small-angle period
    theta0 = 2.0
    k = math.sin(theta0 / 2)
    expected = 4 * math.sqrt(L / G) * math.pi / (2 * agm(1.0, math.sqrt(1 - k * k)))
    t, theta, _ = swing(quiet(damping=0.0), 10.0, angle=theta0)
    period = np.mean(np.diff(upward_crossings(t, theta)))
    assert period == pytest.approx(expected, rel=1e-5)
    assert period > 1.3 * 2 * math.pi * math.sqrt(L / G)


def test_the_integrator_conserves_the_energy_of_the_undamped_unforced_pendulum():
    # E = 1/2 m l^2 w^2 + m g l (1 - cos theta), conserved without friction or torque
    _, theta, omega = swing(quiet(damping=0.0), 10.0, angle=1.5)
    energy = 0.5 * J * omega ** 2 + MGL * (1.0 - np.cos(theta))
    e0 = MGL * (1.0 - math.cos(1.5))
    assert np.max(np.abs(energy - e0)) / e0 < 1e-9


@pytest.mark.parametrize('torque', [2.0, -3.0, 4.5])
def test_the_steady_angle_under_a_constant_torque_balances_gravity(torque):
    # sin(theta) = tau / (m g l); b does not enter, 1 N*m*s/rad just settles it faster
    _, theta, omega = swing(quiet(damping=1.0), 30.0, torque=torque)
    assert math.sin(theta[-1]) == pytest.approx(torque / MGL, rel=1e-6)
    assert abs(omega[-1]) < 1e-6


def test_small_oscillations_decay_at_b_over_2_m_l_squared():
    t, theta, _ = swing(QUIET, 20.0, angle=0.05)
    assert decay_rate(t, theta, 0.0, 20.0) == pytest.approx(0.1 / (2 * J), rel=0.01)   # 0.2/s


def test_an_added_friction_raises_the_decay_rate_from_its_onset():
    failures = PendulumFailures(damping_added=0.4, friction_onset=5.0)
    t, theta, _ = swing(QUIET, 12.0, angle=0.05, failures=failures)
    assert decay_rate(t, theta, 0.0, 5.0) == pytest.approx(0.1 / (2 * J), rel=0.02)
    assert decay_rate(t, theta, 5.5, 12.0) == pytest.approx(0.5 / (2 * J), rel=0.02)   # 1/s
    # up to the onset (sample 500, from t = 5 s) the run is the nominal one, bit for bit
    _, nominal, _ = swing(QUIET, 12.0, angle=0.05)
    assert np.array_equal(theta[:501], nominal[:501]) and theta[501] != nominal[501]


def test_an_added_coulomb_friction_takes_c_times_the_path_and_then_holds_the_joint():
    # b = 0: between two turning points A_i, -A_(i+1) the energy lost is the dry friction's
    # work over the path, m g l (cos A_(i+1) - cos A_i) = c (A_i + A_(i+1)), exact for the
    # nonlinear pendulum; it ends at rest where m g l |sin theta| <= c
    c = 0.05
    params = quiet(damping=0.0, dt=0.001, substeps=2)
    t, theta, omega = swing(params, 15.0, angle=0.3,
                            failures=PendulumFailures(coulomb_added=c))
    inner = theta[1:-1]
    turning = np.nonzero(((inner > theta[:-2]) & (inner >= theta[2:]))
                         | ((inner < theta[:-2]) & (inner <= theta[2:])))[0] + 1
    amplitudes = np.abs(theta[turning])
    amplitudes = amplitudes[amplitudes > 0.05]
    assert len(amplitudes) >= 8
    lost = MGL * (np.cos(amplitudes[1:]) - np.cos(amplitudes[:-1]))
    np.testing.assert_allclose(lost, c * (amplitudes[:-1] + amplitudes[1:]), rtol=0.01)
    assert np.all(omega[-1000:] == 0.0) and np.all(theta[-1000:] == theta[-1])
    assert MGL * abs(math.sin(theta[-1])) <= c


def test_the_torque_loss_halves_the_steady_state_torque():
    params = quiet(damping=1.0)
    nominal = Pendulum(params)
    lost = Pendulum(params, failures=PendulumFailures(torque_gain=0.5))
    for _ in range(3000):
        nominal.step(2.0)
        lost.step(2.0)
    assert math.sin(nominal.theta) == pytest.approx(2.0 / MGL, rel=1e-6)
    assert math.sin(lost.theta) == pytest.approx(0.5 * 2.0 / MGL, rel=1e-6)
    # the driver's account of the effort is the command it applied; half of it acts
    assert lost.effort == 2.0 and lost.effective_torque == 1.0


def test_an_abrupt_torque_loss_acts_from_its_onset():
    pend = Pendulum(quiet(damping=1.0),
                    failures=PendulumFailures(torque_gain=0.5, torque_loss_onset=20.0))
    for _ in range(2000):                          # 0 .. 20 s: full torque
        pend.step(2.0)
    assert math.sin(pend.theta) == pytest.approx(2.0 / MGL, rel=1e-6)
    for _ in range(3000):                          # 20 .. 50 s: half of it
        pend.step(2.0)
    assert math.sin(pend.theta) == pytest.approx(1.0 / MGL, rel=1e-6)


def test_an_incipient_torque_loss_follows_one_minus_exp_of_its_time_constant():
    # onset 1 s, time constant 2 s: gain(t) = 1 - 0.5 (1 - exp(-(t - 1) / 2)) from 1 s
    failures = PendulumFailures(torque_gain=0.5, torque_loss_onset=1.0, torque_loss_tau=2.0)
    pend = Pendulum(quiet(damping=1.0), failures=failures)
    gains = []
    for _ in range(4000):
        pend.step(2.0)
        gains.append(pend.effects[0])
    t = np.arange(4000) * 0.01                      # sample k acts from t = k dt
    expected = np.where(t < 1.0, 1.0, 1.0 - 0.5 * (1.0 - np.exp(-(t - 1.0) / 2.0)))
    np.testing.assert_allclose(gains, expected, rtol=1e-12)
    assert math.sin(pend.theta) == pytest.approx(1.0 / MGL, rel=1e-5)   # e^-19.5 to go


def test_commands_are_clipped_to_tau_max():
    params = quiet(damping=1.0, tau_max=2.0)
    for command, held in ((50.0, 2.0), (-1e9, -2.0), (1.5, 1.5)):
        pend = Pendulum(params)
        for _ in range(3000):
            pend.step(command)
        assert pend.effort == held
        assert pend.clamped == (3000 if command != held else 0)
        assert math.sin(pend.theta) == pytest.approx(held / MGL, rel=1e-6)
    with pytest.raises(ValueError, match='finite'):
        pend.step(float('nan'))


def test_a_large_added_friction_takes_more_rk4_steps_and_stays_accurate():
    # at 10 Hz with one RK4 step per sample, b = 10.1 N*m*s/rad would make h lambda = 4.5,
    # past RK4's stability (2.78); the model takes more steps. Linearized (theta0 = 0.01 rad),
    # J s^2 + b s + m g l = 0 has two real poles: the released pendulum creeps back as
    # theta0 (s2 e^(s1 t) - s1 e^(s2 t)) / (s2 - s1)
    b = 10.1
    params = quiet(dt=0.1, substeps=1)
    t, theta, _ = swing(params, 5.0, angle=0.01, failures=PendulumFailures(damping_added=10.0))
    root = math.sqrt(b * b - 4 * J * MGL)
    s1, s2 = (-b + root) / (2 * J), (-b - root) / (2 * J)
    expected = 0.01 * (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1)
    np.testing.assert_allclose(theta, expected, rtol=1e-3, atol=1e-7)


def test_measurement_noise_is_reproducible_by_seed_and_of_the_stated_size():
    params = PendulumParams(noise_std_position=2e-3, noise_std_velocity=3e-2)
    torques = 2.0 * np.sin(np.arange(2000) / 50.0)

    def run(seed):
        return Pendulum(params, seed=seed).run(torques)
    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))
    truth = Pendulum(dataclasses.replace(params, noise_std_position=0.0,
                                         noise_std_velocity=0.0)).run(torques)
    noise = run(3) - truth
    assert np.std(noise[:, 0]) == pytest.approx(2e-3, rel=0.1)
    assert np.std(noise[:, 1]) == pytest.approx(3e-2, rel=0.1)


@pytest.mark.parametrize('make, field', [
    (lambda: PendulumParams(mass=0.0), 'mass'),
    (lambda: PendulumParams(length=-0.5), 'length'),
    (lambda: PendulumParams(damping=-0.1), 'damping'),
    (lambda: PendulumParams(coulomb=-1.0), 'coulomb'),
    (lambda: PendulumParams(gravity=float('nan')), 'gravity'),
    (lambda: PendulumParams(tau_max=0.0), 'tau_max'),
    (lambda: PendulumParams(noise_std_position=-1e-3), 'noise_std_position'),
    (lambda: PendulumParams(noise_std_velocity=float('inf')), 'noise_std_velocity'),
    (lambda: PendulumParams(substeps=0), 'substeps'),
    (lambda: PendulumParams(substeps=2.5), 'substeps'),
    (lambda: PendulumParams(dt=0.0), 'dt'),
    (lambda: PendulumFailures(torque_gain=-0.1), 'torque_gain'),
    (lambda: PendulumFailures(torque_gain=1.5), 'torque_gain'),
    (lambda: PendulumFailures(torque_loss_onset=-1.0), 'torque_loss_onset'),
    (lambda: PendulumFailures(torque_loss_tau=-2.0), 'torque_loss_tau'),
    (lambda: PendulumFailures(damping_added=-0.1), 'damping_added'),
    (lambda: PendulumFailures(coulomb_added=float('nan')), 'coulomb_added'),
    (lambda: PendulumFailures(friction_onset=-1.0), 'friction_onset'),
    (lambda: PendulumFailures(friction_tau='1'), 'friction_tau'),
    (lambda: Pendulum(angle=float('nan')), 'angle'),
])
def test_bad_parameters_are_refused_naming_the_field(make, field):
    with pytest.raises(ValueError, match=rf'^{field} ') as info:
        make()
    assert isinstance(info.value, FieldValueError) and info.value.field == field


def test_a_bad_failure_update_keeps_the_schedule_in_force():
    pend = Pendulum(QUIET)
    assert pend.update_failures(torque_gain=0.5).torque_gain == 0.5
    with pytest.raises(ValueError, match='^torque_gain '):
        pend.update_failures(torque_gain=-0.5)
    assert pend.failures.torque_gain == 0.5
    with pytest.raises(TypeError):
        pend.update_failures(no_such_failure=1.0)


def spin_until(spin, done, timeout, what):
    """Spin until ``done()``; fail naming ``what`` after ``timeout`` s (a generous bound: the
    machine is shared)."""
    start = time.monotonic()
    while not done():
        spin()
        assert time.monotonic() - start < timeout, what


def test_driver_node_publishes_at_the_rate_follows_the_torque_and_takes_a_failure_live():
    rclpy = pytest.importorskip('rclpy')
    from fda_plant.pendulum_driver_node import PendulumDriverNode
    from fda_ros.executor import make_executor
    from fda_ros.qos import DRIVER_QOS
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    # b = 2 N*m*s/rad: the envelope decays at b / (2 m l^2) = 4/s, settled (e^-8) within 2 s
    rclpy.init(args=['--ros-args', '-p', 'joint:=test_joint', '-p', 'damping:=2.0',
                     '-p', 'noise_std_position:=0.0', '-p', 'noise_std_velocity:=0.0'])
    nodes = []
    try:
        driver = PendulumDriverNode()
        probe = Node('probe')
        user = Node('param_user')
        nodes = [driver, probe, user]
        states = []
        probe.create_subscription(JointState, 'joint_states', states.append, DRIVER_QOS)
        command = probe.create_publisher(Float64MultiArray, 'effort_controller/commands',
                                         DRIVER_QOS)
        executor = make_executor()               # serves services, runs no clients
        executor.add_node(driver)
        executor.add_node(probe)
        client_executor = SingleThreadedExecutor()
        client_executor.add_node(user)

        def spin():
            executor.spin_once(timeout_sec=0.01)
            client_executor.spin_once(timeout_sec=0.0)
        # at rest until the first command
        spin_until(spin, lambda: len(states) >= 10, 5.0, 'no joint states')
        assert all(m.position[0] == 0.0 and m.effort[0] == 0.0 for m in states)
        start = time.monotonic()
        while not driver.held.received:
            command.publish(Float64MultiArray(data=[2.0]))
            spin()
            assert time.monotonic() - start < 5.0, 'no command received'
        command.publish(Float64MultiArray(data=[float('nan')]))
        spin_until(spin, lambda: any(m.effort[0] == 2.0 for m in states), 5.0, 'no torque')
        first = next(i for i, m in enumerate(states) if m.effort[0] == 2.0)
        spin_until(spin, lambda: len(states) >= first + 200, 10.0, f'{len(states)} states')
        assert driver.held.ignored == 1 and driver.held.value == 2.0  # NaN ignored, 2 N*m held
        moved = states[first:]
        assert all(list(m.name) == ['test_joint'] for m in moved)
        assert all(len(m.position) == len(m.velocity) == len(m.effort) == 1 for m in moved)
        assert all(m.effort[0] == 2.0 for m in moved)
        # one sample from rest: theta = 1/2 (tau / m l^2) dt^2 = 4e-4 rad (damping: -3 %)
        assert moved[0].position[0] == pytest.approx(0.5 * 2.0 / J * 0.01 ** 2, rel=0.05)
        assert math.sin(moved[-1].position[0]) == pytest.approx(2.0 / MGL, rel=2e-3)

        # a user injects a torque loss through the driver's parameters
        client = AsyncParameterClient(user, 'pendulum_driver')
        spin_until(spin, client.services_are_ready, 10.0, 'no parameter services')

        def set_parameter(name, value):
            future = client.set_parameters([Parameter(name, value=value)])
            spin_until(spin, future.done, 10.0, f'set {name}')
            return future.result().results[0]
        assert set_parameter('torque_gain', 0.5).successful
        assert driver.pendulum.failures.torque_gain == 0.5
        mark = len(states)
        spin_until(spin, lambda: len(states) >= mark + 200, 10.0, 'no states after the loss')
        assert math.sin(states[-1].position[0]) == pytest.approx(1.0 / MGL, rel=2e-3)
        assert states[-1].effort[0] == 2.0                   # the driver's account: unchanged
        refused = set_parameter('torque_gain', -0.5)
        assert not refused.successful and 'torque_gain' in refused.reason
        assert driver.pendulum.failures.torque_gain == 0.5
        fixed = set_parameter('mass', 2.0)
        assert not fixed.successful and 'fixed' in fixed.reason
        # samples at the rate: the median spacing of the stamps (stalls of this shared
        # machine only make a few late)
        stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in states])
        assert np.all(np.diff(stamps) > 0.0)
        assert np.median(np.diff(stamps)) == pytest.approx(0.01, rel=0.1)   # 100 Hz
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


@pytest.mark.parametrize('setting, name', [('torque_gain:=1.5', 'torque_gain'),
                                           ('mass:=0.0', 'mass'),
                                           ('friction_onset:=-1.0', 'friction_onset')])
def test_driver_node_refuses_a_bad_start_parameter_naming_it(setting, name):
    rclpy = pytest.importorskip('rclpy')
    from fda_core.errors import ParameterError
    from fda_plant.pendulum_driver_node import PendulumDriverNode
    rclpy.init(args=['--ros-args', '-p', setting])
    try:
        with pytest.raises(ParameterError, match=name):
            PendulumDriverNode()
    finally:
        rclpy.try_shutdown()
