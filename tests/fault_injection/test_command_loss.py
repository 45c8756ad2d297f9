"""Commands stop for more than N periods: the plant applies its safe command within 2 periods,
reports it (PlantOutput.command_mode SAFE, /diagnostics ERROR), and resumes when commands come
back; the QoS deadline watchdog and the start-up timer report a silent regulator."""
import pytest

rclpy = pytest.importorskip('rclpy')
from fi_graph import InProcess, Probe, write_scenario  # noqa: E402
from fda_msgs.msg import ControlCommand, PlantOutput  # noqa: E402

SILENT = range(40, 70)   # steps the scripted regulator does not answer


class SilentRegulator:
    """Named 'regulator': answers y(k) with u = 0.3 + 0.001 k, except while k is in SILENT."""

    def __init__(self) -> None:
        from fda_ros.qos import RELIABLE, command_qos
        from rclpy.node import Node
        self.node = Node('regulator')
        self.pub = self.node.create_publisher(ControlCommand, 'regulator/command',
                                              command_qos())
        self.node.create_subscription(PlantOutput, 'plant/output', self.on_output, RELIABLE)

    def on_output(self, msg) -> None:
        if not msg.final and msg.step not in SILENT:
            self.pub.publish(ControlCommand(step=msg.step, u=[0.3 + 0.001 * msg.step]))


@pytest.mark.parametrize('mode,safe', [('lockstep', 'zero'), ('realtime', 'zero'),
                                       ('realtime', 'hold')])
def test_lost_commands_give_the_safe_command_then_resume(tmp_path, mode, safe, fault_ledger):
    from diagnostic_msgs.msg import DiagnosticStatus
    from fda_plant.plant_node import PlantNode
    steps, n = 120, 4
    scenario = write_scenario(tmp_path, steps=steps, mode=mode, period=0.02)
    with InProcess(['-p', f'scenario:={scenario}', '-p', 'linger:=0.0',
                    '-p', 'expected_subscribers:=2', '-p', 'resend_timeout:=0.05',
                    '-p', f'command_loss_periods:={n}', '-p', f'safe_command:={safe}']) as g:
        probe = g.add(Probe())
        g.add(SilentRegulator())
        plant = g.add(PlantNode())
        done = g.spin(lambda: probe.last_step >= steps)
        g.spin(lambda: False, timeout=0.3)     # the last /diagnostics
    out = probe.by_step()
    modes = {k: m.command_mode for k, m in out.items() if k > 0}
    silent_samples = [k for k in sorted(modes) if SILENT.start < k <= SILENT.stop]
    safe_steps = [k for k in silent_samples if modes[k] == PlantOutput.SAFE]
    first_safe = min(safe_steps, default=None)
    # real time: ticks 41 .. 40+n hold, tick 41+n is safe (one tick of margin for the VM);
    # lock-step: the plant waits n periods at step 41, then one safe step per period
    limit = SILENT.start + 1 + n + 1 if mode == 'realtime' else SILENT.start + 1
    resumed = [k for k in sorted(modes) if k > SILENT.stop and modes[k] == PlantOutput.COMMANDED]
    watch = probe.statuses('commands from /regulator')
    levels = [s.level for s in watch]
    errors = [s for s in watch if s.level == DiagnosticStatus.ERROR]
    ok_after = errors and levels[::-1].index(DiagnosticStatus.ERROR) > 0 and (
        levels[-1] == DiagnosticStatus.OK)
    expected_u = 0.0 if safe == 'zero' else 0.3 + 0.001 * (SILENT.start - 1)
    survived = bool(done and first_safe is not None and first_safe <= limit and resumed
                    and ok_after)
    fault_ledger.record(f'command loss, {mode}, safe {safe}', survived=survived,
                        detail=f'N={n}: first safe sample {first_safe} (silence from step '
                        f'{SILENT.start}), {len(safe_steps)} safe, resumed at {resumed[:1]}')
    assert done
    assert first_safe is not None and first_safe <= limit, modes
    assert all(modes[k] == PlantOutput.SAFE for k in range(first_safe, SILENT.stop + 1)
               if k in modes)
    for k in safe_steps:
        assert list(out[k].u_applied) == pytest.approx([expected_u], abs=0.0)
    assert resumed and resumed[0] <= SILENT.stop + 2
    after = [modes[k] for k in range(resumed[0], steps + 1)]
    if mode == 'lockstep':
        assert set(after) == {PlantOutput.COMMANDED}
    else:   # real time: a VM pause can make a command late again (held), rarely more
        assert after.count(PlantOutput.COMMANDED) >= 0.5 * len(after), after
    assert out[steps].safe_steps == sum(1 for m in modes.values() if m == PlantOutput.SAFE)
    # /diagnostics: ERROR while the safe command was applied, OK again once resumed
    assert errors and 'safe command' in errors[0].message
    assert ok_after, [(s.level, s.message) for s in watch]
    if mode == 'realtime':
        # real time watches with QoS events too: the deadline event came and was serviced
        assert plant.watch['deadline_missed'] >= 1


def test_start_up_timer_reports_a_regulator_that_never_came(tmp_path, fault_ledger):
    from diagnostic_msgs.msg import DiagnosticStatus
    from fda_plant.plant_node import PlantNode
    scenario = write_scenario(tmp_path, steps=50)
    with InProcess(['-p', f'scenario:={scenario}', '-p', 'expected_subscribers:=1',
                    '-p', 'startup_timeout:=0.3']) as g:
        probe = g.add(Probe())
        g.add(PlantNode())
        came = g.spin(lambda: any(s.level == DiagnosticStatus.ERROR for s in
                                  probe.statuses('commands from /regulator')), timeout=30.0)
    errors = [s for s in probe.statuses('commands from /regulator')
              if s.level == DiagnosticStatus.ERROR]
    fault_ledger.record('regulator never starts (start-up timer)', survived=came,
                        detail=errors[0].message if errors else 'no ERROR on /diagnostics')
    assert came and errors[0].message == 'no command since start-up'
    assert errors[0].hardware_id == '/regulator'
