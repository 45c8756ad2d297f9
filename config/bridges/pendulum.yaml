# The generic bridge for the simulated pendulum driver (fda_plant pendulum_driver): a joint
# driven by torque, m = 1 kg at l = 0.5 m, so m g l = 4.905 N*m and the actuator's tau_max is
# 10 N*m. Start the bridge with it:
#
#     ros2 run fda_plant bridge --ros-args -p config:=config/bridges/pendulum.yaml  # ROS install
#     ros_ws/install/fda_plant/lib/fda_plant/bridge --ros-args \
#         -p config:=config/bridges/pendulum.yaml                                  # here
#
# (the node is named `bridge`; its other parameters, command_publisher, start_delay, ..., are
# ROS parameters as usual). A real plant behind ros2_control topics takes a copy of this file
# with its own joint names, units, limits and topics. The format: read_bridge_file in
# ros_ws/src/fda_plant/fda_plant/bridge_channels.py.
bridge:
  # the driver's topics (relative names): joint_state_broadcaster's sensor_msgs/JointState,
  # and the std_msgs/Float64MultiArray of a forward command controller of effort
  state_topic: joint_states
  command_topic: effort_controller/commands
  # y: the joint angle in degrees (JointState position, rad, converted); 0 hanging down.
  # Add the velocity as a second output if the model wants it:
  #   - {joint: pendulum_joint, field: velocity, units: deg_s, name: rate}
  outputs:
    - {joint: pendulum_joint, field: position, units: deg, name: angle}
  # u: the joint torque, element 0 of the command array, N*m. The limits stay within the
  # driver's tau_max (10 N*m) and below m g l (4.905 N*m): a steady torque holds the pendulum
  # at most asin(4 / 4.905) = 54.6 degrees out. 50 N*m/s is 0.5 N*m per sample.
  inputs:
    - {name: torque, units: N*m, limits: [-4.0, 4.0], slew_rate: 50.0}
  period: 0.01                  # s: the driver's 100 Hz
  # 30 periods (0.3 s) before the stale alarm and the command watchdog, as run.sh's hardware
  # mode sets them at 100 Hz: a shared VM pauses for 50-60 ms at times
  stale_periods: 30
  command_timeout_periods: 30
  safe_command: zero            # 0 N*m while stale, on a non-finite command, on a command loss
