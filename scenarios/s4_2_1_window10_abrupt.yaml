# Section 4.2.1: the consecutive abrupt failures of 4.1.2.1, treated as case 2 (the estimator is
# not told the failure ignores u(k)), with a 10-sample window. The text (4.2.4) says some of its
# 10-sample runs lose control; none of ours does (0 of seeds 0-9, with our first LM fits and with
# trainbr's), and 20 samples track only a few % better here: docs/reproduction.md, rows
# 4.2.1-window10-control and 4.2.1-window20 (known deviations, docs/scenarios.md).
name: s4_2_1_window10_abrupt
section: '4.2.1'
description: "Case 2, example 1: the consecutive abrupt failures of 4.1.2.1 handled without prior knowledge; 3-2-1 LM-BR estimator on a 10-sample window (Figs. 4.40-4.42). Run length not given, 800 steps."
steps: 800
seed: 0
mode: lockstep
plant:
  model: narma
  params: {dt: 0.01, c: 5.0, k1: 100.0, m: 1.0}
  y_initial: [0.0, 0.0]
  output_limit: 10.0
failures:
  - name: f1
    T: 20
    profile: abrupt
    expression: '0.5*sin(y(k)*y(k-1))'
  - name: f2
    T: 100
    profile: abrupt
    expression: '0.5*y(k)*y(k-1)'
reference:
  r: '0.2*sin(k*pi/100)'
  a: [0.6, 0.2]
regulator:
  law: search                  # gradient search (3.10)-(3.15); nominal for the comparison
  nominal: deadbeat            # (4.3)
  nominal_model: analytic      # case 2: the nominal dynamics are known, linear in control
  a: 10.0                      # sliding surface (4.4)
  estimator:                   # initialized at the first alarm
    type: lmbr                 # Levenberg-Marquardt with Bayesian regularization
    layers: [3, 2, 1]
    inputs: ['y(k)', 'y(k-1)', '0.01*u(k)']   # u(k) scaled by dt/m: |u| reaches ~50 (docs)
    window: 10                 # j of (3.25): the most recent samples
    max_iterations: 5          # LM iterations per step, warm-started
    regularization: true
  search:                      # section 3.1.1 variable learning rate
    learning_rate: 5000.0      # 1/(2 G^2) with G = dN^y/du = dt/m = 0.01: one step solves
    rate_min: 1.0
    rate_max: 100000.0
    increase: 1.5              # g
    decrease: 0.5              # q
    max_iterations: 20
    u_tolerance: 1.0e-6         # |step| below this: u(k) has converged
    start: compensated         # nominal controller aimed at Desire - nfy (docs)
detector:
  type: tracking_mse
  window: 5
  threshold: 1.0e-5
