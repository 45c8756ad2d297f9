# Section 4.1.1.1: NARMA plant (4.1) with a single abrupt failure b*sin(y(k)*y(k-1)), b = 0.5, T = 100.
name: s4_1_1_1_abrupt
section: '4.1.1.1'
description: Single abrupt failure of the NARMA plant, 2,000 steps as stated in the text.
steps: 2000
seed: 0
mode: lockstep
plant:
  model: narma                 # (4.1)
  params: {dt: 0.01, c: 5.0, k1: 100.0, m: 1.0}
  y_initial: [0.0, 0.0]        # y(0), y(-1): not given by the text
  output_limit: 10.0
failures:
  - name: f1
    T: 100
    profile: abrupt            # beta(k - T) = U(k - T)
    expression: '0.5*sin(y(k)*y(k-1))'
reference:                     # section 4.1.1 reference model
  r: '0.2*sin(k*pi/100)'
  a: [0.6, 0.2]                # y_d(k+1) = 0.6 y_d(k) + 0.2 y_d(k-1) + r(k)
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
  type: tracking_mse           # (3.57)
  window: 5                    # omega
  threshold: 1.0e-5            # lambda
