"""Fault detector node: turns each plant sample y(k) into a fault status for step k."""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticStatus
from fda_msgs.msg import FaultStatus, PlantOutput
from fda_ros.endpoints import Answer, publisher, sample_subscription, stamp
from fda_ros.health import health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import SCENARIO, declare_node_setup
from fda_ros.step_join import StepJoin
from fda_ros.topics import FAULT_STATUS, PLANT_OUTPUT
from rclpy.node import Node

from .spec import DetectionSetup
from .stage import DetectionStage

PARAMS = (SCENARIO,)


class DetectorNode(Node):
    """Thin wrapper of :class:`fda_diagnosis.stage.DetectionStage`; one status per plant
    step."""

    def __init__(self) -> None:
        super().__init__('detector')
        _, setup = declare_node_setup(self, PARAMS, DetectionSetup.load, block='detector')
        self.stage = DetectionStage(setup)
        self.join = StepJoin(('output',))
        self._msg = FaultStatus()
        self._msg.threshold = setup.detector.threshold
        self._msg.window = setup.detector.window
        self._msg.detector = self.stage.detector.name
        self.status_pub = publisher(self, FaultStatus, FAULT_STATUS)
        self._answer = Answer(self.status_pub)
        health_reporter(self, self._health)
        sample_subscription(self, PlantOutput, PLANT_OUTPUT, self.on_output)

    @property
    def next_step(self) -> int:
        """The first step not decided yet."""
        return self.join.next_step

    def _health(self) -> tuple:
        m = self._msg
        level = DiagnosticStatus.WARN if m.alarm or m.sensor_fault else DiagnosticStatus.OK
        what = 'alarm' if m.alarm else 'healthy'
        if m.sensor_fault:
            what = 'sensor fault (y unusable; decision held), ' + what
        return level, what + f' at step {m.step}', {
            'step': m.step, 'metric': m.metric, 'threshold': m.threshold,
            'first_alarm_step': m.first_alarm_step, 'sensor_fault_steps': m.sensor_fault_steps,
            'malformed_samples': self.stage.malformed}

    def on_output(self, msg: PlantOutput, *, received_ns: int | None = None) -> None:
        """Take y(k). ``received_ns``: when DDS received it (system clock, ns), if known."""
        if not self._answer.new_sample(self.join, msg, received_ns):
            return   # a re-sent sample: the decision already taken is repeated, never updated
        result = self.stage.step(msg.step, msg.y, msg.u_applied,
                                 input_held=msg.command_mode == PlantOutput.HELD)
        if result is None:
            return
        self.join.take(msg.step)
        detection = result.detection
        out = self._msg
        stamp(self, out.header)
        out.step = detection.step
        out.alarm = detection.alarm
        out.first_alarm_step = detection.first_alarm_step
        out.metric = detection.metric
        out.y_desired = result.y_desired.tolist()
        out.measurement = detection.measurement
        out.sensor_fault = detection.sensor_fault
        out.sensor_fault_steps = detection.sensor_fault_steps
        self._answer.publish(out)


def main(args=None) -> None:
    sys.exit(run_node(DetectorNode, args))


if __name__ == '__main__':
    main()
