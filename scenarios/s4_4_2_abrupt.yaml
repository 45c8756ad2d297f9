# Section 4.4.2: the first failure cancels (most of) the nominal dynamics, as the text writes it:
# -(0.3 y + 0.6 y1 + 2u^2 + 5u) + 0.05 k/20 y^2 + 4u; the second (beta1 beta2 0.6 y y1) at 171.
name: s4_4_2_abrupt
section: '4.4.2'
description: "Case 4, example 2: at 25 the first failure replaces the nominal dynamics by a different time-varying system; a second failure at 171 (Figs. 4.80-4.81). Run length not given, 500 steps."
steps: 500
seed: 0
mode: lockstep
plant:
  model: expression            # not linear in control: known to the regulator only as an NN model
  params: {dt: 0.01}           # the text gives no period; the sliding surface (3.1) uses dt
  equations:
    - '0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 5*u(k)'
  y_initial: []
  u_limits: [-1.5, 1.5]        # the NN nominal model's validated input domain (section 4.3.3)
  output_limit: 10.0
failures:
  - name: f1
    T: 25
    profile: abrupt
    expression: '-(0.3*y(k) + 0.6*y(k-1) + 2*u(k)**2 + 5*u(k)) + 0.05*k/20*y(k)**2 + 4*u(k)'
  - name: f2
    T: 171
    profile: abrupt
    expression: '0.6*y(k)*y(k-1)'
reference:
  r: '0.2*sin(k*pi/100)'       # the reference model of 4.1.1 (the text gives none for case 4)
  a: [0.6, 0.2]
regulator:
  law: search                  # gradient search (3.10)-(3.15); nominal for the comparison
  nominal: nn                  # the off-line NN nominal controller (section 4.3.1)
  nominal_model: case4_nominal_model
  nominal_controller: case4_nominal_controller
  a: 10.0                      # sliding surface (4.4)
  estimator:                   # initialized at the first alarm
    type: lmbr                 # Levenberg-Marquardt with Bayesian regularization (case 2)
    layers: [3, 3, 1]
    inputs: ['y(k)', 'y(k-1)', 'u(k)']
    window: 20                 # j of (3.25)
    max_iterations: 10         # LM iterations per step, warm-started: "the learning process ...
                               # usually converges within 10 iterations" (section 7.1)
    regularization: true
    warmup: 7                  # the search starts once 7 samples are in: with 10 (section
                               # 4.2) an oracle exact from there on is only 5.67x better than
                               # nominal control, and the runs reach 4.7-5.1x (docs)
  search:                      # section 3.1.1 variable learning rate
    learning_rate: 0.01        # dN^y/du = 2u - 5: a rate ~1/(2 G^2) = 0.02 solves in one step
    rate_min: 1.0e-5
    rate_max: 0.1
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
