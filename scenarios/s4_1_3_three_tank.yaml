# Section 4.1.3: the three-tank benchmark (4.6)-(4.10). Abrupt leak in tank 1 at T1 = 270, incipient
# leak in tank 2 at T2 = 426 (alpha 0.063); the pumps must keep tanks 1 and 2 at 0.2 m.
name: s4_1_3_three_tank
section: '4.1.3'
description: Three tanks with leaks in tanks 1 and 2; run length not given, 1,000 steps (100 s).
steps: 1000
seed: 0
mode: lockstep
plant:
  model: three_tank            # (4.6), forward Euler (4.7) at dt = 0.1 s
  params: {dt: 0.1, A: 0.0154, Sp: 5.0e-5, c1: 1.0, c2: 0.8, c3: 1.0, g: 9.81}
  y_initial: [[0.15, 0.15, 0.15], [0.15, 0.15, 0.15]]   # x(0), x(-1) (m)
  u_limits: [0.0, 0.01]        # pump flows (m^3/s): pumps do not run backwards; our bound
  output_limit: 0.69           # tank height (m); levels are clipped to [0, 0.69]
  uncertainty: [3.5e-4, 2.05e-4, 6.5e-5]   # eta_bar_i of (4.8)
failures:                      # (4.10), added to x(k+1) as in (4.5)
  - name: leak1
    T: 270
    profile: abrupt
    channel: 0
    expression: '-1.0*pi*0.073**2*sqrt(2*9.81*y1(k))'
  - name: leak2
    T: 426
    profile: incipient
    alpha: 0.063
    channel: 1
    expression: '-0.8*pi*0.084**2*sqrt(2*9.81*y2(k))'
reference:                     # x_d(k) = 0.2 m for every tank
  r: '0.2'
  a: []
  y_initial: [0.2]
regulator:
  law: nominal                 # nominal | first | corrective; --law overrides
  nominal: sliding             # (4.9): (3.30) without the estimator
  a: 10.0
  estimator:                   # two 1-5-5-1 MLPs, one per leaking tank
    layers: [1, 5, 5, 1]
    inputs: [['y1(k)'], ['y2(k)']]
    activation: tanh
    learning_rate: 0.1
    steps_per_sample: 5
  corrective:
    eta0: 0.5
    eta0_from_output: true     # initial upper bounds = current levels (section 4.1.3)
    delta: 1.0e-3
    window: 10                 # l
    epsilon: 0.01
    d_estimate: analytic
    d_range: [10.0, 20.0]
  emergency:
    surface_bound: 1.0e4
    saturation_steps: 50
detector:
  type: tracking_mse           # x1, x2 over a 5-step window
  window: 5
  threshold: 2.0e-3
