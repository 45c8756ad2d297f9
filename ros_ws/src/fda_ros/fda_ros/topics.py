"""Topic names of the FDA graph (relative: a namespace or a remap moves the whole graph)."""

PLANT_OUTPUT = 'plant/output'              # fda_msgs/PlantOutput
COMMAND = 'regulator/command'              # fda_msgs/ControlCommand
REGULATOR_STATE = 'regulator/state'        # fda_msgs/RegulatorState
FAULT_STATUS = 'diagnosis/fault_status'    # fda_msgs/FaultStatus
DIAGNOSIS_STATUS = 'diagnosis/status'      # fda_msgs/DiagnosisStatus (multiple-model FDA)
PLANT_TRUTH = 'plant/truth'                # fda_msgs/PlantTruth (simulated plants only)
EMERGENCY = 'regulator/emergency'          # diagnostic_msgs/DiagnosticStatus, on change
DIAGNOSTICS = 'diagnostics'                # diagnostic_msgs/DiagnosticArray: /diagnostics at root

# The ros2_control side of a motor: joint_state_broadcaster's states, a forward command
# controller's commands (sensor_msgs/JointState, std_msgs/Float64MultiArray).
JOINT_STATES = 'joint_states'
COMMANDS = 'voltage_controller/commands'

# Message type of each topic, as rosbag2 and the recorder name it.
TYPES = {
    PLANT_OUTPUT: 'fda_msgs/msg/PlantOutput',
    COMMAND: 'fda_msgs/msg/ControlCommand',
    REGULATOR_STATE: 'fda_msgs/msg/RegulatorState',
    FAULT_STATUS: 'fda_msgs/msg/FaultStatus',
    PLANT_TRUTH: 'fda_msgs/msg/PlantTruth',
    DIAGNOSIS_STATUS: 'fda_msgs/msg/DiagnosisStatus',
}

# Written by the recorder itself, once, at the start of a simulated run (not a live topic).
GROUND_TRUTH = 'ground_truth'              # fda_msgs/FailureSchedule
GROUND_TRUTH_TYPE = 'fda_msgs/msg/FailureSchedule'

# Step of the last message of each topic in a run of N steps, as N + offset: commands answer
# samples 0 .. N-1, statuses and outputs cover 0 .. N.
FINAL_STEP_OFFSET = {PLANT_OUTPUT: 0, COMMAND: -1, REGULATOR_STATE: -1, FAULT_STATUS: 0,
                     PLANT_TRUTH: 0, DIAGNOSIS_STATUS: 0}

# Depth of the reliable queues: lock-step never loses a sample, and a slow recorder keeps up.
QUEUE_DEPTH = 1000
