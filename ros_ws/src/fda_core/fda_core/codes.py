"""The codes the messages carry, taken from the constants of their .msg files (fda_msgs), so
that one definition holds for the nodes, the pure core, the offline run and the summaries.

The generated message classes import no rclpy: the core may read their constants.
"""
from __future__ import annotations

from fda_msgs.msg import ControlCommand, DiagnosisStatus, FaultStatus, PlantOutput

# DiagnosisStatus.status: the system status of Fig. 6.2
STATUS_NOMINAL = DiagnosisStatus.NOMINAL
STATUS_ANTICIPATED = DiagnosisStatus.ANTICIPATED
STATUS_UNANTICIPATED = DiagnosisStatus.UNANTICIPATED
STATUS_FALSE_ALARM = DiagnosisStatus.FALSE_ALARM
STATUS_NAMES = {STATUS_NOMINAL: 'NOMINAL', STATUS_ANTICIPATED: 'ANTICIPATED',
                STATUS_UNANTICIPATED: 'UNANTICIPATED', STATUS_FALSE_ALARM: 'FALSE_ALARM'}

# ControlCommand.source: what drives the plant (Fig. 3.2, Fig. 6.2)
SOURCE_NOMINAL = ControlCommand.NOMINAL
SOURCE_POST_FAILURE = ControlCommand.POST_FAILURE
SOURCE_REGULATOR = ControlCommand.REGULATOR

# PlantOutput.command_mode: how the input u(k-1) of a sample was chosen
MODE_NO_COMMAND = PlantOutput.NO_COMMAND
MODE_COMMANDED = PlantOutput.COMMANDED
MODE_HELD = PlantOutput.HELD
MODE_SAFE = PlantOutput.SAFE

# FaultStatus.measurement: the class of a measurement y(k) (sensor faults)
MEASUREMENT_OK = FaultStatus.MEASUREMENT_OK
MEASUREMENT_NON_FINITE = FaultStatus.MEASUREMENT_NON_FINITE
MEASUREMENT_OUT_OF_RANGE = FaultStatus.MEASUREMENT_OUT_OF_RANGE
