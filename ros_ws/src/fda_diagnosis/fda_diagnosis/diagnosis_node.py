"""Diagnosis node (chapter VI): for each step k with y(k) and the fault status of k in,
publishes the system status against the post-failure model bank."""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticStatus
from fda_core.codes import (STATUS_ANTICIPATED, STATUS_FALSE_ALARM, STATUS_NAMES, STATUS_NOMINAL,
                            STATUS_UNANTICIPATED)
from fda_msgs.msg import DiagnosisStatus, FaultStatus, PlantOutput
from fda_ros.endpoints import Answer, publisher, sample_subscription, stamp, subscription
from fda_ros.health import health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import SCENARIO, declare_node_setup
from fda_ros.step_join import NEW, StepJoin
from fda_ros.topics import DIAGNOSIS_STATUS, FAULT_STATUS, PLANT_OUTPUT
from rclpy.node import Node

from .diagnosis import DiagnosisCore
from .spec import DetectionSetup

PARAMS = (SCENARIO,)
# /diagnostics level of each status: a recognized failure is a warning (it is handled by its
# pre-stored action), an unanticipated one an error (the on-line regulator is fighting it)
LEVELS = {STATUS_NOMINAL: DiagnosticStatus.OK, STATUS_FALSE_ALARM: DiagnosticStatus.OK,
          STATUS_ANTICIPATED: DiagnosticStatus.WARN, STATUS_UNANTICIPATED: DiagnosticStatus.ERROR}


class DiagnosisNode(Node):
    """Thin wrapper of :class:`fda_diagnosis.diagnosis.DiagnosisCore`; steps in order."""

    def __init__(self) -> None:
        super().__init__('diagnosis')
        _, self.setup = declare_node_setup(self, PARAMS, DetectionSetup.load,
                                           block='diagnosis')
        self.core = DiagnosisCore(self.setup)
        self.join = StepJoin(('output', 'status'))
        self.skipped = 0
        self.malformed = 0
        self._msg = DiagnosisStatus()
        self._msg.model_names = list(self.core.names)
        self.status_pub = publisher(self, DiagnosisStatus, DIAGNOSIS_STATUS)
        self._answer = Answer(self.status_pub)
        self.publish_diagnostics = health_reporter(self, self._health, name='FDA status',
                                                   hardware_id=self.setup.run.name)
        sample_subscription(self, PlantOutput, PLANT_OUTPUT, self.on_output)
        subscription(self, FaultStatus, FAULT_STATUS, self.on_status)

    @property
    def next_step(self) -> int:
        """The first step not diagnosed yet."""
        return self.join.next_step

    def on_output(self, msg: PlantOutput, *, received_ns: int | None = None) -> None:
        """Take y(k). ``received_ns``: when DDS received it (system clock, ns), if known."""
        if msg.step > self.setup.run.steps:
            self.malformed += 1   # not a step of this run: only a broken publisher sends it
            return
        if self._answer.new_sample(self.join, msg, received_ns):
            self.try_step()

    def on_status(self, msg: FaultStatus) -> None:
        if msg.step > self.setup.run.steps:
            self.malformed += 1
            return
        if self.join.offer('status', msg.step, msg) == NEW:
            self.try_step()

    def try_step(self) -> None:
        # The diagnosis keeps windows of every step, so it takes them in order. In real time a
        # step whose sample or status was lost would stall it: once a later step is complete,
        # the incomplete ones before it are skipped and counted (lock-step never skips).
        join = self.join
        complete = join.complete(('output', 'status'))
        if complete and complete[0] > join.next_step:
            first = complete[0]
            self.skipped += first - join.next_step
            self.get_logger().warning(f'steps {join.next_step}..{first - 1} incomplete: '
                                      f'skipped ({self.skipped} so far)')
            join.drop_before(first)
        while join.has('output', join.next_step) and join.has('status', join.next_step):
            k = join.next_step
            parts = join.take(k)
            output, status = parts['output'], parts['status']
            previous = self._msg.status
            d = self.core.take(k, y=output.y, u_previous=output.u_applied, status=status)
            out = self._msg
            stamp(self, out.header)
            out.step = k
            out.status = d.status
            out.matched_model = d.matched
            out.model_scores = d.scores
            self._answer.publish(out)
            if d.status != previous:
                self.get_logger().info(f'step {k}: {STATUS_NAMES[d.status]}'
                                       + (f' ({d.matched})' if d.matched else ''))
                self.publish_diagnostics()

    def _health(self) -> tuple:
        """/diagnostics: the FDA status with the standard levels, for standard ROS tools."""
        m = self._msg
        message = STATUS_NAMES.get(m.status, '?') + (f': {m.matched_model}'
                                                     if m.matched_model else '')
        return LEVELS.get(m.status, DiagnosticStatus.OK), message, {
            'step': m.step, 'matched_model': m.matched_model, 'skipped_steps': self.skipped,
            'malformed_samples': self.malformed}


def main(args=None) -> None:
    sys.exit(run_node(DiagnosisNode, args))


if __name__ == '__main__':
    main()
