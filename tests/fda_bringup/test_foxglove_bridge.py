"""The Foxglove live view: schemas and channels of the pure module, the WebSocket protocol as a
client speaks it (serverInfo, advertise, subscribe, binary messageData), and the bridge node
spun in-process with a lock-step graph while a client decodes plant/output."""
import json
import pathlib
import socket
import subprocess
import time

import pytest

from fda_bringup.foxglove_bridge import LIVE_TOPICS, ClientDemand, LiveView, ros2msg_schema
from fda_ros.topics import TYPES

websockets = pytest.importorskip('websockets')
from foxglove_client import TIMEOUT, Client  # noqa: E402

SCENARIO = '''
name: foxglove_live
steps: {steps}
seed: 3
failures:
  - {{T: 40, expression: '0.5*sin(y(k)*y(k-1))'}}
'''


def test_the_schema_of_a_type_has_its_fields_and_its_dependencies():
    text = ros2msg_schema('fda_msgs/msg/PlantOutput')
    first, *deps = text.split('=' * 80 + '\n')
    assert 'std_msgs/Header header' in first and 'uint64 step' in first
    assert 'float64[] y' in first and 'float64[] u_applied' in first
    assert 'uint8 COMMANDED=1' in first
    assert [d.splitlines()[0] for d in deps] == ['MSG: std_msgs/Header',
                                                 'MSG: builtin_interfaces/Time']
    assert 'builtin_interfaces/Time stamp' in deps[0] and 'uint32 nanosec' in deps[1]
    health = ros2msg_schema('diagnostic_msgs/msg/DiagnosticArray')
    assert 'MSG: diagnostic_msgs/DiagnosticStatus' in health
    assert 'MSG: diagnostic_msgs/KeyValue' in health


def test_every_fda_topic_is_a_live_topic():
    assert TYPES.items() <= LIVE_TOPICS.items()
    assert LIVE_TOPICS['regulator/emergency'] == 'diagnostic_msgs/msg/DiagnosticStatus'
    assert LIVE_TOPICS['diagnostics'] == 'diagnostic_msgs/msg/DiagnosticArray'
    for msgtype in LIVE_TOPICS.values():
        assert ros2msg_schema(msgtype)


class _Ref:
    def __init__(self, id, topic=''):
        self.id, self.topic = id, topic


def test_demand_follows_subscriptions_of_every_client():
    demand = ClientDemand()
    demand.on_subscribe(_Ref(1), _Ref(10, '/plant/output'))
    demand.on_subscribe(_Ref(2), _Ref(10, '/plant/output'))
    demand.on_subscribe(_Ref(2), _Ref(11, '/regulator/state'))
    assert demand.topics() == {'/plant/output', '/regulator/state'} and demand.clients() == 2
    demand.on_unsubscribe(_Ref(2), _Ref(10, '/plant/output'))
    demand.on_unsubscribe(_Ref(2), _Ref(11, '/regulator/state'))
    assert demand.topics() == {'/plant/output'} and demand.clients() == 1
    demand.on_unsubscribe(_Ref(1), _Ref(10, '/plant/output'))
    demand.on_unsubscribe(_Ref(1), _Ref(10, '/plant/output'))   # twice: no harm
    assert demand.topics() == frozenset() and demand.clients() == 0


def test_a_logged_message_reaches_a_subscribed_client_unchanged():
    topics = {'/plant/output': 'fda_msgs/msg/PlantOutput',
              '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
    view = LiveView(topics, port=0)
    try:
        client = Client(view.url, '/plant/output', count=1)
        client.start()
        assert client.subscribed.wait(TIMEOUT) and client.error is None
        deadline = time.monotonic() + TIMEOUT
        while view.changes(set()) != (['/plant/output'], []) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert view.changes({'/diagnostics'}) == (['/plant/output'], ['/diagnostics'])
        raw = b'\x00\x01\x00\x00' + bytes(range(40))
        while client.is_alive() and time.monotonic() < deadline:
            view.log('/plant/output', raw, 1_234_567_890)
            time.sleep(0.05)
        client.join(TIMEOUT)
    finally:
        view.close()
    assert client.error is None, client.error
    assert client.server_info['op'] == 'serverInfo'
    assert {c['topic'] for c in client.channels} == set(topics)
    assert client.frames[0] == (Client.SUBSCRIPTION, 1_234_567_890, raw)


def test_a_taken_port_is_refused():
    view = LiveView({'/plant/output': 'fda_msgs/msg/PlantOutput'}, port=0)
    try:
        with pytest.raises(RuntimeError, match='in use'):
            LiveView({'/plant/output': 'fda_msgs/msg/PlantOutput'}, port=view.port)
    finally:
        view.close()


def test_the_bridge_exe_refuses_a_taken_port_in_one_line():
    pytest.importorskip('rclpy')
    from ament_index_python.packages import get_package_prefix
    exe = (pathlib.Path(get_package_prefix('fda_bringup')) / 'lib' / 'fda_bringup'
           / 'foxglove_bridge')
    with socket.socket() as held:
        held.bind(('127.0.0.1', 0))
        held.listen()
        port = held.getsockname()[1]
        proc = subprocess.run([str(exe), '--ros-args', '-p', f'port:={port}'],
                              capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert 'parameter port: cannot serve on 127.0.0.1' in proc.stderr
    assert 'Traceback' not in proc.stderr


def _check_advertised(channels) -> None:
    """Every live topic is advertised, with its ros2msg schema and cdr messages."""
    advertised = {c['topic']: c for c in channels}
    assert set(advertised) == {'/' + t for t in LIVE_TOPICS}
    for topic, msgtype in LIVE_TOPICS.items():
        channel = advertised['/' + topic]
        assert (channel['encoding'], channel['schemaEncoding']) == ('cdr', 'ros2msg')
        assert channel['schemaName'] == msgtype
        assert channel['schema'] == ros2msg_schema(msgtype)


def _spin(executor, until, timeout: float = TIMEOUT) -> bool:
    deadline = time.monotonic() + timeout
    while not until():
        executor.spin_once(timeout_sec=0.02)
        if time.monotonic() > deadline:
            return False
    return True


def test_a_client_of_the_bridge_decodes_plant_output_of_a_lockstep_run(tmp_path):
    rclpy = pytest.importorskip('rclpy')
    import yaml
    from fda_bringup.foxglove_bridge_node import FoxgloveBridgeNode
    from fda_diagnosis.detector_node import DetectorNode
    from fda_msgs.msg import PlantOutput
    from fda_plant.plant_node import PlantNode
    from fda_regulator.regulator_node import RegulatorNode
    from fda_ros.executor import make_executor
    from rclpy.serialization import deserialize_message
    steps = 300
    scenario = tmp_path / 'live.yaml'
    scenario.write_text(SCENARIO.format(steps=steps))
    # the bridge listens to plant/output once the client subscribes to it: the third
    # subscriber the plant waits for, so the client sees the run from step 0
    params = {'plant': {'ros__parameters': {'scenario': str(scenario), 'linger': 0.0,
                                            'expected_subscribers': 3}},
              'detector': {'ros__parameters': {'scenario': str(scenario)}},
              'regulator': {'ros__parameters': {'scenario': str(scenario)}},
              'foxglove_bridge': {'ros__parameters': {'port': 0, 'demand_period': 0.02}}}
    (tmp_path / 'params.yaml').write_text(yaml.safe_dump(params))
    rclpy.init(args=['--ros-args', '--params-file', str(tmp_path / 'params.yaml')])
    executor = make_executor()
    nodes = []
    client = None
    try:
        bridge = FoxgloveBridgeNode()
        for node in (bridge, DetectorNode(), RegulatorNode(), PlantNode()):
            nodes.append(node)
            executor.add_node(node)
        _spin(executor, lambda: False, 0.3)
        idle = dict(bridge._subs), list(bridge.subscriptions), nodes[-1]._started
        client = Client(bridge.view.url, '/plant/output',
                        ends=lambda p: deserialize_message(p, PlantOutput).final)
        client.start()
        finished = _spin(executor, lambda: not client.is_alive())
        client.stop.set()
        client.join(TIMEOUT)
        dropped = _spin(executor, lambda: not bridge._subs, 5.0)   # the client has gone
    finally:
        if client is not None:
            client.stop.set()
        for node in reversed(nodes):
            if hasattr(node, 'close'):
                node.close()
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    assert idle == ({}, [], False), 'with no client the bridge subscribes to nothing'
    assert client.error is None, client.error
    assert finished, f'{len(client.frames)} messages in {TIMEOUT} s'
    _check_advertised(client.channels)
    samples = [deserialize_message(payload, PlantOutput) for _, _, payload in client.frames]
    k = [m.step for m in samples]
    assert k == sorted(k) and k[-1] == steps and samples[-1].final
    assert sorted(set(k)) == list(range(steps + 1)), 'every sample of the run came through'
    assert all(sub == Client.SUBSCRIPTION and stamp > 0 for sub, stamp, _ in client.frames)
    assert dropped, 'the bridge unsubscribes once no client wants the topic'


def _message_paths(node):
    """Every message path ('/topic.field...') of a Foxglove layout's panel configs."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ('value', 'topicToRender', 'topicPath') and isinstance(value, str):
                yield value
            else:
                yield from _message_paths(value)
    elif isinstance(node, list):
        for item in node:
            yield from _message_paths(item)


def test_the_layout_plots_fields_of_served_topics(repo_root):
    layout = json.loads((repo_root / 'docs' / 'foxglove' / 'fda.json').read_text())
    assert {'configById', 'layout', 'globalVariables', 'userNodes',
            'playbackConfig'} <= set(layout)
    paths = list(_message_paths(layout['configById']))
    assert len(paths) >= 10
    for path in paths:
        topic, _, rest = path.partition('.')
        assert topic.startswith('/') and topic[1:] in LIVE_TOPICS, path
        if rest:
            field = rest.split('.')[0].split('[')[0]
            own = ros2msg_schema(LIVE_TOPICS[topic[1:]]).split('=' * 80)[0]
            assert any(line.split()[1:2] == [field] for line in own.splitlines()
                       if line.strip()), path
    panels = set(layout['configById'])

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + leaves(
            node['second'])
    assert set(leaves(layout['layout'])) == panels
