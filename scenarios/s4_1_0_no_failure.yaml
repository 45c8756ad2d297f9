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
  law: nominal
detector:
  type: tracking_mse
  window: 5
  threshold: 1.0e-5
