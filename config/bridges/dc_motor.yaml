# The DC motor of chapter V as a bridge params file: the same bridge as the motor_bridge
# node's defaults without `config` (a test checks that it loads to exactly BridgeConfig()'s
# channels). The speed in rpm from the motor joint's velocity (rad/s); the armature voltage
# in [-90, 90] V at most 1000 V/s, element 0 of the command array.
#
#     ros2 run fda_plant bridge --ros-args -p config:=config/bridges/dc_motor.yaml  # ROS install
#     ros_ws/install/fda_plant/lib/fda_plant/bridge --ros-args \
#         -p config:=config/bridges/dc_motor.yaml                                  # here
bridge:
  state_topic: joint_states
  command_topic: voltage_controller/commands
  outputs:
    - {joint: motor_joint, field: velocity, units: rpm}
  inputs:
    - {name: voltage, units: V, limits: [-90.0, 90.0], slew_rate: 1000.0}
  period: 0.01
  stale_periods: 5
  command_timeout_periods: 30
  safe_command: zero
