# scripts/compare.sh: the project's laws side by side with the classical baselines (issue 16).
# Every row runs each law that its scenario admits (the regulator spec refuses the others: they
# show as n/a) on `seeds` seeds, noise-free and under each measurement-noise variance; the
# random sets draw failures no scenario was tuned on (fda_experiments.compare.random_failures).
seeds: 20
laws: [nominal, first, corrective, search, tde, adrc, nf_tde]
noise_variances: [1.0e-4, 4.0e-4]    # besides noise-free: plant units^2, white on every sample
                                     # (noise.variance, replacing the scenario's own)
rows:                                      # every accommodated scenario (a test checks);
                                           # steps: cut some 300 steps after its last event
  - {scenario: s4_1_1_1_abrupt, steps: 600}
  - {scenario: s4_1_1_2_incipient, steps: 600}
  - {scenario: s4_1_2_1_consecutive_abrupt, steps: 600}
  - {scenario: s4_1_2_2_consecutive_incipient, steps: 600}
  - {scenario: s4_1_2_3_abrupt_then_incipient, steps: 600}
  - {scenario: s4_1_2_3_incipient_then_abrupt, steps: 600}
  - {scenario: s4_1_3_three_tank, noise_variances: [1.0e-6, 4.0e-6]}   # levels ~0.2 m
  - {scenario: s4_1_4_false_alarm, steps: 600}
  - {scenario: s4_1_5_noise_abrupt_then_incipient, steps: 600}
  - {scenario: s4_1_5_noise_consecutive_abrupt, steps: 600}
  - {scenario: s4_1_5_noise_consecutive_incipient, steps: 600}
  - {scenario: s4_1_5_noise_incipient_then_abrupt, steps: 600}
  - {scenario: s4_2_1_window10_abrupt, steps: 500}
  - {scenario: s4_2_1_window20_abrupt, steps: 500}
  - {scenario: s4_2_1_window20_incipient, steps: 500}
  - {scenario: s4_2_2_abrupt, steps: 500}
  - {scenario: s4_2_2_incipient, steps: 500}
  - {scenario: s4_2_3_noise_example1_abrupt, steps: 500}
  - {scenario: s4_2_3_noise_example2_incipient, steps: 500}
  - {scenario: s4_3_1_abrupt_incipient, steps: 500}
  - {scenario: s4_3_2_abrupt}
  - {scenario: s4_4_1_abrupt}
  - {scenario: s4_4_2_abrupt}
  - {scenario: s4_4_3_mimo}
  - {scenario: s4_4_4_false_alarm}
  - {scenario: s5_1_sinusoid, steps: 1500, noise_variances: [4.0, 16.0]}   # rpm; the text's std 2
  - {scenario: s5_2_constant_1200rpm, steps: 1500, noise_variances: [4.0, 16.0]}
  - {scenario: s5_3_constant_500rpm, steps: 1500, noise_variances: [4.0, 16.0]}
  - {scenario: s5_4_sinusoid_low_speed, steps: 1500, noise_variances: [4.0, 16.0]}
  - {scenario: s6_2_1_1_anticipated_then_combined}
  - {scenario: s6_2_1_2_anticipated_then_unanticipated}
  - {scenario: s6_2_1_3_threshold_1e-4}
  - {scenario: s6_2_2_1_nn_anticipated_then_unanticipated}
  - {scenario: s6_2_2_2_nn_slow_incipient_then_abrupt}
  - {scenario: s6_2_2_3_nn_anticipated_then_unanticipated}
  - {scenario: s6_3_false_alarm_noise_bursts}
random_sets:
  - name: NARMA (4.1)
    scenario: s4_1_0_no_failure            # the plant, reference and regulator; failures drawn
    steps: 500
    failures: 50
    seeds: [101, 202]                      # set A and set B: disjoint draws
    input_slope: 0.005                     # the most a failure changes dy(k+1)/du(k): half
                                           # of the plant's dt/m = 0.01
  - name: case 4 (4.13)
    scenario: s4_4_1_abrupt
    steps: 500
    failures: 20
    seeds: [303, 404]
    input_slope: 1.0                       # half of |2 u - 5| >= 2 on the limits [-1.5, 1.5]
