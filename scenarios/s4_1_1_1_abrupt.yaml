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
  law: nominal
detector:
  type: tracking_mse           # (3.57)
  window: 5                    # omega
  threshold: 1.0e-5            # lambda
