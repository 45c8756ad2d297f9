# Section 4.3.1, (4.12): the nominal plant is not linear in control and is known only through a
# 3-30-1 NN model trained off-line; the failures depend on past outputs only (case 3).
name: s4_3_1_abrupt_incipient
section: '4.3.1'
description: "Case 3, example 1 (4.12): time-varying abrupt failure at 20 and incipient failure at 103; NN nominal model and controller, 3-2-2-1 back-propagation estimator (Figs. 4.70-4.73). Run length not given, 800 steps."
steps: 800
seed: 0
mode: lockstep
plant:
  model: expression            # not linear in control: known to the regulator only as an NN model
  params: {dt: 0.01}           # the text gives no period; the sliding surface (3.1) uses dt
  equations:
    - '0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 20*u(k)'
  y_initial: []
  u_limits: [-1.5, 1.5]        # the NN nominal model's validated input domain (section 4.3.3)
  output_limit: 10.0
failures:
  - name: f1
    T: 20
    profile: abrupt
    expression: '0.05*k/20*cos(y(k))'
  - name: f2
    T: 103
    profile: incipient
    alpha: 0.05
    origin: 100                # (1 - exp(-0.05 (k - 100))) U(k - 103), as written
    expression: '0.6*sqrt(abs(y(k)*y(k-1)))'
reference:
  r: '0.2*sin(k*pi/100)'       # the reference model of 4.1.1 (the text gives none for case 3)
  a: [0.6, 0.2]
regulator:
  law: search                  # gradient search (3.10)-(3.15); nominal for the comparison
  nominal: nn                  # the off-line NN nominal controller (section 4.3.1)
  nominal_model: case3_nominal_model
  nominal_controller: case3_nominal_controller
  a: 10.0                      # sliding surface (4.4)
  estimator:                   # initialized at the first alarm
    type: backprop             # static non-batch back-propagation, as in case 1
    layers: [3, 2, 2, 1]       # 3-2-2-1 MLP (section 4.3.1)
    inputs: ['y(k)', 'y(k-1)', 'y(k-2)']   # the failure ignores u(k) (case 3); our choice
    activation: tanh
    learning_rate: 0.1
    steps_per_sample: 5
  search:                      # section 3.1.1 variable learning rate
    learning_rate: 0.001       # dN^y/du = 2u - 20: a rate ~1/(2 G^2) = 0.00125 solves in one step
    rate_min: 1.0e-6
    rate_max: 0.01
    max_iterations: 20
    increase: 1.5              # g
    decrease: 0.5              # q
    u_tolerance: 1.0e-6         # |step| below this: u(k) has converged
    start: compensated         # NN controller aimed at Desire - nfy (docs)
detector:
  type: tracking_mse
  window: 5
  threshold: 1.0e-5            # the text's lambda; step 3 of the off-line stage: the NN nominal
                               # loop's 5-sample MSE stays below 4e-7 (training block of the files)
