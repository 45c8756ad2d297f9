# Section 6.2.2.2: the slow incipient failure 2 is recognized only near step 300, when its
# profile is close to 1; failure 3 then adds to it (together: no bank model).
name: s6_2_2_2_nn_slow_incipient_then_abrupt
section: '6.2.2.2'
description: "MM-FDA, general case, scenario 2 (6.10): slow incipient anticipated failure 2 (alpha 0.009) at 25, abrupt anticipated failure 3 at 601; NN-realized bank (Figs. 6.15-6.17). Run length not given, 800 steps."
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
    T: 25
    profile: incipient
    alpha: 0.009
    expression: '0.05*y(k)*cos(u(k))'
    bank_model: post_failure_2
  - name: f2
    T: 601
    profile: abrupt
    expression: '-0.8*u(k)**2 + 3.5*u(k)'
    bank_model: post_failure_3     # itself anticipated; with failure 2 still acting, unknown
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
