# Section 4.1.5: section 4.1.2.3 (abrupt, then incipient) case with Gaussian measurement noise of
# variance 4e-4 (std 0.02); every computation uses the noisy measurements.
name: s4_1_5_noise_abrupt_then_incipient
section: '4.1.5'
description: Mixed failures of the NARMA plant, abrupt first; run length not given, 800 steps. With measurement noise of variance 4e-4.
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
    T: 100
    profile: abrupt
    expression: '1 - exp(-0.43*abs(y(k) - y(k-1)))'
  - name: f2
    T: 140
    profile: incipient
    alpha: 0.08
    expression: '0.6*cos(y(k)*y(k-1))'
noise:
  variance: 4.0e-4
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
    learning_rate: 0.1         # under noise 3 steps of 0.1, not 0.15: the corrective law then
                               # stays bounded on 40 of 40 seeds (docs/scenarios.md, "4.1.5")
    steps_per_sample: 3        # back-propagation steps per new sample (not stated in the text)
  corrective:
    eta0: 0.5                  # section 4.1.1
    delta: 0.1                 # scaled to the noise: pure noise moves Omega by ~0.02-0.05 (docs)
    window: 10                 # l
    epsilon: 0.01              # our choice
    d_estimate: analytic       # a + 1/dt; finite_difference (3.55) diverged on 4.1.2.1 (docs)
    d_range: [10.0, 220.0]     # [a, 2 (a + 1/dt)]
detector:
  type: tracking_mse
  window: 5
  threshold: 1.0e-5
