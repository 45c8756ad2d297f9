"""fda_ros.endpoints: the answer to re-sent samples, on real DDS."""
import time

import pytest

rclpy = pytest.importorskip('rclpy')


class FakePublisher:
    def __init__(self):
        self.sent = []

    def publish(self, msg):
        self.sent.append(msg)


def test_answer_repeats_only_for_a_copy_received_after_it_went_out():
    from fda_ros.endpoints import Answer
    pub = FakePublisher()
    answer = Answer(pub)
    assert not answer.repeat(None) and pub.sent == []      # nothing answered yet
    before = time.time_ns()
    answer.publish('u(0)')
    assert not answer.repeat(before)                       # queued before: already answered
    assert answer.repeat(time.time_ns() + 1)               # came in after: maybe lost
    assert answer.repeat(None)                             # unknown (a direct call): answer
    assert pub.sent == ['u(0)'] * 3


def _spin_until(executor, done, timeout, what):
    start = time.monotonic()
    while not done():
        executor.spin_once(timeout_sec=0.02)
        assert time.monotonic() - start < timeout, what


def _regulator():
    from fda_msgs.msg import ControlCommand
    from fda_ros.qos import command_qos
    from fda_regulator.regulator_node import RegulatorNode
    return RegulatorNode(), ControlCommand, 'regulator/command', command_qos()


def _detector():
    from fda_diagnosis.detector_node import DetectorNode
    from fda_msgs.msg import FaultStatus
    from fda_ros.qos import RELIABLE
    return DetectorNode(), FaultStatus, 'diagnosis/fault_status', RELIABLE


@pytest.mark.parametrize('executor_kind', ['lean', 'stock'])
@pytest.mark.parametrize('make_node', [_regulator, _detector], ids=['regulator', 'detector'])
def test_a_backlog_of_re_sent_samples_gets_one_answer_and_a_later_re_send_another(
        tmp_path, monkeypatch, executor_kind, make_node):
    # Until the first command a motor bridge re-sends y(0) every sample. While a node is not
    # spinning yet they queue in its reader; answering each once it spins made the real steps
    # behind them late (a CI failure: 264 answers to step 0, then 22 deadline misses in a
    # row). A re-send received after the answer went out is answered again: the answer may
    # have been lost.
    from fda_msgs.msg import FaultStatus, PlantOutput
    from fda_ros.executor import make_executor
    from fda_ros.qos import RELIABLE
    from rclpy.node import Node
    from rclpy.serialization import serialize_message

    monkeypatch.setenv('FDA_EXECUTOR', executor_kind)
    scenario = tmp_path / 's.yaml'
    scenario.write_text('steps: 50\n')
    rclpy.init(args=['--ros-args', '-p', f'scenario:={scenario}'])
    nodes = []
    try:
        node, answer_type, answer_topic, answer_qos = make_node()
        probe = Node('probe')
        nodes = [node, probe]
        outputs = probe.create_publisher(PlantOutput, 'plant/output', RELIABLE)
        statuses = probe.create_publisher(FaultStatus, 'diagnosis/fault_status', RELIABLE)
        answers = []
        probe.create_subscription(answer_type, answer_topic, answers.append, answer_qos)
        deadline = time.monotonic() + 30
        while outputs.get_subscription_count() == 0:
            time.sleep(0.01)      # discovery runs in DDS's threads: nothing spins here
            assert time.monotonic() < deadline, 'node not matched'
        # the regulator also waits for the fault status of step 0
        statuses.publish(FaultStatus(step=0, first_alarm_step=-1, y_desired=[0.0]))
        for _ in range(100):      # y(0), sent 100 times before the node spins
            outputs.publish(PlantOutput(step=0, y=[0.0], u_applied=[0.0]))
        time.sleep(0.2)
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)
        _spin_until(executor, lambda: len(ours(answers, node)) >= 1, 30, 'no answer to y(0)')
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        assert [a.step for a in ours(answers, node)] == [0] and node.next_step == 1
        outputs.publish(PlantOutput(step=0, y=[0.0], u_applied=[0.0]))   # the answer lost?
        _spin_until(executor, lambda: len(ours(answers, node)) == 2, 30,
                    'a later re-send unanswered')
        first, again = ours(answers, node)
        assert serialize_message(again) == serialize_message(first)   # (its metric is NaN)
        node.on_output(PlantOutput(step=0, y=[0.0], u_applied=[0.0]))   # a direct call
        _spin_until(executor, lambda: len(ours(answers, node)) == 3, 30,
                    'a direct re-send unanswered')
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def ours(answers, node):
    """The answers the node under test published (the probe's own fault status excluded)."""
    from fda_msgs.msg import FaultStatus
    return [a for a in answers if not (isinstance(a, FaultStatus) and a.detector == '')]
