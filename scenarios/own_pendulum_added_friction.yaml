# A plant the project has never seen (issue 19): the simulated pendulum joint driven by torque
# (fda_plant.pendulum_driver_node) behind the generic bridge (config/bridges/pendulum.yaml),
# known to the regulator and the detector only through the ARX model scripts/identify.sh
# identified from a recorded excitation. From 10 s the joint's friction rises (viscous +2
# N*m*s/rad, Coulomb +1.5 N*m: a dry bearing), through the driver's own parameters; nothing in
# the scenario's model knows of it. Hardware mode only (scripts/run.sh --hardware): the
# driver samples the pendulum on its own clock. README "Your own plant" walks through it.
name: own_pendulum_added_friction
section: own plant
description: Pendulum joint (angle in degrees, torque in N*m) tracking a 15-degree sinusoid; added friction from 10 s.
steps: 1500
seed: 0
mode: realtime
period: 0.02                   # the bridge file's 50 Hz
plant:
  model: arx                   # identified: scripts/identify.sh --excite --bridge
                               # config/bridges/pendulum.yaml --driver pendulum --model arx
                               # (3000 steps, seed 0); its params.yaml sets these fields
  params: {dt: 0.02, a1: 1.9556608, a2: -0.9624998, b: 0.0886044,
           c: -6.745e-05}
  u_limits: [-4.0, 4.0]        # N*m, the bridge file's limits
  output_limit: 90.0           # degrees: beyond the horizontal the run is not bounded
failures: []                   # the failure is the driver's (hardware.driver_params)
reference:
  r: '3*sin(2*pi*0.2*k*0.02)'  # a 0.2 Hz sinusoid; the reference model's gain 5: 15 degrees
  a: [0.6, 0.2]
regulator:
  law: nominal                 # nominal | tde (the accommodation); --law overrides
  nominal: sliding             # (3.30) without the estimator: e(k+1) = e(k) / (1 + a dt); the
  a: 5.0                       # deadbeat inversion would ask the 2nd-order joint for u beyond
                               # its limits every step
  tde:
    filter: 0.7                # the time-delay estimate low-pass filtered (noise on y)
detector:
  type: residual_abs           # mean |y(k) - ny(k)| over the window, (6.1) with |.|
  window: 5
  threshold: 0.151             # degrees: identify.sh's suggestion (1.5 x the largest windowed
                               # nominal residual of the excitation)
  start_step: 100
hardware:
  bridge: ../config/bridges/pendulum.yaml
  driver: pendulum
  driver_params:
    damping_added: 2.0         # N*m*s/rad, on top of the joint's 0.5
    coulomb_added: 1.5         # N*m
    friction_onset: 10.0       # s after the first command (step 500)
