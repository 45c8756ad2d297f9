# Section 4.2.2, consecutive incipient failures.
name: s4_2_2_incipient
section: '4.2.2'
description: "Case 2, example 2 (4.11), consecutive incipient failures; 3-3-1 LM-BR estimator, 20-sample window (Figs. 4.56-4.59). Run length not given, 800 steps."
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
    profile: incipient
    alpha: 0.05
    expression: '0.5*sin(y(k)*y(k-1))'
  - name: f2
    T: 100
    profile: incipient
    alpha: 0.05
    expression: '0.005*y(k)*u(k)'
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
    layers: [3, 3, 1]
    inputs: ['y(k)', 'y(k-1)', '0.01*u(k)']   # u(k) scaled by dt/m: |u| reaches ~50 (docs)
    window: 20                 # j of (3.25): the most recent samples
    max_iterations: 5          # LM iterations per step, warm-started
    regularization: true
    warmup: 10                 # the search starts once 10 samples are in, as with j = 10 (the
                               # text: "after the time step 32"); the window then fills to j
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
