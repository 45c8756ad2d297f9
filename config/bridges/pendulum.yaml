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
  # at most asin(4 / 4.905) = 54.6 degrees out. 50 N*m/s is 1 N*m per sample.
  inputs:
    - {name: torque, units: N*m, limits: [-4.0, 4.0], slew_rate: 50.0}
  # s: 50 Hz, 30 samples a swing. At 100 Hz a torque moves the angle a quarter as much per
  # sample (dt^2), and a one-step inversion of the model turns the encoder's noise into
  # torque noise four times as large
  period: 0.02
  # 15 periods (0.3 s) before the stale alarm and the command watchdog, as run.sh's hardware
  # mode sets them: a shared VM pauses for 50-60 ms at times
  stale_periods: 15
  command_timeout_periods: 15
  safe_command: zero            # 0 N*m while stale, on a non-finite command, on a command loss
# what scripts/identify.sh --excite sends on the first input (fda_experiments.excitation): a
# PRBS between -2 and 2 N*m, each bit held 0.4 s (20 samples), from a 9-bit register. At 2 N*m
# a steady torque holds the pendulum 24 degrees out; near its resonance (0.7 Hz, damping ratio
# 0.23) it swings about twice as far, which brings out the sin(theta) of gravity.
excitation:
  kind: prbs                    # prbs | multisine (then f_min, f_max in Hz instead of hold)
  mean: 0.0                     # N*m
  amplitude: 2.0                # N*m: the signal stays within mean +- amplitude
  hold: 20                      # samples per bit
  order: 9                      # register bits: 511 bits before the sequence repeats
