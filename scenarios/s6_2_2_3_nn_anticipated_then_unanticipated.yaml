# Section 6.2.2.3: post failure 1 recognized within about 10 steps, accommodated until the
# time-varying failure at 523.
name: s6_2_2_3_nn_anticipated_then_unanticipated
section: '6.2.2.3'
description: "MM-FDA, general case, scenario 3 (6.11): abrupt anticipated failure 1 at 68, incipient unanticipated 0.6 k/510 y y1 at 523; NN-realized bank (Figs. 6.18-6.20). Run length not given, 800 steps."
steps: 800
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
failures:
  - name: f1
    T: 68
    profile: abrupt
    expression: '-(0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 5*u(k)) + 0.06*y(k)**2 + 4*u(k)'
    bank_model: post_failure_1
  - name: f2
    T: 523
    profile: incipient
    alpha: 0.2
    expression: '0.6*k/510*y(k)*y(k-1)'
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
