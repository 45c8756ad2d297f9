"""Foreign publishers flooding regulator/command with plausible and absurd commands, and a
regulator that itself sends absurd ones: the plant applies only the configured regulator's
commands (publisher gid against the graph), rejects and counts the rest, and nothing
non-finite or beyond the actuator limits reaches the actuator."""
import math
import pathlib
import signal

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from fda_msgs.msg import ControlCommand, PlantOutput  # noqa: E402
from fi_graph import InProcess, Probe, finite_within, python_script, write_scenario  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent


@pytest.mark.parametrize('kind,qos', [('both', 'graph'), ('plausible', 'default')])
def test_a_flooding_foreign_publisher_changes_nothing(tmp_path, kind, qos, fault_ledger):
    from diagnostic_msgs.msg import DiagnosticStatus
    from fda_bringup.scenario import load_scenario
    from fda_bringup.simulate import simulate
    from fda_diagnosis.detector_node import DetectorNode
    from fda_plant.plant_node import PlantNode
    from fda_regulator.regulator_node import RegulatorNode

    # under a flood of ~6,000 commands/s the plant's reader takes each one, and a lock-step
    # step waits behind them (0.15 s alone on 2 cores, up to 0.5 s inside the suite): 60 steps
    # hold the claim (every u applied is the configured regulator's) at a fraction of the time
    steps = 60
    scenario = write_scenario(tmp_path, steps=steps)
    flooder = python_script(HERE / 'fi_flooder.py', kind, qos)
    try:
        with InProcess(['-p', f'scenario:={scenario}', '-p', 'linger:=0.0',
                        '-p', 'expected_subscribers:=4']) as g:
            probe = g.add(Probe())
            plant = g.add(PlantNode())
            # the flood flows before the graph starts (a lock-step run takes a fraction of a
            # second): matched to the plant, or for the default QoS heard by a probe
            if qos == 'graph':
                # matched is not enough on a loaded machine: the flood has come and been rejected
                assert g.spin(lambda: plant.sources.rejected > 0, 30.0)
            else:
                heard = []
                probe.node.create_subscription(ControlCommand, 'regulator/command',
                                               heard.append, 10)
                assert g.spin(lambda: heard, 30.0)
            g.add(DetectorNode())
            g.add(RegulatorNode())
            # the flooder listens to plant/output too: the plant starts once it is there
            done = g.spin(lambda: probe.last_step >= steps)
            rejected = plant.sources.rejected
            g.spin(lambda: any('/flooder' in s.message or any(
                kv.key == 'foreign_nodes' and '/flooder' in kv.value for kv in s.values)
                for s in probe.statuses('commands from /regulator')) or qos == 'default',
                timeout=5.0)
            watch = probe.statuses('commands from /regulator')
    finally:
        flooder.send_signal(signal.SIGINT)
        flood_out = flooder.communicate(timeout=30)[0].decode()
    published = int(flood_out.split('published')[-1]) if 'published' in flood_out else 0
    out = probe.by_step()
    offline = simulate(load_scenario(scenario))
    u = np.array([out[k].u_applied for k in range(1, steps + 1)]) if done else np.zeros(0)
    accepted = int(np.sum(u != offline['u'])) if done else -1
    nan = sum(not all(math.isfinite(v) for v in m.u_applied) for m in out.values())
    during = out[steps].foreign_commands - out[0].foreign_commands if done else 0
    fault_ledger.record(f'foreign flood: {kind} commands, {qos} QoS', survived=done and (
        accepted == 0), nan_to_actuator=nan, foreign_accepted=max(accepted, 0),
        detail=f'{published} published, {rejected} rejected by the plant ({during} during the '
        f'run), run bit-for-bit {"equal" if accepted == 0 else "DIFFERENT"}')
    assert done and published > steps, flood_out
    np.testing.assert_array_equal(u, offline['u'])
    np.testing.assert_array_equal(np.array([out[k].y for k in range(steps + 1)]), offline['y'])
    assert nan == 0
    if qos == 'graph':
        # it matched the plant: rejected, counted, reported
        assert 0 < out[steps].foreign_commands <= rejected     # reported in PlantOutput
        assert plant.sources.foreign_nodes == {'/flooder'}
        levels = {s.level for s in watch}
        assert DiagnosticStatus.WARN in levels
    else:
        # rclpy's default QoS offers no deadline/liveliness: it does not even match
        assert rejected == 0


class RogueRegulator:
    """Named 'regulator' (so the plant accepts it): answers y(k) with absurd commands."""

    VALUES = (math.nan, math.inf, -math.inf, 1e300, -1e300, 7.0, -3.0, 1.0)

    def __init__(self) -> None:
        from fda_ros.qos import RELIABLE, command_qos
        from rclpy.node import Node
        self.node = Node('regulator')
        self.pub = self.node.create_publisher(ControlCommand, 'regulator/command',
                                              command_qos())
        self.node.create_subscription(PlantOutput, 'plant/output', self.on_output, RELIABLE)
        self.sent = {}

    def on_output(self, msg) -> None:
        if msg.final:
            return
        k = msg.step
        u = [self.VALUES[k % len(self.VALUES)]] if k % 11 != 5 else [1.0, 2.0]  # some wrong
        self.sent[k] = u
        self.pub.publish(ControlCommand(step=k, u=u, law='rogue'))


def test_absurd_commands_of_the_regulator_never_reach_the_actuator(tmp_path, fault_ledger):
    from fda_plant.plant_node import PlantNode
    steps = 120
    scenario = write_scenario(tmp_path, steps=steps, u_max=2.0)
    with InProcess(['-p', f'scenario:={scenario}', '-p', 'linger:=0.0',
                    '-p', 'expected_subscribers:=2', '-p', 'resend_timeout:=0.02',
                    '-p', 'command_loss_periods:=3']) as g:
        probe = g.add(Probe())
        rogue = g.add(RogueRegulator())
        plant = g.add(PlantNode())
        done = g.spin(lambda: probe.last_step >= steps)
        malformed = plant.loop.malformed_commands
    out = probe.by_step()
    applied = [v for m in out.values() for v in m.u_applied]
    nan = sum(not math.isfinite(v) for v in applied)
    outside = sum(not (-2.0 <= v <= 2.0) for v in applied if math.isfinite(v))
    fault_ledger.record('regulator sends NaN/inf/1e300/wrong length', survived=done and (
        nan == outside == 0), nan_to_actuator=nan,
        detail=f'{len(applied)} inputs applied, all finite within [-2, 2]; {malformed} '
        'wrong-length commands rejected (safe command instead)')
    assert done and nan == 0 and outside == 0
    for k, m in out.items():
        if k == 0 or m.command_mode != PlantOutput.COMMANDED:
            continue
        sent = rogue.sent[k - 1][0]
        expected = 0.0 if not math.isfinite(sent) else min(max(sent, -2.0), 2.0)
        assert list(m.u_applied) == [expected]
    # a wrong-length command is no command: the plant went safe and then resumed
    assert malformed > 0 and out[steps].rejected_commands == malformed
    assert finite_within([v for m in out.values() for v in m.y], -1e6, 1e6)


def test_the_motor_bridge_rejects_a_foreign_publisher_too(fault_ledger):
    from fda_plant.bridge_node import BridgeNode
    from fda_plant.motor_driver_node import MotorDriverNode
    from fda_ros.qos import DRIVER_QOS, RELIABLE, command_qos
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    with InProcess(['-p', 'motor_driver:noise_std_rpm:=0.0', '-p', 'motor_driver:rate:=20.0',
                    '-p', 'motor_bridge:period:=0.05', '-p', 'motor_bridge:rate_limit:=0.0',
                    '-p', 'motor_bridge:v_min:=0.0', '-p', 'motor_bridge:v_max:=30.0']) as g:
        g.add(MotorDriverNode())
        bridge = g.add(BridgeNode())
        regulator, intruder = g.add(Node('regulator')), g.add(Node('intruder'))
        cmd = regulator.create_publisher(ControlCommand, 'regulator/command', command_qos())
        flood = intruder.create_publisher(ControlCommand, 'regulator/command', command_qos())
        outputs, sent = [], []

        def answer(msg):
            outputs.append(msg)
            cmd.publish(ControlCommand(step=msg.step, u=[5.0]))
            for u in (25.0, math.nan, 1e300):
                flood.publish(ControlCommand(step=msg.step, u=[u]))
        regulator.create_subscription(PlantOutput, 'plant/output', answer, RELIABLE)
        regulator.create_subscription(Float64MultiArray, 'voltage_controller/commands',
                                      sent.append, DRIVER_QOS)
        done = g.spin(lambda: len(outputs) >= 40, timeout=60.0)
        rejected = bridge.sources.rejected
    volts = {m.data[0] for m in sent}
    fault_ledger.record('foreign flood of the motor bridge', survived=done and volts <= {
        0.0, 5.0} and rejected > 0, foreign_accepted=len(volts - {0.0, 5.0}),
        detail=f'{len(sent)} voltages sent, all in {sorted(volts)}; {rejected} rejected')
    assert done and rejected > 0
    assert volts <= {0.0, 5.0}      # the safe 0 V before the first command, then 5 V only
