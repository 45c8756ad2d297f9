"""fda_ros.parameters: the scenario fields a node runs on, as read-only ROS parameters, read
through rclpy's parameter services the way ``ros2 param list/get`` does."""
import time

import pytest

rclpy = pytest.importorskip('rclpy')

SCENARIO = 'steps: 20\ndetector: {type: tracking_abs, window: 7, threshold: 3.0e-4}\n'


def test_scenario_fields_flatten_to_ros_values():
    from fda_ros.parameters import scenario_fields
    fields = scenario_fields({
        'law': 'search', 'a': 10.0, 'warmup': None, 'layers': [2, 30, 1],
        'u_limits': [-1.5, 2], 'inputs': ['y(k)', 'u(k)'], 'uncertainty': [],
        'y_initial': [[0.0, 0.1], [0.2]],
        'estimator': {'type': 'lmbr', 'regularization': True},
        'failures': [{'T': 125, 'expression': '0.1*y(k)'}, {'T': 430}]})
    assert fields == {
        'law': ('law', 'search'), 'a': ('a', 10.0), 'warmup': ('warmup', ''),
        'layers': ('layers', [2, 30, 1]), 'u_limits': ('u_limits', [-1.5, 2.0]),
        'inputs': ('inputs', ['y(k)', 'u(k)']), 'uncertainty': ('uncertainty', '[]'),
        'y_initial': ('y_initial', '[[0.0, 0.1], [0.2]]'),
        'estimator.type': ('estimator.type', 'lmbr'),
        'estimator.regularization': ('estimator.regularization', True),
        'failures.0.T': ('failures.0.T', 125),
        'failures.0.expression': ('failures.0.expression', '0.1*y(k)'),
        'failures.1.T': ('failures.1.T', 430)}


class Spin:
    """The node under test on the project's executor (which serves services but no clients),
    the probe with its parameter client on rclpy's stock one."""

    def __init__(self, node, probe):
        from fda_ros.executor import make_executor
        from rclpy.executors import SingleThreadedExecutor
        self.node_executor, self.probe_executor = make_executor(), SingleThreadedExecutor()
        self.node_executor.add_node(node)
        self.probe_executor.add_node(probe)

    def once(self):
        self.node_executor.spin_once(timeout_sec=0.01)
        self.probe_executor.spin_once(timeout_sec=0.01)

    def until(self, done, what, timeout=30.0):
        start = time.monotonic()
        while not done():
            self.once()
            assert time.monotonic() - start < timeout, what

    def call(self, future, what):
        self.until(future.done, what)
        return future.result()


def test_a_running_detector_shows_its_threshold_through_the_parameter_service(tmp_path):
    from fda_diagnosis.detector_node import DetectorNode
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.node import Node
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import qos_profile_parameter_events
    scenario = tmp_path / 's.yaml'
    scenario.write_text(SCENARIO)
    rclpy.init(args=['--ros-args', '-p', f'scenario:={scenario}'])
    nodes = []
    try:
        probe = Node('param_probe')
        events = []
        probe.create_subscription(ParameterEvent, '/parameter_events', events.append,
                                  qos_profile_parameter_events)
        nodes.append(probe)
        detector = DetectorNode()
        nodes.append(detector)
        spin = Spin(detector, probe)
        client = AsyncParameterClient(probe, 'detector')
        spin.until(client.services_are_ready, 'parameter services not found')
        names = spin.call(client.list_parameters(), 'list').result.names
        assert {'threshold', 'window', 'type', 'evaluate_every', 'scenario'} <= set(names)
        got = spin.call(client.get_parameters(['threshold', 'window', 'type']), 'get')
        assert [parameter_value_to_python(v) for v in got.values] == [3.0e-4, 7, 'tracking_abs']
        refused = spin.call(client.set_parameters([Parameter('threshold', value=1.0)]),
                            'set').results[0]
        assert not refused.successful and 'read-only' in refused.reason
        described = spin.call(client.describe_parameters(['threshold']), 'describe')
        assert described.descriptors[0].read_only
        assert 'detector.threshold' in described.descriptors[0].description
        spin.until(lambda: any(e.node == '/detector' and 'threshold' in {
            p.name for p in e.new_parameters} for e in events), 'no /parameter_events')
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


def test_a_scenario_field_set_from_outside_the_scenario_is_refused(tmp_path):
    from fda_core.errors import ParameterError
    from fda_diagnosis.detector_node import DetectorNode
    scenario = tmp_path / 's.yaml'
    scenario.write_text(SCENARIO)
    rclpy.init(args=['--ros-args', '-p', f'scenario:={scenario}', '-p', 'threshold:=0.5'])
    try:
        with pytest.raises(ParameterError, match=r'threshold.*scenario field detector\.threshold'
                                                 r'.*set it there'):
            DetectorNode()
    finally:
        rclpy.try_shutdown()
