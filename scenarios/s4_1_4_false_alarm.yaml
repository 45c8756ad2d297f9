# Section 4.1.4: false alarm. The system of 4.1.2.3 with a false failure detection forced at
# step 100 and the failure dynamics eliminated: the estimator starts and must learn "no failure".
name: s4_1_4_false_alarm
section: '4.1.4'
description: Forced false alarm at step 100 with no failure; run length not given, 800 steps.
steps: 800
seed: 0
mode: lockstep
plant:
  model: narma
  params: {dt: 0.01, c: 5.0, k1: 100.0, m: 1.0}
  y_initial: [0.0, 0.0]
  output_limit: 10.0
failures: []                   # eliminated right after the (false) detection
reference:
  r: '0.2*sin(k*pi/100)'
  a: [0.6, 0.2]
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
  forced_alarm_step: 100       # the false failure detection signal of the text
