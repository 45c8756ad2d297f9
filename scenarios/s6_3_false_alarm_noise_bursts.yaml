# Section 6.3: unexpected noise raises alarms; no bank model explains noise, so the status goes
# unanticipated, and once the residual is quiet again the double check flags a false alarm and
# returns to nominal.
name: s6_3_false_alarm_noise_bursts
section: '6.3'
description: "False alarms: no failure; uniform measurement noise bursts at 78-81 (+-0.3), 212-215 (+-0.23) and 465-466 (+-0.85) on the general case (Figs. 6.21-6.23). Run length not given, 600 steps."
steps: 600
seed: 0
mode: lockstep
plant:
  model: expression            # (4.13), known to the regulator only as an NN model
  params: {dt: 0.01}
  equations:
    - '0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 5*u(k)'
  y_initial: []
  u_limits: [-1.5, 1.5]        # the NN models' validated input domain
  output_limit: 10.0
failures: []
noise:
  bursts:
    - {from: 78, to: 81, amplitude: 0.3}
    - {from: 212, to: 215, amplitude: 0.23}
    - {from: 465, to: 466, amplitude: 0.85}
reference:
  r: '0.2*sin(k*pi/100)'
  a: [0.6, 0.2]
regulator:
  law: search                  # the unanticipated case: the general law of case 4 (4.4.1)
  nominal: nn
  nominal_model: case4_nominal_model
  nominal_controller: case4_nominal_controller
  a: 10.0
  estimator:
    type: lmbr
    layers: [3, 3, 1]
    inputs: ['y(k)', 'y(k-1)', 'u(k)']
    window: 20
    max_iterations: 5
    regularization: true
    warmup: 10
  search:
    learning_rate: 0.01
    rate_min: 1.0e-5
    rate_max: 0.1
    max_iterations: 20
    increase: 1.5
    decrease: 0.5
    u_tolerance: 1.0e-6
    start: compensated
detector:
  type: residual_mse           # (6.1)
  window: 5
  evaluate_every: 5
  threshold: 7.0e-5            # section 6.2
diagnosis:
  enabled: true
  bank: banks/case4_6_8.yaml   # (6.8), NN-realized
  window: 10
  threshold: 1.0e-4            # section 6.2.2
  confirm_windows: 2
