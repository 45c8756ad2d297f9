"""Fault detector node: turns each plant sample y(k) into a fault status for step k."""
from __future__ import annotations

import sys

import numpy as np
from fda_msgs.msg import FaultStatus, PlantOutput
from fda_plant.build import make_reference
from fda_plant.ros_common import (SCENARIO, declare, health_reporter, node_scenario, publisher,
                                  run_node, stamp, subscription)
from fda_plant.topics import FAULT_STATUS, PLANT_OUTPUT
from fda_regulator.nominal import NominalPredictor
from rclpy.node import Node

from .detectors import make_detector

PARAMS = (SCENARIO,)


class DetectorNode(Node):
    """Thin wrapper of :mod:`fda_diagnosis.detectors`; one status per plant step."""

    def __init__(self) -> None:
        super().__init__('detector', start_parameter_services=False)
        p = declare(self, PARAMS)
        scenario = node_scenario(p)
        self.detector = make_detector(kind=scenario.detector_type,
                                      window=scenario.detector_window,
                                      threshold=scenario.detector_threshold,
                                      evaluate_every=scenario.detector_every,
                                      forced_alarm_step=scenario.forced_alarm_step)
        self.y_desired = make_reference(scenario)
        # (6.1) compares y(k) with the nominal model's ny(k) instead of y_d(k)
        residual = scenario.detector_type.startswith('residual')
        self.predictor = NominalPredictor(scenario) if residual else None
        # (3.57) over the controlled outputs (tanks 1 and 2 of the three-tank benchmark)
        self.channels = list(scenario.model().controlled_outputs)
        self.next_step = 0
        self._msg = FaultStatus()
        self._msg.threshold = scenario.detector_threshold
        self._msg.window = scenario.detector_window
        self._msg.detector = self.detector.name
        self.status_pub = publisher(self, FaultStatus, FAULT_STATUS)
        health_reporter(self, self._health)
        subscription(self, PlantOutput, PLANT_OUTPUT, self.on_output)

    def _health(self) -> tuple:
        from diagnostic_msgs.msg import DiagnosticStatus
        m = self._msg
        level = DiagnosticStatus.WARN if m.alarm else DiagnosticStatus.OK
        return level, ('alarm' if m.alarm else 'healthy') + f' at step {m.step}', {
            'step': m.step, 'metric': m.metric, 'threshold': m.threshold,
            'first_alarm_step': m.first_alarm_step}

    def on_output(self, msg: PlantOutput) -> None:
        if msg.step < self.next_step:
            # A re-sent sample: repeat the decision already taken, never update twice.
            if msg.step == self.next_step - 1:
                self.status_pub.publish(self._msg)
            return
        k = msg.step
        n_y = len(msg.y)
        y_desired = self.y_desired[k] if k < len(self.y_desired) else np.full(n_y, np.nan)
        y = np.asarray(msg.y)
        if self.predictor is not None:
            y_desired = self.predictor.update(y, np.asarray(msg.u_applied))
        detection = self.detector.update(k, y[self.channels], y_desired[self.channels])
        self.next_step = k + 1
        out = self._msg
        stamp(self, out.header)
        out.step = k
        out.alarm = detection.alarm
        out.first_alarm_step = detection.first_alarm_step
        out.metric = detection.metric
        out.y_desired = y_desired.tolist()
        self.status_pub.publish(out)


def main(args=None) -> None:
    sys.exit(run_node(DetectorNode, args))


if __name__ == '__main__':
    main()
