# Chapter V, the last off-line step: the nominal controller (5.6) on the fault-free motor, with its
# measurement noise, to choose the detection threshold ("the system response under nominal
# controller is tested using this criterion with the presence of measurement noises. The on-line
# fault detection threshold value is decided as 100"). scripts/identify.sh runs it after the fit
# (with the identified model) and suggests the threshold from its detection index; the threshold
# here is out of reach on purpose, so that nothing fires.
name: s5_0_nominal_check
section: '5'
description: Fault-free DC motor under nominal control (5.6) over the speed range of (5.8).
steps: 3000
seed: 0
mode: realtime
period: 0.01
plant:
  model: dc_motor
  # (5.3) as scripts/identify.sh identified it; identify.sh passes its own fit with --params
  params: {dt: 0.01, f_linear: 0.7130970, g_linear: 6.0658650}
  u_limits: [-120.0, 120.0]
  output_limit: 4000.0
failures: []
noise:
  std: 2.0
reference:                     # the sinusoid of (5.8): 0-2000 rpm, the range of experiments 1-4
  r: '200*sin(k*pi/1000) + 200'
  a: [0.6, 0.2]
regulator:
  law: nominal
  nominal: sliding             # (5.6) with a = 1
  a: 1.0
detector:
  type: tracking_abs           # (3.57) with the absolute value, window 5
  window: 5
  threshold: 1.0e9             # rpm: never, this run measures the index
