# Section 5.3, experiment 3: hold 500 rpm under an 18-30 % brake load from step 500, peaking
# around step 3175. Nominal control (5.6) lets the motor almost stop (text: steps 2500-3850); the
# first and the corrective law keep it at speed. Real time at 100 Hz (mode realtime); --mode
# lockstep runs it as fast as possible, bit for bit reproducible.
name: s5_3_constant_500rpm
section: '5.3'
description: DC motor at 500 rpm under an 18-30 % time-varying brake load from step 500.
steps: 5000
seed: 0
mode: realtime
period: 0.01                   # the DSP's sampling period (s)
plant:
  model: dc_motor              # simulated motor + dynamometer (fda_plant.motor); y in rpm, u in V
  # (5.3) as scripts/identify.sh identified it (20,000 steps of (5.4), seed 0; the true
  # zero-order-hold values are 0.7126606 and 6.0750315)
  params: {dt: 0.01, f_linear: 0.7130970, g_linear: 6.0658650}
  u_limits: [-120.0, 120.0]    # amplifier output (V); the motor is rated 90 V
  output_limit: 4000.0         # rpm
failures:
  - name: brake                # the "unknown and unanticipated workload" of the brake dial
    T: 500
    load: '0.18 + 0.12*(1 - cos(2*pi*(k - 500)/5350))/2'   # 18-30 % of the rated load
noise:
  std: 2.0                     # speed measurement noise (rpm)
reference:                     # the linear reference model of (5.8), settling at 5 x 100 = 500 rpm
  r: '100'
  a: [0.6, 0.2]
regulator:
  law: nominal                 # nominal | first | corrective; --law overrides
  nominal: sliding             # (5.6): (3.30) without the estimator, with a = 1
  a: 1.0
  estimator:                   # 1-5-5-1 MLP, static back-propagation (chapter V)
    layers: [1, 5, 5, 1]
    inputs: ['y(k)/1000']      # the speed, scaled to the network's range
    activation: tanh
    learning_rate: 0.05
    steps_per_sample: 1
    target_average: 10         # the target: the mean residual over every 10 steps (chapter V)
  corrective:                  # (3.51)-(3.56) with l = 20, delta = 10 (chapter V)
    eta0: 300.0
    epsilon: 100.0
    delta: 10.0
    window: 20
    d_estimate: analytic
  emergency:
    surface_bound: 1.0e6
    saturation_steps: 200
detector:
  type: tracking_abs           # (3.57) with the absolute value (chapter V), window 5
  window: 5
  threshold: 23.0              # rpm: as scripts/identify.sh suggests (22.9; the text: 100)
  start_step: 100              # the first second, from rest, is no failure (identify.sh
                               # leaves it out of the threshold too)
