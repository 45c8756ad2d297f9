"""Regulator node: for each step k with y(k) and the fault status of k in, publishes u(k)."""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticStatus
from fda_core.codes import STATUS_ANTICIPATED, STATUS_UNANTICIPATED
from fda_msgs.msg import ControlCommand, DiagnosisStatus, FaultStatus, PlantOutput, RegulatorState
from fda_ros.endpoints import (Answer, copy_fields, publisher, sample_subscription, stamp,
                               subscription)
from fda_ros.health import diagnostic_status, first_rule, health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import SCENARIO, Param, declare_node_setup
from fda_ros.qos import command_qos
from fda_ros.step_join import NEW, StepJoin
from fda_ros.topics import (COMMAND, DIAGNOSIS_STATUS, EMERGENCY, FAULT_STATUS, PLANT_OUTPUT,
                            REGULATOR_STATE)
from rclpy.node import Node

from .regulator import Decision, Regulator
from .spec import RegulatorSetup

# RegulatorState fields taken as they are from the core's Decision
STATE_FIELDS = ('step', 'source', 'law', 'sliding_surface', 'boundary_layer', 'estimator_output',
                'estimator_error', 'converged', 'convergence_step', 'search_iterations',
                'inequality_held', 'compute_time', 'emergency', 'emergency_reason',
                'sensor_fault', 'estimator_fallback', 'fallback_reason', 'estimator_restarts',
                'restart_reason')

PARAMS = (
    SCENARIO,
    Param('wait_for_fault_status', True,
          'act on step k only once the fault status of step k is in (lock-step contract); '
          'false: act on y(k) at once with the newest fault status in (real-time hardware: '
          'one hop less between sample and command, the alarm a step later)'),
)


class RegulatorNode(Node):
    """Thin wrapper of :class:`fda_regulator.regulator.Regulator`."""

    def __init__(self) -> None:
        super().__init__('regulator')
        p, setup = declare_node_setup(self, PARAMS, RegulatorSetup.load, block='regulator',
                                      also=('reference',))
        self.regulator = Regulator(setup)
        self.steps = setup.run.steps
        self.wait_for_status = p['wait_for_fault_status']
        # y(k), the alarm of its fault status and, in chapter VI, its diagnosis (status,
        # matched model), which picks the source (it implies the fault status)
        self.join = StepJoin(('output', 'alarm', 'diagnosis'))
        self.diagnosed = setup.bank.enabled
        self._status_part = 'diagnosis' if self.diagnosed else 'alarm'   # what decides
        self._last_diagnosis = (0, '')
        self._command = ControlCommand()
        self._state = RegulatorState()
        # offers the deadline and lease the plant watches (see command_qos)
        self.command_pub = publisher(self, ControlCommand, COMMAND, command_qos())
        self._answer = Answer(self.command_pub)
        self.state_pub = publisher(self, RegulatorState, REGULATOR_STATE)
        self.emergency_pub = publisher(self, DiagnosticStatus, EMERGENCY)
        self._emergency_sent = ''
        self._fallback_sent = ''
        self._restarts_sent = 0
        self._held = False
        self.malformed = 0  # samples not of the plant's shape, or past the run: dropped
        self.unknown_models = 0  # diagnoses naming no model of this run's bank
        self._shape = (self.regulator.model.n_outputs, self.regulator.model.n_inputs)
        self.publish_diagnostics = health_reporter(self, self._health, name='regulator',
                                                   hardware_id=setup.run.name)
        sample_subscription(self, PlantOutput, PLANT_OUTPUT, self.on_output)
        self._health_subs = [subscription(self, FaultStatus, FAULT_STATUS, self.on_status)]
        if self.diagnosed:
            self._health_subs.append(
                subscription(self, DiagnosisStatus, DIAGNOSIS_STATUS, self.on_diagnosis))
        self._statuses_heard = self.wait_for_status   # waiting for each status is enough

    @property
    def next_step(self) -> int:
        """The first step not answered yet."""
        return self.join.next_step

    def on_output(self, msg: PlantOutput, *, received_ns: int | None = None) -> None:
        """Take y(k). ``received_ns``: when DDS received it (system clock, ns), if known."""
        # y(N) needs no command; a motor bridge goes on sampling past the run's N steps
        if msg.final or msg.step >= self.steps:
            return
        if len(msg.y) != self._shape[0] or len(msg.u_applied) != self._shape[1]:
            # Only a broken publisher sends this; a NaN or far-off y(k) of the right shape is
            # a sensor fault the core handles (it holds the last command).
            self.malformed += 1
            return
        if self._answer.new_sample(self.join, msg, received_ns):
            self.try_step()

    def on_status(self, msg: FaultStatus) -> None:
        if msg.step >= self.steps:
            return   # no step of this run left to act on: only a broken publisher sends it
        if self.join.offer('alarm', msg.step, msg.first_alarm_step >= 0) == NEW:
            self.try_step()

    def on_diagnosis(self, msg: DiagnosisStatus) -> None:
        if msg.step >= self.steps:
            return   # no step of this run left to act on: only a broken publisher sends it
        diagnosis = (int(msg.status), msg.matched_model)
        bank = self.regulator.post_failure_bank
        if diagnosis[0] == STATUS_ANTICIPATED and bank.action(diagnosis[1]) is None:
            # Only a broken or foreign publisher names a model this run's bank lacks: the
            # on-line regulator, which needs no model, takes the step.
            self.unknown_models += 1
            diagnosis = (STATUS_UNANTICIPATED, '')
        # in real time the regulator has answered y(k) before the diagnosis of k arrives: that
        # diagnosis is the newest one for the next step (the documented one-step delay)
        if self.join.offer('diagnosis', msg.step, diagnosis) == NEW:
            self.try_step()

    def _statuses_connected(self) -> bool:
        """Without waiting for each status (real time), act only once the detector (and the
        diagnosis) can be heard at all: discovery may match them seconds after the plant, and
        until then every alarm would go unheard. The plant (or the bridge) re-sends y(0)
        meanwhile."""
        if not self._statuses_heard:
            self._statuses_heard = all(sub.get_publisher_count() > 0
                                       for sub in self._health_subs)
        return self._statuses_heard

    def _ready(self, k: int) -> bool:
        return self.join.has('diagnosis' if self.diagnosed else 'alarm', k) or \
            not self.wait_for_status

    def try_step(self) -> None:
        # Act on the newest step whose inputs are all in. In lock-step that is always
        # next_step; in real time a step whose status was lost or late is skipped, not waited
        # for (the plant counts the miss).
        join = self.join
        ready = [k for k in join.pending('output') if self._ready(k)]
        if not ready or not self._statuses_connected():
            return
        k = max(ready)
        for skipped in (s for s in join.pending('output') if s < k):
            msg = join.value('output', skipped)
            self.regulator.skip(skipped, msg.y, msg.u_applied)  # keep the history right
        parts = join.take(k)
        output = parts['output']
        # a status not in yet (real time without waiting): the newest one still holds
        alarm = parts.get('alarm', join.newest('alarm', False)[1])
        part = self._status_part
        status_step = k if part in parts else join.newest(part)[0]
        if self.diagnosed:
            # a diagnosis not in (real time without waiting): the newest one holds
            newest_step, newest = join.newest('diagnosis')
            self._last_diagnosis = parts.get(
                'diagnosis', newest if newest_step >= 0 else self._last_diagnosis)
            status, matched = self._last_diagnosis
            decision = self.regulator.decide(k, output.y, alarm, status=status, matched=matched,
                                             u_applied=output.u_applied)
        else:
            decision = self.regulator.decide(k, output.y, alarm, u_applied=output.u_applied)
        self.publish(decision, status_step)

    def publish(self, d: Decision, status_step: int) -> None:
        cmd = self._command
        stamp(self, cmd.header)
        copy_fields(cmd, d, ('step', 'source', 'law'))
        cmd.u = d.u.tolist()
        cmd.y_desired = d.y_desired_next.tolist()
        self._answer.publish(cmd)
        st = self._state
        st.header = cmd.header
        st.status_step = status_step
        copy_fields(st, d, STATE_FIELDS)
        self.state_pub.publish(st)
        changed = (d.sensor_fault != self._held or d.fallback_reason != self._fallback_sent
                   or d.estimator_restarts != self._restarts_sent)
        if d.estimator_restarts != self._restarts_sent:
            self._restarts_sent = d.estimator_restarts
            self.get_logger().warning(f'estimator restart {d.estimator_restarts}: '
                                      f'{d.restart_reason}')
        if d.sensor_fault != self._held:
            self._held = d.sensor_fault
            if d.sensor_fault:   # (rclpy wants one severity per call site)
                self.get_logger().warning(f'step {d.step}: sensor fault: holding the last '
                                          'command')
            else:
                self.get_logger().info(f'step {d.step}: measurements usable again')
        if d.fallback_reason != self._fallback_sent:
            self._fallback_sent = d.fallback_reason
            if d.fallback_reason:
                self.get_logger().error(f'estimator fallback to the nominal controller: '
                                        f'{d.fallback_reason}')
        if d.emergency_reason != self._emergency_sent:
            self._emergency_sent = d.emergency_reason
            self.get_logger().error(f'emergency: {d.emergency_reason}')
            self.emergency_pub.publish(self._status())
            changed = True
        if changed:
            self.publish_diagnostics()

    def _health(self) -> tuple:
        """/diagnostics (through fda_ros.health.health_reporter): ERROR in an emergency (an
        estimator divergence with no restart left is one), WARN while a sensor fault holds the
        command or once the estimator has restarted, else OK."""
        reg = self.regulator
        emergency = f'plant out of the controllable region: {reg.emergency_reason}' + (
            f'; nominal controller since {reg.fallback_reason}' if reg.fallback_reason else '')
        level, message = first_rule((
            (reg.emergency_reason, DiagnosticStatus.ERROR, emergency),
            (self._held, DiagnosticStatus.WARN,
             f'sensor fault at step {self.next_step - 1}: holding the last command'),
            (reg.supervisor.restarts, DiagnosticStatus.WARN,
             f'estimator restarted {reg.supervisor.restarts} times, the last: '
             f'{reg.supervisor.last_reason}'),
        ), (DiagnosticStatus.OK, f'law {reg.law}, step {self.next_step}'))
        return level, message, {
            'law': reg.law, 'step': self.next_step,
            'estimator_start_step': reg.estimator_start_step,
            'emergency_step': reg.emergency_step,
            'estimator_fallback_step': reg.fallback_step,
            'estimator_restarts': reg.supervisor.restarts,
            'last_restart_step': reg.supervisor.last_step,
            'sensor_fault_steps': reg.sensor_fault_steps,
            'blocked_commands': reg.blocked_commands, 'malformed_samples': self.malformed,
            'unknown_bank_models': self.unknown_models}

    def _status(self) -> DiagnosticStatus:
        """The regulator's health as one DiagnosticStatus (the regulator/emergency topic), the
        entry /diagnostics shows."""
        return diagnostic_status(self, self._health(), name='regulator',
                                 hardware_id=self.regulator.setup.run.name)


def main(args=None) -> None:
    sys.exit(run_node(RegulatorNode, args))


if __name__ == '__main__':
    main()
