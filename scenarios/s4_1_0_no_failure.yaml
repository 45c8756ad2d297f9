# Section 4.1 baseline: the NARMA plant (4.1) with no failure under its nominal controller (4.3).
# The deadbeat controller inverts the exact model, so y(k) = y_d(k) up to rounding.
name: s4_1_0_no_failure
section: '4.1'
description: Fault-free NARMA plant tracking the section 4.1.1 reference.
steps: 800
seed: 0
plant:
  model: narma
  params: {dt: 0.01, c: 5.0, k1: 100.0, m: 1.0}
  y_initial: [0.0, 0.0]
failures: []
regulator:
  law: nominal                 # nominal | first (3.30) | corrective (3.51)-(3.56); --law overrides
  a: 10.0                      # sliding surface (4.4)
  estimator:                   # on-line NN estimator, initialized at the first alarm
    layers: [2, 30, 30, 1]     # 2-30-30-1 MLP (section 4.1.1)
    inputs: ['y(k)', 'y(k-1)']
    activation: tanh
    learning_rate: 0.15        # 3 steps of 0.15: the trajectories of 5 of 0.1 (docs/scenarios.md)
    steps_per_sample: 3        # back-propagation steps per new sample (not stated in the text)
  corrective:
    eta0: 0.5                  # section 4.1.1
    delta: 1.0e-3
    window: 10                 # l
    epsilon: 0.01              # our choice
    d_estimate: analytic       # a + 1/dt; finite_difference (3.55) diverged on 4.1.2.1 (docs)
    d_range: [10.0, 220.0]     # [a, 2 (a + 1/dt)]
detector:
  type: tracking_mse
  window: 5
  threshold: 1.0e-5
