# Section 6.2.1.1: the multiple-model FDA of chapter VI on the NARMA plant. After the alarm the
# status goes unanticipated, then anticipated (post failure 1) once the signatures match; the two
# failures together (from 430) match no bank model.
name: s6_2_1_1_anticipated_then_combined
section: '6.2.1.1'
description: "MM-FDA, case 1, scenario 1 (6.5): incipient anticipated failure 1 at 125, abrupt anticipated failure 2 at 430 (together unanticipated) (Figs. 6.3-6.5). Run length not given; 800 steps give the text cost figure."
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
    T: 125
    profile: incipient
    alpha: 0.8
    expression: '1 - exp(-0.7*abs(y(k) - y(k-1)))'
    bank_model: post_failure_1
  - name: f2
    T: 430
    profile: abrupt
    expression: '0.46*y(k)*y(k-1)'
    bank_model: post_failure_2
reference:
  r: '0.2*sin(k*pi/100)'
  a: [0.6, 0.2]
regulator:
  law: first                   # "the first control law (3.30) is used in all the simulation
  a: 10.0                      #  tests of this case" (section 6.2.1.2)
  estimator:                   # the unanticipated case's on-line estimator (section 4.1.1)
    layers: [2, 30, 30, 1]
    inputs: ['y(k)', 'y(k-1)']
    activation: tanh
    learning_rate: 0.1
    steps_per_sample: 5
detector:
  type: residual_mse           # (6.1): mean square of ny(k) - y(k)
  window: 5                    # omega_f
  evaluate_every: 5            # every omega_f steps: the source switches at most once a window
  threshold: 7.0e-5            # section 6.2
diagnosis:
  enabled: true
  bank: banks/case1_6_3.yaml   # (6.3), (6.4)
  window: 10                   # omega_fdiag
  threshold: 5.0e-6          # of (6.2), for every bank model
  confirm_windows: 2           # quiet evaluations that revoke an alarm (the "double check")
