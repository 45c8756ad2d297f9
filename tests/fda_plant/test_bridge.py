"""The motor bridge of chapter V (fda_plant.bridge) and its node, against the driver node."""
import math
import time

import numpy as np
import pytest
from fda_core.codes import MODE_COMMANDED, MODE_HELD, MODE_NO_COMMAND, MODE_SAFE
from fda_plant.bridge import BridgeConfig, MotorBridge
from fda_plant.motor import RPM, DcMotorParams
from spinning import spin_executor_until

JOINT = 'motor_joint'


def bridge(**kwargs):
    return MotorBridge(BridgeConfig(**kwargs), start_s=0.0)


def test_commands_are_clamped_to_the_limits():
    b = bridge(v_min=-10.0, v_max=20.0, rate_limit=0.0)
    assert b.last_sent == 0.0
    assert b.command(50.0, 0.0) == 20.0
    assert b.command(-50.0, 0.0) == -10.0
    assert b.command(5.0, 0.0) == 5.0
    assert b.counters.clamped == 2 and b.counters.commands == 3
    # the initial and the safe 'zero' command are clamped too
    assert bridge(v_min=2.0, v_max=20.0).last_sent == 2.0


def test_slew_rate_limits_each_command_to_rate_times_period():
    b = bridge(rate_limit=1000.0, period=0.01)          # 10 V per command
    assert [b.command(35.0, 0.0) for _ in range(5)] == pytest.approx([10, 20, 30, 35, 35])
    assert b.command(-100.0, 0.0) == pytest.approx(25.0)
    assert b.counters.rate_limited == 4
    # clamp first, then slew: at the limit there is nothing left to limit
    b = bridge(v_max=12.0, rate_limit=1000.0)
    assert [b.command(90.0, 0.0) for _ in range(3)] == pytest.approx([10, 12, 12])


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_command_sends_the_safe_command(bad):
    zero = bridge(rate_limit=0.0)
    zero.command(30.0, 0.0)
    assert zero.command(bad, 0.0) == 0.0                # at once, not slewed
    assert zero.counters.nonfinite_commands == 1 and zero.counters.safe_commands == 1
    assert 'nonfinite_commands' in zero.counters.reasons
    hold = bridge(rate_limit=0.0, safe_command='hold')
    hold.command(30.0, 0.0)
    assert hold.command(bad, 0.0) == 30.0


def test_stale_after_n_periods_sends_the_safe_command_and_recovers():
    b = bridge(period=0.01, stale_periods=5, rate_limit=1000.0)
    assert not b.check_stale(0.049)                     # before any sample: from start_s
    assert b.check_stale(0.051) and b.counters.stale_events == 1
    # the alarm stands, but before the first sample there is nothing to make safe
    assert b.stale_command(0.052) is None and b.counters.safe_commands == 0
    # samples the bridge does not take yet (waiting for the driver) still mean a live sensor
    w = bridge(period=0.01, stale_periods=5)
    w.hold_off(0.04)
    assert not w.check_stale(0.08) and w.step == -1
    assert b.on_joint_state([JOINT], [1.0], 0.06) == pytest.approx(1.0 / RPM)
    assert not b.stale and b.counters.recoveries == 1 and b.recovered_at == 0.06
    for k in range(3):
        b.command(30.0, 0.06 + 0.01 * k)
    assert b.last_sent == pytest.approx(30.0)
    assert not b.check_stale(0.109)
    assert b.check_stale(0.1101) and b.stale_since == 0.1101
    assert b.counters.stale_events == 2
    assert b.check_stale(1.0) and b.counters.stale_events == 2     # one alarm, counted once
    assert b.stale_command(1.0) == 0.0                  # after samples: the safe command
    assert b.command(30.0, 1.0) == 0.0                  # stale: only the safe command
    assert b.safe() == 0.0
    # data returns: commands resume, slewing up from the safe command
    b.on_joint_state([JOINT], [2.0], 1.01)
    assert not b.check_stale(1.02) and b.counters.recoveries == 2
    assert b.command(30.0, 1.02) == pytest.approx(10.0)
    # 'hold' keeps the last voltage while stale
    h = bridge(safe_command='hold', rate_limit=0.0)
    h.command(42.0, 0.0)
    assert h.check_stale(1.0) and h.command(10.0, 1.0) == 42.0 and h.safe() == 42.0


def test_missing_joint_and_non_finite_velocity_are_counted_and_not_data():
    b = bridge(units='rad_s', stale_periods=5, period=0.01)
    assert b.on_joint_state(['other'], [1.0], 0.01) is None
    assert b.on_joint_state(['other', JOINT], [1.0, math.nan], 0.02) is None
    assert b.on_joint_state([JOINT], [], 0.03) is None            # no velocity field
    c = b.counters
    assert c.missing_joint == 1 and c.nonfinite_velocity == 2 and c.samples == 0
    assert "'motor_joint' not in ['other']" in c.reasons['missing_joint']
    assert b.step == -1 and b.check_stale(0.051)                  # none refreshed the clock
    assert b.on_joint_state(['other', JOINT], [1.0, 2.5], 0.06) == 2.5   # rad/s as it is
    assert b.step == 0 and b.value == 2.5
    assert bridge().on_joint_state([JOINT], [10 * RPM], 0.0) == pytest.approx(10.0)   # rpm


def test_deadline_misses_duplicates_and_late_commands():
    b = bridge(rate_limit=0.0)
    b.on_joint_state([JOINT], [0.0], 0.00)              # step 0
    b.on_joint_state([JOINT], [0.0], 0.01)              # no command yet: step 0 again
    assert b.step == 0 and b.counters.resent_first == 1
    assert b.command_mode == MODE_NO_COMMAND and b.release_first(0.011) is None
    # the answer to y(0) is held: it goes out right after the next sample, y(0) once more,
    # at the start of a driver period, so the sample after is y(1) one period later
    assert b.command(4.0, 0.012, step=0) is None and b.command_step == -1
    assert b.command(4.0, 0.013, step=0) is None        # re-sent: still held
    b.on_joint_state([JOINT], [0.0], 0.02)
    assert b.step == 0 and b.counters.resent_first == 2 and b.command_mode == MODE_NO_COMMAND
    assert b.release_first(0.0201) == 4.0 and b.release_first(0.0202) is None
    assert b.command(4.0, 0.022, step=0) == 4.0 and b.counters.duplicate_commands == 1
    b.on_joint_state([JOINT], [0.0], 0.03)              # step 1: step 0 was answered
    assert b.step == 1 and b.command_mode == MODE_COMMANDED and b.counters.deadline_misses == 0
    b.command(5.0, 0.035, step=1)
    assert b.command_step == 1
    b.on_joint_state([JOINT], [0.0], 0.04)              # step 2: step 1 was answered
    assert b.counters.deadline_misses == 0
    b.on_joint_state([JOINT], [0.0], 0.05)              # step 3: step 2's command missing
    assert b.counters.deadline_misses == 1 and b.command_mode == MODE_HELD
    assert b.command(9.0, 0.051, step=1) == 5.0         # a re-sent step-1 command: ignored
    assert b.counters.duplicate_commands == 2
    assert b.command(7.0, 0.052, step=2) == 7.0         # late, still applied
    assert b.counters.late_commands == 1
    b.on_joint_state([JOINT], [0.0], 0.07)              # 2 periods after: a late sample
    assert b.counters.late_samples == 1 and b.counters.deadline_misses == 2
    assert b.counters.commands == 6


@pytest.mark.parametrize('kwargs', [dict(v_min=10.0, v_max=10.0), dict(units='deg_s'),
                                    dict(safe_command='coast'), dict(period=0.0),
                                    dict(stale_periods=0), dict(rate_limit=-1.0),
                                    dict(joint='')])
def test_bad_config_is_refused(kwargs):
    with pytest.raises(ValueError):
        BridgeConfig(**kwargs)


def test_bridge_node_drives_the_driver_node_and_goes_stale_without_it():
    rclpy = pytest.importorskip('rclpy')
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from fda_msgs.msg import ControlCommand, PlantOutput
    from fda_plant.bridge_node import BridgeNode
    from fda_ros.executor import make_executor
    from fda_plant.motor_driver_node import MotorDriverNode
    from fda_ros.qos import DRIVER_QOS
    from fda_ros.qos import RELIABLE
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    # 20 Hz rather than the DSP's 100 Hz: the stale margin of 2 periods (100 ms) then outlasts
    # the scheduling stalls of a loaded test machine (50 ms seen); 200 V/s x 0.05 s = 10 V/step.
    rclpy.init(args=['--ros-args', '-p', 'motor_driver:noise_std_rpm:=0.0',
                     '-p', 'motor_driver:rate:=20.0', '-p', 'motor_bridge:period:=0.05',
                     '-p', 'motor_bridge:rate_limit:=200.0',
                     '-p', 'motor_bridge:v_min:=0.0', '-p', 'motor_bridge:v_max:=30.0',
                     '-p', 'motor_bridge:command_publisher:=probe'])   # the probe commands
    nodes = []
    try:
        driver = MotorDriverNode()
        node = BridgeNode()
        probe = Node('probe')
        nodes = [driver, node, probe]
        b = node.bridge
        assert (b.config.v_min, b.config.v_max, driver.motor.v_max) == (0.0, 30.0, 90.0)
        outputs, sent, diagnostics = [], [], []
        volts = [30.0]
        regulator = probe.create_publisher(ControlCommand, 'regulator/command', RELIABLE)

        def answer(msg):          # the regulator: answer every sample at once
            outputs.append(msg)
            regulator.publish(ControlCommand(step=msg.step, u=[volts[0]]))
        probe.create_subscription(PlantOutput, 'plant/output', answer, RELIABLE)
        probe.create_subscription(Float64MultiArray, 'voltage_controller/commands',
                                  sent.append, DRIVER_QOS)
        probe.create_subscription(DiagnosticArray, 'diagnostics', diagnostics.append, RELIABLE)
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)

        def spin_until(done, timeout, what):
            spin_executor_until(executor, done, timeout, what)
        # the first sample produced by a command of the graph (safe commands may come before)
        spin_until(lambda: any(m.command_step >= 0 for m in outputs), 5.0, 'no command through')
        first = next(i for i, m in enumerate(outputs) if m.command_step >= 0 and m.step) - 1
        spin_until(lambda: len(outputs) >= first + 20, 3.0, f'{len(outputs)} outputs')
        received = outputs[first:]
        assert [m.step for m in received] == list(range(received[0].step,
                                                        received[0].step + len(received)))
        assert all(m.dt == 0.05 and len(m.y) == len(m.u_applied) == 1 for m in received)
        target = DcMotorParams().steady_speed(30.0) / RPM       # rpm
        y = np.array([m.y[0] for m in received])
        quantum = 2 * math.pi / (1024 * 0.05) / RPM             # one encoder count per sample
        assert y[0] < 0.5 * target and abs(y[-1] - target) < 2 * quantum
        assert received[-1].u_applied[0] == 30.0
        volts_sent = np.array([m.data[0] for m in sent])
        assert np.all(np.abs(np.diff(volts_sent)) <= 10.0 + 1e-9)   # 200 V/s x 0.05 s
        # the slew-limited ramp 0, 10, 20, 30 V; a command late for its sample (a stall of this
        # VM) holds the last voltage one sample longer, so a step may repeat
        ramp = [m.u_applied[0] for m in received[:10]]
        assert ramp[0] == 0.0 and 30.0 in ramp, ramp
        assert all(b - a in (0.0, 10.0) for a, b in zip(ramp, ramp[1:ramp.index(30.0) + 1])), ramp
        # above v_max: clamped, the driver keeps 30 V
        volts[0] = 45.0
        clamped = b.counters.clamped
        mark = len(outputs)
        spin_until(lambda: len(outputs) >= mark + 4, 2.0, 'no outputs at 45 V')
        assert b.counters.clamped > clamped
        assert all(m.u_applied[0] == 30.0 for m in outputs[mark:])
        assert driver.held.value == 30.0
        # the driver stops: the bridge goes stale, then sends the safe command (the exact
        # N-period bound is the core's, tested with a synthetic clock above; wall-clock bounds
        # are not asserted on this shared machine)
        executor.remove_node(driver)
        driver.destroy_node()
        nodes.remove(driver)
        last = b._last_data
        spin_until(lambda: b.stale, 2.0, 'never went stale')
        assert b.stale_since - last >= b.config.stale_periods * b.config.period
        mark = len(sent)
        spin_until(lambda: len(sent) >= mark + 2, 2.0, 'no safe command')
        assert all(m.data.tolist() == [0.0] for m in sent[mark:])
        spin_until(lambda: any(s.level == DiagnosticStatus.ERROR for d in diagnostics
                               for s in d.status if s.name.endswith('motor_bridge')), 2.0,
                   'no ERROR on /diagnostics')
        assert b.counters.stale_events == 1 and b.counters.safe_commands >= 2
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def test_a_flood_of_absurd_commands_never_reaches_the_driver_outside_the_limits():
    # Issue acceptance: out-of-range, NaN and infinite commands flooded into the bridge; every
    # voltage on the driver's topic stays finite and inside [v_min, v_max]
    rclpy = pytest.importorskip('rclpy')
    from fda_msgs.msg import ControlCommand, PlantOutput
    from fda_plant.bridge_node import BridgeNode
    from fda_ros.executor import make_executor
    from fda_ros.qos import DRIVER_QOS
    from fda_ros.qos import RELIABLE
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    rclpy.init(args=['--ros-args', '-p', 'motor_bridge:period:=0.05',
                     '-p', 'motor_bridge:rate_limit:=0.0',
                     '-p', 'motor_bridge:stale_periods:=1000',
                     '-p', 'motor_bridge:v_min:=-24.0', '-p', 'motor_bridge:v_max:=48.0'])
    nodes = []
    try:
        node = BridgeNode()
        flooder = Node('regulator')          # the flood comes under the regulator's own name
        sensor = Node('motor_driver')
        nodes = [node, flooder, sensor]
        sent, outputs = [], []
        commands = flooder.create_publisher(ControlCommand, 'regulator/command', RELIABLE)
        states = sensor.create_publisher(JointState, 'joint_states', DRIVER_QOS)
        sensor.create_subscription(Float64MultiArray, 'voltage_controller/commands',
                                   sent.append, DRIVER_QOS)
        flooder.create_subscription(PlantOutput, 'plant/output', outputs.append, RELIABLE)
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)
        rng = np.random.default_rng(7)
        absurd = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e6, -1e6, 49.0, -25.0]
        values = [float(v) for v in rng.choice(absurd + list(rng.uniform(-24, 48, 9)), 3000)]
        deadline = time.monotonic() + 20.0
        for i, v in enumerate(values):
            if i % 100 == 0:                 # samples keep coming, so the data is never stale
                states.publish(JointState(name=[JOINT], velocity=[10.0]))
            u = [v] if i % 50 else []        # and now and then an empty command
            commands.publish(ControlCommand(step=i, u=u))
            executor.spin_once(timeout_sec=0.0)
        while len(sent) < len(values) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        c = node.bridge.counters
        assert len(sent) >= 0.9 * len(values)        # the flood arrived (reliable, depth 1000)
        volts = np.array([m.data[0] for m in sent])
        assert np.all(np.isfinite(volts))
        assert volts.min() >= -24.0 and volts.max() <= 48.0
        assert c.nonfinite_commands > 0 and c.clamped > 0
        assert c.safe_commands >= c.nonfinite_commands
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def test_commands_that_stop_give_the_safe_command_until_they_return():
    b = bridge(period=0.01, rate_limit=0.0, command_timeout_periods=5)
    b.on_joint_state([JOINT], [0.0], 0.0)
    assert b.lost_command(1.0) is None                  # no command yet: nothing to watch
    b.command(24.0, 0.005, step=0)                      # held for the next sample
    assert b.lost_command(1.0) is None
    b.on_joint_state([JOINT], [0.0], 0.0099)
    assert b.release_first(0.010) == 24.0
    assert b.lost_command(0.059) is None and not b.command_lost
    assert b.lost_command(0.061) == 0.0 and b.command_lost   # the end of a run, say
    assert b.lost_command(0.071) == 0.0 and b.counters.command_losses == 1
    b.on_joint_state([JOINT], [0.0], 0.075)             # (fresh data, so not stale)
    assert b.command_mode == MODE_SAFE and b.counters.safe_samples == 1
    assert b.command(24.0, 0.08, step=1) == 24.0        # commands return: applied again
    assert not b.command_lost and b.counters.command_recoveries == 1
    b.on_joint_state([JOINT], [0.0], 0.085)
    assert b.command_mode == MODE_COMMANDED and b.counters.safe_samples == 1
    with pytest.raises(ValueError):
        BridgeConfig(command_timeout_periods=0)


def test_bridge_node_stops_the_motor_when_commands_stop_and_when_it_closes():
    rclpy = pytest.importorskip('rclpy')
    from fda_msgs.msg import ControlCommand, PlantOutput
    from fda_plant.bridge_node import BridgeNode
    from fda_ros.executor import make_executor
    from fda_plant.motor_driver_node import MotorDriverNode
    from fda_ros.qos import DRIVER_QOS
    from fda_ros.qos import RELIABLE
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    rclpy.init(args=['--ros-args', '-p', 'motor_driver:rate:=20.0',
                     '-p', 'motor_bridge:period:=0.05', '-p', 'motor_bridge:start_delay:=0.0',
                     '-p', 'motor_bridge:rate_limit:=0.0', '-p', 'motor_bridge:stale_periods:=20',
                     '-p', 'motor_bridge:command_timeout_periods:=4'])
    nodes = []
    try:
        driver, node, probe = MotorDriverNode(), BridgeNode(), Node('regulator')
        nodes = [driver, node, probe]
        sent, answering = [], [True]
        regulator = probe.create_publisher(ControlCommand, 'regulator/command', RELIABLE)

        def answer(msg):
            if answering[0]:
                regulator.publish(ControlCommand(step=msg.step, u=[20.0]))
        probe.create_subscription(PlantOutput, 'plant/output', answer, RELIABLE)
        probe.create_subscription(Float64MultiArray, 'voltage_controller/commands',
                                  sent.append, DRIVER_QOS)
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)

        def spin_until(done, timeout, what):
            spin_executor_until(executor, done, timeout, what)
        spin_until(lambda: driver.held.value == 20.0, 5.0, 'no command through')
        answering[0] = False                    # the regulator falls silent (end of a run)
        spin_until(lambda: node.bridge.command_lost, 3.0, 'no command loss')
        spin_until(lambda: driver.held.value == 0.0, 2.0, 'the driver kept its voltage')
        assert node.bridge.counters.command_losses == 1
        answering[0] = True                     # it answers again: commands resume
        spin_until(lambda: driver.held.value == 20.0, 3.0, 'no resume')
        assert not node.bridge.command_lost and node.bridge.counters.command_recoveries == 1
        mark = len(sent)
        node.close()                            # the bridge stops: 0 V, whatever it held
        spin_until(lambda: len(sent) > mark and driver.held.value == 0.0, 2.0, 'no stop command')
        assert all(m.data.tolist() == [0.0] for m in sent[mark:])
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
