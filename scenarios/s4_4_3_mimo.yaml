# Section 4.4.3, (4.14): a two-input two-output plant; one shared 3-4-2 estimator, and the search
# moves u along the mean of the two outputs' gradient directions (the text's choice).
name: s4_4_3_mimo
section: '4.4.3'
description: "Case 4, example 3 (4.14): MIMO plant, failures at 15 (output 2), 25 and 123 (output 1); 4-75-2 NN model, 4-40-2 NN controller, 3-4-2 LM-BR estimator, 25-sample window (Figs. 4.82-4.89). Run length not given, 500 steps."
steps: 500
seed: 0
mode: lockstep
plant:
  model: expression            # not linear in control: known to the regulator only as an NN model
  params: {dt: 0.01}           # the text gives no period; the sliding surface (3.1) uses dt
  equations:
    - 'y1(k)/(1 + y2(k)**2) + u1(k)**2 + u2(k)**2 - 16*u1(k) - 20*u2(k)'
    - 'y1(k)*y2(k)/(1 + y2(k)**2) + u1(k)*u2(k) + 20*u1(k) - 5*u2(k)'
  y_initial: []
  u_limits: [-1.5, 1.5]        # the NN nominal model's validated input domain (section 4.3.3)
  output_limit: 10.0
failures:
  - name: f10
    T: 25
    profile: abrupt
    channel: 0
    expression: '0.1*(k-25)/20*y1(k)*cos(u1(k))'
  - name: f11
    T: 123
    profile: abrupt
    channel: 0
    expression: '0.6*y1(k)*y2(k)'
  - name: f20
    T: 15
    profile: abrupt
    channel: 1
    expression: '0.1*y1(k)*y2(k)'
reference:                     # the text gives none for 4.4.3; our choice, one per output
  r: ['0.2*sin(k*pi/100)', '0.2*cos(k*pi/100)']
  a: [0.6, 0.2]
regulator:
  law: search                  # gradient search (3.10)-(3.15); nominal for the comparison
  nominal: nn                  # the off-line NN nominal controller (section 4.3.1)
  nominal_model: mimo_nominal_model
  nominal_controller: mimo_nominal_controller
  a: 10.0                      # sliding surface (4.4)
  estimator:                   # initialized at the first alarm
    type: lmbr                 # Levenberg-Marquardt with Bayesian regularization (case 2)
    layers: [3, 4, 2]
    inputs: ['y1(k)', 'y2(k)', 'u1(k)']
    window: 25                 # j of (3.25)
    max_iterations: 5          # LM iterations per step, warm-started
    regularization: true
    warmup: 10                 # the search starts once 10 samples are in (as in section 4.2)
  supervisor:                  # restarts on non-finite numbers or u beyond the limits only:
    innovation_factor: 0       # after the third failure (123) the coupled outputs' errors grow
                               # for several samples, which the innovation test takes for a
                               # runaway; its restarts there cost more than they save (docs)
  search:                      # section 3.1.1 variable learning rate
    learning_rate: 0.001       # |J J^T| up to ~780: the step is stable below 2/780
    rate_min: 1.0e-6
    rate_max: 0.0025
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
