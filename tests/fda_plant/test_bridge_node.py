"""The generic bridge node (fda_plant.bridge_node with a bridge params file): its setup from the
file and the parameters, the example files of config/bridges, the pendulum driven through it,
and a bad file refused in one line with exit code 2."""
import math
import pathlib
import subprocess

import numpy as np
import pytest
import yaml
from fda_core.errors import FdaError, ParameterError, ScenarioError
from fda_plant.bridge import BridgeConfig, bridge_setup
from fda_plant.bridge_channels import read_bridge_file
from fda_plant.pendulum import PendulumParams
from spinning import spin_executor_until

ROOT = pathlib.Path(__file__).resolve().parents[2]
BRIDGES = ROOT / 'config' / 'bridges'
PENDULUM = BRIDGES / 'pendulum.yaml'


def defaults() -> dict:
    pytest.importorskip('rclpy')
    from fda_plant.bridge_node import DEFAULTS
    return dict(DEFAULTS)


def setup_of(**values):
    d = defaults()
    return bridge_setup({**d, **values}, defaults=d)


def pendulum_file(tmp_path, change) -> pathlib.Path:
    """A copy of pendulum.yaml with ``change(content)`` applied."""
    content = yaml.safe_load(PENDULUM.read_text())
    change(content)
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(content))
    return path


def test_the_dc_motor_file_is_the_motor_bridge():
    file = read_bridge_file(BRIDGES / 'dc_motor.yaml')
    assert file.config == BridgeConfig().channels
    motor, generic = setup_of(), setup_of(config=str(BRIDGES / 'dc_motor.yaml'))
    assert motor.motor == BridgeConfig() and generic.motor is None
    assert generic.config == motor.config
    topics = (motor.state_topic, motor.command_topic)
    assert (generic.state_topic, generic.command_topic) == topics


def test_the_pendulum_file_reads_the_angle_and_sends_the_torque():
    file = read_bridge_file(PENDULUM)
    config = file.config
    (angle,), (torque,) = config.outputs, config.inputs
    assert (angle.joint, angle.field, angle.units) == ('pendulum_joint', 'position', 'deg')
    assert angle.convert(math.pi / 2) == pytest.approx(90.0)
    tau_max = PendulumParams().tau_max
    assert -tau_max <= torque.limits[0] < torque.limits[1] <= tau_max and torque.slew_rate > 0
    assert config.period == 0.02     # 50 Hz: the driver runs at the bridge's rate (rate:=50)
    assert (file.state_topic, file.command_topic) == ('joint_states',
                                                      'effort_controller/commands')


def _array_outputs(content):
    del content['bridge']['state_topic']
    content['bridge']['outputs'] = [{'source': 'array', 'index': 0}]


def test_the_file_or_the_parameters_name_the_topics_and_nothing_is_given_twice(tmp_path):
    bare = pendulum_file(tmp_path, lambda c: [c['bridge'].pop(k) for k in ('state_topic',
                                                                           'command_topic')])
    setup = setup_of(config=str(bare), command_topic='torque/commands')
    assert (setup.state_topic, setup.command_topic) == ('joint_states', 'torque/commands')
    # the file's topic wins over a default; the same topic in both places is no conflict
    same = setup_of(config=str(PENDULUM), command_topic='effort_controller/commands')
    assert same.command_topic == 'effort_controller/commands'
    with pytest.raises(ParameterError, match='parameter command_topic: .*bridge.command_topic'):
        setup_of(config=str(PENDULUM), command_topic='other/commands')
    # with a file, the channels and timing are the file's alone
    for name, value in (('v_max', 24.0), ('period', 0.02), ('joint', 'spindle')):
        with pytest.raises(ParameterError, match=f'^parameter {name}: .*pendulum.yaml'):
            setup_of(config=str(PENDULUM), **{name: value})
    # array channels name the topic of their array
    array = pendulum_file(tmp_path, _array_outputs)
    with pytest.raises(ScenarioError, match=r'robot.yaml: bridge.state_topic: missing'):
        setup_of(config=str(array))
    assert setup_of(config=str(array), joint_states_topic='sensors').state_topic == 'sensors'
    with pytest.raises(FdaError, match='^parameters: need finite v_min < v_max'):
        setup_of(v_min=5.0, v_max=5.0)


@pytest.mark.parametrize('text, field', [
    ('bridge: {outputs: [{joint: j}], inputs: [{limits: [0, 1]}]}\nbrigde: {}\n', 'brigde'),
    ('excite: {}\n', 'excite'),
    ('bridge:\n', 'bridge'),
    ('bridge: {state_topic: "joint states", outputs: [{joint: j}], inputs: [{limits: [0, 1]}]}',
     'bridge.state_topic'),
    ('bridge: {command_topic: 3, outputs: [{joint: j}], inputs: [{limits: [0, 1]}]}',
     'bridge.command_topic'),
    ('bridge: [outputs]\n', 'bridge'),
])
def test_a_bad_bridge_file_names_the_field(tmp_path, text, field):
    path = tmp_path / 'robot.yaml'
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        read_bridge_file(str(path))
    assert (info.value.path, info.value.field) == (str(path), field), str(info.value)
    (tmp_path / 'empty.yaml').write_text('# nothing\n')
    with pytest.raises(FdaError, match='empty.yaml: empty bridge params file'):
        read_bridge_file(str(tmp_path / 'empty.yaml'))


# -- the executable ----------------------------------------------------------------------------
def bridge_exe() -> str:
    from ament_index_python.packages import get_package_prefix
    return str(pathlib.Path(get_package_prefix('fda_plant')) / 'lib' / 'fda_plant' / 'bridge')


def _drop_joint(c):
    del c['bridge']['outputs'][0]['joint']


def _bad_unit(c):
    c['bridge']['outputs'][0]['units'] = 'furlong'


def _limits_reversed(c):
    c['bridge']['inputs'][0]['limits'] = [4.0, -4.0]


def _unknown_field(c):
    c['bridge']['outputs'][0]['colour'] = 'red'


@pytest.mark.parametrize('change, field, reason', [
    (_drop_joint, 'bridge.outputs[0].joint', 'names its joint'),
    (_bad_unit, 'bridge.outputs[0].units', "cannot convert rad to 'furlong'"),
    (_limits_reversed, 'bridge.inputs[0].limits', 'need min < max'),
    (_unknown_field, 'bridge.outputs[0].colour', 'unknown key'),
], ids=['missing joint', 'unit', 'limits', 'unknown field'])
def test_the_bridge_exe_refuses_a_bad_file_in_one_line(tmp_path, change, field, reason):
    path = pendulum_file(tmp_path, change)
    proc = subprocess.run([bridge_exe(), '--ros-args', '-p', f'config:={path}'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith('error:')]
    assert len(errors) == 1, proc.stderr
    assert errors[0].startswith(f'error: {path}: {field}: ') and reason in errors[0], errors
    assert 'Traceback' not in proc.stderr


# -- the pendulum through the bridge, in one process -------------------------------------------
def test_the_bridge_drives_the_pendulum_driver_with_the_pendulum_file():
    rclpy = pytest.importorskip('rclpy')
    from fda_msgs.msg import ControlCommand, PlantOutput
    from fda_plant.bridge import ChannelBridge
    from fda_plant.bridge_node import BridgeNode
    from fda_plant.pendulum_driver_node import PendulumDriverNode
    from fda_ros.executor import make_executor
    from fda_ros.qos import DRIVER_QOS, RELIABLE
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    # damped well (b = 1.5 N*m*s/rad: a damping ratio near 0.9 at the steady angle) so that
    # the pendulum settles within a second or two instead of the default's 20 s
    rclpy.init(args=['--ros-args', '-p', f'bridge:config:={PENDULUM}',
                     '-p', 'bridge:command_publisher:=torque_regulator',
                     '-p', 'pendulum_driver:damping:=1.5', '-p', 'pendulum_driver:rate:=50.0'])
    nodes = []
    try:
        driver = PendulumDriverNode()
        node = BridgeNode(name='bridge')
        probe = Node('torque_regulator')
        nodes = [driver, node, probe]
        assert isinstance(node.bridge, ChannelBridge) and node.bridge is node.core
        torque = node.core.config.inputs[0]
        low, high = torque.limits
        asked = high + 2.0              # above the file's limit: the bridge clamps it
        outputs, states = [], {}
        regulator = probe.create_publisher(ControlCommand, 'regulator/command', RELIABLE)

        def answer(msg):          # the regulator: a constant torque answers every sample
            outputs.append(msg)
            regulator.publish(ControlCommand(step=msg.step, u=[asked]))
        probe.create_subscription(PlantOutput, 'plant/output', answer, RELIABLE)
        probe.create_subscription(
            JointState, 'joint_states',
            lambda m: states.__setitem__((m.header.stamp.sec, m.header.stamp.nanosec),
                                         m.position[0]), DRIVER_QOS)
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)
        params = driver.pendulum.params
        target = math.degrees(math.asin(high / params.gravity_torque))   # sin θ = τ / (m g l)

        def settled():
            last = [m.y[0] for m in outputs[-50:] if m.command_step >= 0]
            return len(last) == 50 and all(abs(y - target) < 0.08 for y in last)
        spin_executor_until(executor, settled, 60.0, f'not settled at {target:.2f} deg: '
                            f'{[round(m.y[0], 2) for m in outputs[-5:]]}')
        commanded = [m for m in outputs if m.command_step >= 0]
        assert all(m.dt == 0.02 and len(m.y) == len(m.u_applied) == 1 for m in outputs)
        # y is the joint's angle in the file's degrees: the sample the driver stamped
        assert node.core.config.outputs[0].units == 'deg'
        matched = [(m.y[0], states[m.header.stamp.sec, m.header.stamp.nanosec])
                   for m in outputs if (m.header.stamp.sec, m.header.stamp.nanosec) in states]
        assert len(matched) > 0.5 * len(outputs)
        assert all(y == pytest.approx(math.degrees(p), abs=1e-9) for y, p in matched)
        # u_applied: the clamped command, reached at the slew rate from 0 N*m
        applied = np.array([m.u_applied[0] for m in commanded])
        assert applied[-1] == high and node.core.counters.clamped > 0
        assert np.all(np.diff(applied) <= torque.max_step(0.02) + 1e-12)
        assert applied.min() >= low
        assert np.mean([m.y[0] for m in outputs[-50:]]) == pytest.approx(target, abs=0.1)
        assert driver.held.value == high
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def test_several_joint_channels_each_in_its_units(tmp_path):
    rclpy = pytest.importorskip('rclpy')
    from fda_msgs.msg import ControlCommand, PlantOutput
    from fda_plant.bridge_node import BridgeNode
    from fda_plant.pendulum_driver_node import PendulumDriverNode
    from fda_ros.executor import make_executor
    from fda_ros.qos import DRIVER_QOS, RELIABLE
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    path = pendulum_file(tmp_path, lambda c: c['bridge']['outputs'].extend([
        {'joint': 'pendulum_joint', 'field': 'velocity', 'units': 'deg_s', 'name': 'rate'},
        {'joint': 'pendulum_joint', 'field': 'effort', 'units': 'mNm'}]))
    rclpy.init(args=['--ros-args', '-p', f'bridge:config:={path}',
                     '-p', 'bridge:start_delay:=0.0'])
    nodes = []
    try:
        driver, node, probe = PendulumDriverNode(), BridgeNode(name='bridge'), Node('regulator')
        nodes = [driver, node, probe]
        outputs, states = [], {}
        regulator = probe.create_publisher(ControlCommand, 'regulator/command', RELIABLE)

        def answer(msg):
            outputs.append(msg)
            regulator.publish(ControlCommand(step=msg.step, u=[1.0]))
        probe.create_subscription(PlantOutput, 'plant/output', answer, RELIABLE)
        probe.create_subscription(
            JointState, 'joint_states', lambda m: states.__setitem__(
                (m.header.stamp.sec, m.header.stamp.nanosec), m), DRIVER_QOS)
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)
        spin_executor_until(executor, lambda: sum(m.command_step >= 0 for m in outputs) >= 30,
                            30.0, f'{len(outputs)} outputs')
        matched = [(m.y, states[key]) for m in outputs
                   if (key := (m.header.stamp.sec, m.header.stamp.nanosec)) in states]
        assert matched and all(len(m.y) == 3 for m in outputs)
        for y, s in matched:
            assert list(y) == pytest.approx([math.degrees(s.position[0]),
                                             math.degrees(s.velocity[0]),
                                             1e3 * s.effort[0]], abs=1e-9)
        assert any(abs(y[2] - 1e3) < 1e-9 for y, _ in matched)   # 1 N*m applied, in mN*m
        level, message, values = node._health()
        assert {'angle', 'rate', 'y[2]', 'torque', 'malformed_commands', 'short_array'} <= set(
            values) and values['torque'] == '1.000'
        assert ' deg, ' in message and 'at 1.0 N*m' in message, message
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


ARRAY_BRIDGE = """\
bridge:
  state_topic: sensors
  command_topic: actuators/commands
  outputs:
    - {source: array, index: 1, raw_units: rad, units: deg}
    - {source: array, index: 0, scale: 2.0, offset: 1.0, units: V}
  inputs:
    - {index: 1, limits: [-1.0, 1.0], scale: 10.0}
    - {index: 0, limits: [0.0, 5.0]}
  period: 0.05
  stale_periods: 20
"""


def test_array_channels_in_and_out(tmp_path):
    rclpy = pytest.importorskip('rclpy')
    from fda_msgs.msg import ControlCommand, PlantOutput
    from fda_plant.bridge_node import BridgeNode
    from fda_ros.executor import make_executor
    from fda_ros.qos import DRIVER_QOS, RELIABLE
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    path = tmp_path / 'arrays.yaml'
    path.write_text(ARRAY_BRIDGE)
    rclpy.init(args=['--ros-args', '-p', f'bridge:config:={path}',
                     '-p', 'bridge:start_delay:=0.0'])
    nodes = []
    try:
        node, probe = BridgeNode(name='bridge'), Node('regulator')
        nodes = [node, probe]
        outputs, sent = [], []
        regulator = probe.create_publisher(ControlCommand, 'regulator/command', RELIABLE)
        sensors = probe.create_publisher(Float64MultiArray, 'sensors', DRIVER_QOS)

        def answer(msg):
            outputs.append(msg)
            regulator.publish(ControlCommand(step=msg.step, u=[2.0, 7.0]))   # both clamped
        probe.create_subscription(PlantOutput, 'plant/output', answer, RELIABLE)
        probe.create_subscription(Float64MultiArray, 'actuators/commands', sent.append,
                                  DRIVER_QOS)
        probe.create_timer(0.05, lambda: sensors.publish(
            Float64MultiArray(data=[3.0, math.pi / 4, 9.0])))
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)
        spin_executor_until(executor, lambda: sum(m.command_step >= 0 for m in outputs) >= 5,
                            30.0, f'{len(outputs)} outputs, {len(sent)} commands')
        assert all(list(m.y) == pytest.approx([45.0, 7.0]) for m in outputs)
        assert all(m.header.stamp.sec > 0 for m in outputs)          # stamped on arrival
        assert list(outputs[-1].u_applied) == [1.0, 5.0]
        assert sent[-1].data.tolist() == [5.0, 10.0]     # u_1 at element 0, 10 u_0 at 1
        node.close()
        spin_executor_until(executor, lambda: sent[-1].data.tolist() == [0.0, 0.0], 5.0,
                            'no stop command')
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
