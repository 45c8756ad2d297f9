"""Fault detector node: turns each plant sample y(k) into a fault status for step k."""
from __future__ import annotations

import sys

import numpy as np
from fda_core.codes import MEASUREMENT_OK
from fda_msgs.msg import FaultStatus, PlantOutput
from fda_plant.build import make_reference
from fda_ros.endpoints import Answer, publisher, sample_subscription, stamp
from fda_ros.health import health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import SCENARIO, declare, declare_scenario_fields, scenario_path
from fda_ros.topics import FAULT_STATUS, PLANT_OUTPUT
from rclpy.node import Node

from .detectors import measurement_status, nominal_predictor, scenario_detector
from .spec import DetectionSetup

PARAMS = (SCENARIO,)


class DetectorNode(Node):
    """Thin wrapper of :mod:`fda_diagnosis.detectors`; one status per plant step."""

    def __init__(self) -> None:
        super().__init__('detector')
        p = declare(self, PARAMS)
        setup = DetectionSetup.load(scenario_path(p))
        declare_scenario_fields(self, setup.raw['detector'], scenario=setup.run.path,
                                block='detector')
        self.detector = scenario_detector(setup)
        self.y_desired = make_reference(setup)
        # (6.1) compares y(k) with the nominal model's ny(k) instead of y_d(k)
        residual = setup.detector.type.startswith('residual')
        self.predictor = nominal_predictor(setup) if residual else None
        # (3.57) over the controlled outputs (tanks 1 and 2 of the three-tank benchmark)
        model = setup.plant.make_model()
        self.channels = list(model.controlled_outputs)
        self.shape = (model.n_outputs, model.n_inputs)
        self.output_range = setup.plant.output_range
        self.steps = setup.run.steps
        self.malformed = 0  # samples of the wrong shape, or with a non-finite u(k-1): dropped
        self.next_step = 0
        self._msg = FaultStatus()
        self._msg.threshold = setup.detector.threshold
        self._msg.window = setup.detector.window
        self._msg.detector = self.detector.name
        self.status_pub = publisher(self, FaultStatus, FAULT_STATUS)
        self._answer = Answer(self.status_pub)
        health_reporter(self, self._health)
        sample_subscription(self, PlantOutput, PLANT_OUTPUT, self.on_output)

    def _health(self) -> tuple:
        from diagnostic_msgs.msg import DiagnosticStatus
        m = self._msg
        level = DiagnosticStatus.WARN if m.alarm or m.sensor_fault else DiagnosticStatus.OK
        what = 'alarm' if m.alarm else 'healthy'
        if m.sensor_fault:
            what = 'sensor fault (y unusable; decision held), ' + what
        return level, what + f' at step {m.step}', {
            'step': m.step, 'metric': m.metric, 'threshold': m.threshold,
            'first_alarm_step': m.first_alarm_step, 'sensor_fault_steps': m.sensor_fault_steps,
            'malformed_samples': self.malformed}

    def on_output(self, msg: PlantOutput, *, received_ns: int | None = None) -> None:
        """Take y(k). ``received_ns``: when DDS received it (system clock, ns), if known."""
        if msg.step < self.next_step:
            # A re-sent sample: repeat the decision already taken, never update twice.
            if msg.step == self.next_step - 1:
                self._answer.repeat(received_ns)
            return
        detection, y_desired = self.evaluate(msg.step, msg.y, msg.u_applied,
                                             input_held=msg.command_mode == PlantOutput.HELD)
        if detection is None:
            return
        self.next_step = msg.step + 1
        out = self._msg
        stamp(self, out.header)
        out.step = detection.step
        out.alarm = detection.alarm
        out.first_alarm_step = detection.first_alarm_step
        out.metric = detection.metric
        out.y_desired = y_desired.tolist()
        out.measurement = detection.measurement
        out.sensor_fault = detection.sensor_fault
        out.sensor_fault_steps = detection.sensor_fault_steps
        self._answer.publish(out)

    def evaluate(self, k: int, y, u_applied, *, input_held: bool = False):
        """The detection of step k from the sample's y(k) and u(k-1), and the y_d(k) (or ny(k))
        it compared with; (None, None) for a malformed sample, which is dropped and counted
        (only a broken publisher sends one: the plant's samples have the plant's shape).
        ``input_held``: u(k-1) was held over a missed deadline (see the detector's update)."""
        y = np.asarray(y, dtype=float)
        u_applied = np.asarray(u_applied, dtype=float)
        if (y.shape != (self.shape[0],) or u_applied.shape != (self.shape[1],)
                or not np.all(np.isfinite(u_applied)) or k > self.steps):
            self.malformed += 1
            return None, None
        y_desired = self.y_desired[k]
        if self.predictor is not None:
            usable = measurement_status(y, self.output_range) == MEASUREMENT_OK
            y_desired = self.predictor.update(y, u_applied, usable=usable)
        return self.detector.update(k, y[self.channels], y_desired[self.channels],
                                    input_held=input_held), y_desired


def main(args=None) -> None:
    sys.exit(run_node(DetectorNode, args))


if __name__ == '__main__':
    main()
