# Chapter VI (sections 6.2 and 6.3: fault diagnosis with a bank of post-failure models): what the
# text claims, and the criterion each row of the reproduction report (scripts/reproduce.sh) is
# judged by. Read by fda_experiments.reproduction_claims; a criterion names a check of
# fda_experiments.reproduce (its docstring states what it measures and why its band is what it is)
# and gives its parameters.
#
# A row: id (unique; its figures go to <out>/<id>/), title, section, figures (the text's), scenario
# (scenarios/<name>.yaml), law (optional: regulator.law override), claim (the text's words in curly
# quotes, our reading outside them), criterion ({check: {parameters}}), and optionally quick (part
# of --quick) with quick_steps (its run length there), plot_from (the row whose figures show this
# row's run) with show (the figure stems to link), note_from (a shared note of notes:) and note
# (printed under the table when the row does not pass).
format: fda-reproduction-claims
version: 1
notes:
  within: >-
    The status changes only at the detector's evaluations, every omega_f = 5 steps (6.1), and a
    signature matches once the omega_fdiag = 10-sample window of (6.2) holds no sample from before
    the onset (there r(k) = 0 while pf_i(k) is not). With the text's omega_f and omega_fdiag that
    is 10 to 14 steps after an onset, depending on where the onset falls between two evaluations;
    within 10 otherwise needs a match on a window that still holds pre-onset samples.
    docs/scenarios.md lists it.
rows:

  - id: '6.2.1.1-status'
    title: status sequence, recognition delay
    section: '6.2.1.1'
    figures: Figs. 6.3-6.5
    scenario: s6_2_1_1_anticipated_then_combined
    claim: >-
      “switched to the unanticipated situation”, then post failure 1 “Approximately 10 to 15 time
      steps later”, unanticipated after “the time step reaches 430”
    criterion:
      recognition:
        model: post_failure_1
        within_alarm: 20
        within_onset: null
        then_within: 10
        changes: 4
    quick: true

  - id: '6.2.1.1-saving'
    title: cost saved by the bank
    section: '6.2.1.1'
    figures: Fig. 6.4
    scenario: s6_2_1_1_anticipated_then_combined
    claim: >-
      “approximately 43% of the computational cost has been saved”, “while the computational
      complexity for fault diagnosis process is ignorable, compared with the cost under the
      unanticipated situations”
    criterion: {cost_saving: {text: 0.43, points: 0.1, total_band: [0.25, 0.6]}}
    plot_from: '6.2.1.1-status'
    show: [status]

  - id: '6.2.1.2'
    title: post failure 3, then unanticipated
    section: '6.2.1.2'
    figures: Figs. 6.6-6.8
    scenario: s6_2_1_2_anticipated_then_unanticipated
    claim: >-
      “recognized as the post failure 3 and properly accommodated within 10 time steps until the
      second failure appears”
    criterion:
      recognized_within:
        model: post_failure_3
        text_delay: 10
        within_alarm: 10
        then_within: 15
    note_from: within

  - id: '6.2.1.3'
    title: 'threshold 1e-4: bouncing'
    section: '6.2.1.3'
    figures: Figs. 6.9-6.11
    scenario: s6_2_1_3_threshold_1e-4
    claim: >-
      “bouncing around between post failure 2 and the unanticipated situation, three times after
      time step 550”
    criterion: {bouncing: {after: 550, model: post_failure_2, low: 2, high: 4}}

  - id: '6.2.2.1'
    title: 'NN bank: post failure 3, then unanticipated'
    section: '6.2.2.1'
    figures: Figs. 6.12-6.14
    scenario: s6_2_2_1_nn_anticipated_then_unanticipated
    claim: >-
      “quickly recognized by the diagnosis process”; after 314 “an unanticipated situation has
      occurred”
    criterion:
      recognition:
        model: post_failure_3
        within_alarm: 15
        within_onset: 15
        then_within: 15
    quick: true

  - id: '6.2.2.2'
    title: 'NN bank: slow incipient failure'
    section: '6.2.2.2'
    figures: Figs. 6.15-6.17
    scenario: s6_2_2_2_nn_slow_incipient_then_abrupt
    claim: >-
      “can not be sure of the actual failure situation until the time step almost reaches 300”;
      “some diagnostic oscillation before time step 290”
    criterion: {slow_recognition: {model: post_failure_2, low: 250, high: 320, before: 290}}

  - id: '6.2.2.3'
    title: 'NN bank: post failure 1, then unanticipated'
    section: '6.2.2.3'
    figures: Figs. 6.18-6.20
    scenario: s6_2_2_3_nn_anticipated_then_unanticipated
    claim: >-
      “identified as post failure 1 within 10 time steps”, unanticipated after the failure at 523
    criterion:
      recognized_within:
        model: post_failure_1
        text_delay: 10
        within_alarm: 10
        then_within: 15
    note_from: within

  - id: '6.3'
    title: false alarms from noise bursts
    section: '6.3'
    figures: Figs. 6.21-6.23
    scenario: s6_3_false_alarm_noise_bursts
    claim: >-
      “After a double check of this situation, the fault detection scheme flags a false alarm
      signal and the system status is switched back to the nominal condition.”
    criterion: {false_alarm_bursts: {grace: 40}}
    quick: true
