# Chapter IV (sections 4.1 to 4.4: the NARMA, three-tank and general-case plants): what the text
# claims, and the criterion each row of the reproduction report (scripts/reproduce.sh) is judged
# by. Read by fda_experiments.reproduction_claims; a criterion names a check of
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
  detector: >-
    The detector (3.57) is read as a sliding window evaluated every step with the chapter's lambda
    = 1e-5 (docs/scenarios.md, "Choices where the text is silent or ambiguous"): it flags a failure
    earlier than the text, and no window alignment reproduces the text's detection steps with that
    lambda.
  case_3: >-
    The search keeps the plant bounded on every seed where nominal control loses it, but its RMS
    error after the first fault is above a fifth of y_d's RMS on some seeds. Cause: the search
    (3.10)-(3.15) stops at the first u(k) whose prediction meets (3.8)/(3.9), |Desire(k) -
    prediction| < |S(k)| (a + 1/dt)^-1, and in case 3 the starting point (the NN controller aimed
    at Desire - nfy) meets it on nearly every step (the share the row prints), so no search step
    runs: the band widens with |S(k)|, and the error decays only at the reaching rate the
    inequality allows, with the estimator's one-step error (RMS 0.015-0.06 in 4.3.1 on seeds 0 and
    4, 0.02 in 4.3.2) on top. The text states the algorithm, not a tighter stop. The quick subset
    checks 4.3.1-nominal instead.
  variance: >-
    The sweep doubles the scenario's noise variance with every other setting kept (the corrective
    law's delta = 0.1 and the detector's lambda of the scenario). A failing row means our regulator
    loses control at a variance more than 4x below the one the text names.
rows:

  - id: '4.1.1.1-nominal'
    title: single abrupt fault, nominal control
    section: '4.1.1.1'
    figures: Fig. 4.1
    scenario: s4_1_1_1_abrupt
    law: nominal
    claim: “a large deviation from the desired trajectory starts after the time step reaches 100”
    criterion: {degrades_after_fault: {min_rms: 0.1}}

  - id: '4.1.1.1-corrective'
    title: single abrupt fault, accommodated
    section: '4.1.1.1'
    figures: Figs. 4.2-4.6
    scenario: s4_1_1_1_abrupt
    law: corrective
    claim: >-
      “drives the output of the unknown faulty system back to the desired trajectory with a small
      range of error”; the first law has “relatively larger error”
    criterion: {beats_nominal: {factor: 0.25, better_than: first}}
    quick: true
    quick_steps: 800

  - id: '4.1.1.1-alarm'
    title: detection step
    section: '4.1.1.1'
    figures: Fig. 4.2
    scenario: s4_1_1_1_abrupt
    law: corrective
    claim: “The fault is actually detected by the control regulator at time step 115.”
    criterion: {alarm_step: {text_step: 115}}
    plot_from: '4.1.1.1-corrective'
    show: [alarm]
    note_from: detector

  - id: '4.1.1.1-tc'
    title: identification converged (T_c)
    section: '4.1.1.1'
    figures: Figs. 4.4-4.5
    scenario: s4_1_1_1_abrupt
    law: corrective
    claim: “At time step, 180, the on-line identification error converges.”
    criterion: {convergence_step: {text_step: 180, text_alarm: 115}}
    plot_from: '4.1.1.1-corrective'
    show: [identification_error, sliding_surface]
    note: >-
      T_c is the first step where the learning criterion Omega (3.56) <= delta. Omega compares the
      summed squared identification errors of two consecutive windows, not the error's size, so T_c
      is partly chance (../shared/SEED_NOTES.md); ours also starts earlier, with the earlier alarm
      (4.1.1.1-alarm); docs/scenarios.md lists it.

  - id: '4.1.1.1-first'
    title: single abrupt fault, first law
    section: '4.1.1.1'
    figures: Figs. 4.7-4.8
    scenario: s4_1_1_1_abrupt
    law: first
    claim: >-
      “both control laws successfully drive the system output back to the desired trajectory within
      a small range of error”
    criterion: {beats_nominal: {factor: 0.5}}

  - id: '4.1.1.2-nominal'
    title: single incipient fault, nominal control
    section: '4.1.1.2'
    figures: Fig. 4.9
    scenario: s4_1_1_2_incipient
    law: nominal
    claim: “the performance degrades slowly after the incipient fault occurs at time step 100”
    criterion: {degrades_after_fault: {min_rms: 0.1}}

  - id: '4.1.1.2-corrective'
    title: single incipient fault, accommodated
    section: '4.1.1.2'
    figures: Figs. 4.10-4.14
    scenario: s4_1_1_2_incipient
    law: corrective
    claim: “Apparently, the result is greatly improved.”
    criterion: {beats_nominal: {factor: 0.25, better_than: first}}

  - id: '4.1.1.2-alarm'
    title: detection step
    section: '4.1.1.2'
    figures: Fig. 4.10
    scenario: s4_1_1_2_incipient
    law: corrective
    claim: “The actual fault is detected at time step 125 in this case.”
    criterion: {alarm_step: {text_step: 125}}
    plot_from: '4.1.1.2-corrective'
    show: [alarm]
    note_from: detector
    note: >-
      docs/scenarios.md lists this case too; the same reading as 4.1.1.1 (and the fast alpha = 0.05
      profile, next row).

  - id: '4.1.1.2-settling'
    title: incipient profile duration
    section: '4.1.1.2'
    figures: Fig. 4.11
    scenario: s4_1_1_2_incipient
    law: corrective
    claim: >-
      “The system dynamics keep changing with time until the time step reaches 900.”; its profile:
      alpha = 0.05
    criterion: {incipient_settling: {text_step: 900, text_alpha: 0.05}}
    plot_from: '4.1.1.2-corrective'
    show: [estimator]
    note: >-
      alpha = 0.05 as printed contradicts the 900 steps, which need alpha of about 0.005; the
      scenario keeps the printed value (docs/scenarios.md; change failures[].alpha for the other
      reading).

  - id: '4.1.1.2-first'
    title: single incipient fault, first law
    section: '4.1.1.2'
    figures: none (section 4.1.6)
    scenario: s4_1_1_2_incipient
    law: first
    claim: >-
      no figure for this case; section 4.1.6: the first law “compensates immediately for the
      failure dynamics”
    criterion: {beats_nominal: {factor: 0.5}}

  - id: '4.1.2.1-nominal'
    title: consecutive abrupt faults, nominal control
    section: '4.1.2.1'
    figures: Fig. 4.15
    scenario: s4_1_2_1_consecutive_abrupt
    law: nominal
    claim: “the system finally becomes unstable and the output goes unbounded after time step 230”
    criterion: {diverges: {low: 220, high: 240}}
    quick: true

  - id: '4.1.2.1-corrective'
    title: consecutive abrupt faults, accommodated
    section: '4.1.2.1'
    figures: Fig. 4.16
    scenario: s4_1_2_1_consecutive_abrupt
    law: corrective
    claim: “the failure dynamics have been properly accommodated”
    criterion: {bounded_over_seeds: {}}

  - id: '4.1.2.1-first'
    title: consecutive abrupt faults, first law
    section: '4.1.2.1'
    figures: Fig. 4.17
    scenario: s4_1_2_1_consecutive_abrupt
    law: first
    claim: >-
      bounded: “the system response under the same failure situations with the first control law”
    criterion: {bounded_over_seeds: {}}

  - id: '4.1.2.2-nominal'
    title: consecutive incipient faults, nominal control
    section: '4.1.2.2'
    figures: Fig. 4.18
    scenario: s4_1_2_2_consecutive_incipient
    law: nominal
    claim: “the system output diverges to infinity” (no step given)
    criterion: {diverges: {low: 1400, high: 1500}}

  - id: '4.1.2.2-corrective'
    title: consecutive incipient faults, accommodated
    section: '4.1.2.2'
    figures: Figs. 4.19-4.21
    scenario: s4_1_2_2_consecutive_incipient
    law: corrective
    claim: “confines the performance error within a bounded range”
    criterion: {bounded_over_seeds: {}}

  - id: '4.1.2.2-first'
    title: consecutive incipient faults, first law
    section: '4.1.2.2'
    figures: Fig. 4.22
    scenario: s4_1_2_2_consecutive_incipient
    law: first
    claim: 'bounded: “the response under the first control law”'
    criterion: {bounded_over_seeds: {}}

  - id: '4.1.2.3-ia-nominal'
    title: incipient then abrupt, nominal control
    section: '4.1.2.3'
    figures: Fig. 4.23
    scenario: s4_1_2_3_incipient_then_abrupt
    law: nominal
    claim: >-
      “the system becomes unstable at time step 240 when it is controlled only by the nominal
      controller”
    criterion: {diverges: {low: 225, high: 255}}

  - id: '4.1.2.3-ia-corrective'
    title: incipient then abrupt, accommodated
    section: '4.1.2.3'
    figures: Fig. 4.24
    scenario: s4_1_2_3_incipient_then_abrupt
    law: corrective
    claim: >-
      “the proposed alternative corrective control law and the first control law successfully
      accommodate both system failures”
    criterion: {bounded_over_seeds: {}}

  - id: '4.1.2.3-ia-first'
    title: incipient then abrupt, first law
    section: '4.1.2.3'
    figures: Fig. 4.25
    scenario: s4_1_2_3_incipient_then_abrupt
    law: first
    claim: >-
      “the proposed alternative corrective control law and the first control law successfully
      accommodate both system failures”
    criterion: {bounded_over_seeds: {}}

  - id: '4.1.2.3-ai-nominal'
    title: abrupt then incipient, nominal control
    section: '4.1.2.3'
    figures: Fig. 4.26
    scenario: s4_1_2_3_abrupt_then_incipient
    law: nominal
    claim: no marker; the baseline of Fig. 4.27's “significant performance improvement”
    criterion: {degrades_after_fault: {min_rms: 0.1}}

  - id: '4.1.2.3-ai-corrective'
    title: abrupt then incipient, accommodated
    section: '4.1.2.3'
    figures: Fig. 4.27
    scenario: s4_1_2_3_abrupt_then_incipient
    law: corrective
    claim: “the significant performance improvement has been achieved”
    criterion: {beats_nominal: {factor: 0.25}}

  - id: '4.1.3-nominal'
    title: three tanks, nominal control
    section: '4.1.3'
    figures: Fig. 4.29
    scenario: s4_1_3_three_tank
    law: nominal
    claim: “the liquid levels eventually drop below the initial condition”
    criterion: {tanks_drop: {}}

  - id: '4.1.3-corrective'
    title: three tanks, accommodated
    section: '4.1.3'
    figures: Fig. 4.30
    scenario: s4_1_3_three_tank
    law: corrective
    claim: “significant performance improvement by proper reconfiguration of the control inputs”
    criterion: {tanks_held: {tolerance: 0.01}}
    quick: true

  - id: '4.1.3-first'
    title: three tanks, first law
    section: '4.1.3'
    figures: Fig. 4.31
    scenario: s4_1_3_three_tank
    law: first
    claim: “The implementation of the first control law for this problem is straightforward”
    criterion: {tanks_held: {tolerance: 0.01}}

  - id: '4.1.3-first-delay'
    title: 'three tanks, first law: delayed compensation'
    section: '4.1.3'
    figures: Fig. 4.31
    scenario: s4_1_3_three_tank
    law: first
    claim: >-
      “the result is shown in Figure 4.31 (i.e., with the same MLP estimators and the delay of
      compensation)”; the delay is U(k - T_c) of (3.51)
    criterion: {compensation_delayed: {tolerance: 0.01}}
    plot_from: '4.1.3-first'
    show: [response]
    note: >-
      The first law (3.30) of fda_regulator applies the estimate from the alarm on; the delay U(k -
      T_c) is part of the corrective law (3.51) only, and the scenario has no field to add it to
      (3.30). Without it the first law still holds both tanks at their reference (row 4.1.3-first),
      so the text's Fig. 4.31 is reproduced, not its way of getting there; docs/scenarios.md lists
      it.

  - id: '4.1.4-delay'
    title: detection delay
    section: '4.1.4'
    figures: Figs. 4.24-4.25
    scenario: s4_1_2_3_incipient_then_abrupt
    law: corrective
    claim: >-
      “One system failure occurred at time step 50 and it was not detected until the time step
      reached 100”
    criterion: {alarm_step: {text_step: 100}}
    plot_from: '4.1.2.3-ia-corrective'
    show: [alarm, response]
    note_from: detector
    note: >-
      Here the incipient failure at 50 is flagged before the abrupt one at 100 arrives, as
      docs/scenarios.md lists.

  - id: '4.1.4-corrective'
    title: false alarm at 100, corrective law
    section: '4.1.4'
    figures: Fig. 4.32
    scenario: s4_1_4_false_alarm
    law: corrective
    claim: >-
      “The on-line estimator is triggered to learn the remaining uncertainty between the nominal
      model and the actual system dynamics”
    criterion: {false_alarm: {max_rms: 0.05}}
    quick: true

  - id: '4.1.4-first'
    title: false alarm at 100, first law
    section: '4.1.4'
    figures: Fig. 4.33
    scenario: s4_1_4_false_alarm
    law: first
    claim: >-
      “The on-line estimator is triggered to learn the remaining uncertainty between the nominal
      model and the actual system dynamics”
    criterion: {false_alarm: {max_rms: 0.05}}

  - id: '4.1.5-consecutive-abrupt'
    title: noise variance 4e-4, consecutive abrupt
    section: '4.1.5'
    figures: Figs. 4.34-4.35
    scenario: s4_1_5_noise_consecutive_abrupt
    law: corrective
    claim: “the system performance degrades significantly in noisy environments”
    criterion: {bounded_over_seeds: {noise_free: s4_1_2_1_consecutive_abrupt}}
    quick: true

  - id: '4.1.5-consecutive-incipient'
    title: noise variance 4e-4, consecutive incipient
    section: '4.1.5'
    figures: Figs. 4.36-4.37
    scenario: s4_1_5_noise_consecutive_incipient
    law: corrective
    claim: “the system performance degrades significantly in noisy environments”
    criterion: {bounded_over_seeds: {noise_free: s4_1_2_2_consecutive_incipient}}

  - id: '4.1.5-abrupt-then-incipient'
    title: noise variance 4e-4, abrupt then incipient
    section: '4.1.5'
    figures: Figs. 4.38-4.39
    scenario: s4_1_5_noise_abrupt_then_incipient
    law: corrective
    claim: “the system performance degrades significantly in noisy environments”
    criterion: {bounded_over_seeds: {noise_free: s4_1_2_3_abrupt_then_incipient}}

  - id: '4.1.5-incipient-then-abrupt'
    title: noise variance 4e-4, incipient then abrupt
    section: '4.1.5'
    figures: none
    scenario: s4_1_5_noise_incipient_then_abrupt
    law: corrective
    claim: >-
      not shown in the text (README.md lists it); as the others: “the system performance degrades
      significantly in noisy environments”
    criterion: {bounded_over_seeds: {noise_free: s4_1_2_3_incipient_then_abrupt}}

  - id: '4.1.5-variance-corrective'
    title: noise variance sweep, corrective law
    section: '4.1.5'
    figures: none
    scenario: s4_1_5_noise_consecutive_abrupt
    law: corrective
    claim: >-
      “For the noise with variance higher than 6.4x10^-3, not only is the system performance
      significantly degraded, but also the possibility of instability is increasing.”
    criterion: {instability_onset: {text_variance: 0.0064, factor: 4.0}}
    plot_from: '4.1.5-consecutive-abrupt'
    show: [response]
    note_from: variance

  - id: '4.1.5-variance-first'
    title: noise variance sweep, first law
    section: '4.1.5'
    figures: none
    scenario: s4_1_5_noise_consecutive_abrupt
    law: first
    claim: >-
      “For the noise with variance higher than 6.4x10^-3, not only is the system performance
      significantly degraded, but also the possibility of instability is increasing.”
    criterion: {instability_onset: {text_variance: 0.0064, factor: 4.0}}
    plot_from: '4.1.5-consecutive-abrupt'
    show: [response]
    note_from: variance

  - id: '4.2.1-nominal'
    title: case 2, nominal control
    section: '4.2.1'
    figures: (as Fig. 4.15)
    scenario: s4_2_1_window20_abrupt
    law: nominal
    claim: “the system behavior will go unbounded under the nominal controller”
    criterion: {diverges: {low: 220, high: 240}}

  - id: '4.2.1-window10'
    title: 'case 2, 10-sample window: search start'
    section: '4.2.1'
    figures: Figs. 4.40-4.42
    scenario: s4_2_1_window10_abrupt
    claim: >-
      “after the time step 32 (i.e., the first abrupt fault happened at time step 20, almost being
      detected immediately, and 10 sets of measurements were collected ...)”
    criterion: {search_after_window: {text_step: 32}}
    quick: true

  - id: '4.2.1-window10-control'
    title: case 2, 10-sample runs lose control
    section: '4.2.4'
    figures: none
    scenario: s4_2_1_window10_abrupt
    claim: >-
      “Among all simulation tests, there does exist some situations where the system behavior is
      out of control when the design parameter, the length of the time-shifting data window, 10 is
      used.”
    criterion: {loses_control_on_some_seeds: {}}
    plot_from: '4.2.1-window10'
    show: [response]
    note: >-
      The text does not say which of its tests lost control (window 10 with its failures, seeds or
      settings), so we cannot tell what made its runs differ; here the search starts from the
      compensated law (docs/scenarios.md) and every seed stays bounded, with our first LM fits and
      with trainbr's. docs/scenarios.md lists it.

  - id: '4.2.1-window20'
    title: case 2, 20 samples much better than 10
    section: '4.2.1'
    figures: Figs. 4.43-4.46
    scenario: s4_2_1_window20_abrupt
    claim: >-
      “A much better performance can be obtained if we increase the length of the time-shifting
      data window, j, from 10 to 20”
    criterion: {much_better_window: {other: s4_2_1_window10_abrupt, min_gain: 0.2}}
    note: >-
      Our LM estimator departs from trainbr's first fits (initial_beta: scale_free,
      challenge_collapsed: true; docs/scenarios.md, "Cases 2-4"): they repair the fits of the first
      few samples that collapse to the window's average, which cost the 10-sample window most. With
      trainbr's own first fits (the text ran MATLAB's) the 20-sample window is the much better one,
      as the text says; with ours both windows track about as well. docs/scenarios.md lists it.

  - id: '4.2.1-window20-incipient'
    title: case 2, consecutive incipient faults
    section: '4.2.1'
    figures: Figs. 4.47-4.50
    scenario: s4_2_1_window20_incipient
    claim: >-
      section 4.2.4: case 2 “can be solved by deploying an estimator to identify the failure
      dynamics on-line”
    criterion: {beats_nominal: {factor: 0.2}}

  - id: '4.2.2-nominal'
    title: case 2 example 2, nominal control
    section: '4.2.2'
    figures: Fig. 4.51
    scenario: s4_2_2_abrupt
    law: nominal
    claim: >-
      “Appreciable performance error appears after the first fault happened and the error gets even
      larger after the second fault occurred.”
    criterion: {error_grows: {}}

  - id: '4.2.2-abrupt'
    title: case 2 example 2, abrupt faults
    section: '4.2.2'
    figures: Figs. 4.52-4.55
    scenario: s4_2_2_abrupt
    claim: >-
      “when the proposed intelligent control regulator is applied, the system performance is
      apparently improved”
    criterion: {beats_nominal: {factor: 0.2}}

  - id: '4.2.2-incipient'
    title: case 2 example 2, incipient faults
    section: '4.2.2'
    figures: Figs. 4.56-4.59
    scenario: s4_2_2_incipient
    claim: >-
      “when the proposed intelligent control regulator is applied, the system performance is
      apparently improved”
    criterion: {beats_nominal: {factor: 0.2}}

  - id: '4.2.3-example1'
    title: case 2 with noise 2.25e-4, example 1
    section: '4.2.3'
    figures: Figs. 4.60-4.64
    scenario: s4_2_3_noise_example1_abrupt
    claim: “Apparently, the system performance degrades as the noise variance increases.”
    criterion: {bounded_over_seeds: {noise_free: s4_2_1_window20_abrupt}}

  - id: '4.2.3-example2'
    title: case 2 with noise 2.25e-4, example 2
    section: '4.2.3'
    figures: Figs. 4.65-4.69
    scenario: s4_2_3_noise_example2_incipient
    claim: 'as example 1: “the system performance degrades as the noise variance increases”'
    criterion: {bounded_over_seeds: {noise_free: s4_2_2_incipient}}

  - id: '4.2.4-variance'
    title: 'case 2: noise variance sweep'
    section: '4.2.4'
    figures: none
    scenario: s4_2_3_noise_example1_abrupt
    claim: >-
      “the possibility of system instability increases significantly when the noise variance is
      larger than 1.0x10^-3”
    criterion: {instability_onset: {text_variance: 0.001, factor: 4.0}}
    plot_from: '4.2.3-example1'
    show: [response]
    note_from: variance

  - id: '4.2.4-regularization'
    title: 'case 2: LM with and without regularization'
    section: '4.2.4'
    figures: none
    scenario: s4_2_1_window20_abrupt
    claim: >-
      “using the training algorithm with regularization will generally result in a better system
      behavior than using the algorithm without regularization since this technique can relax the
      network over-fitting problem”
    criterion: {regularization_helps: {noisy: s4_2_3_noise_example1_abrupt}}
    plot_from: '4.2.1-window20'
    show: [response]
    note: >-
      With noise (4.2.3) plain LM over-fits the window and every run is lost; on exact data (4.2.1)
      there is nothing to over-fit and the prior only pulls the 3-2-1 network's weights toward
      zero, so plain LM tracks a little better there. docs/scenarios.md lists it.

  - id: '4.3.1-nominal'
    title: case 3 example 1, nominal control
    section: '4.3.1'
    figures: Fig. 4.70
    scenario: s4_3_1_abrupt_incipient
    law: nominal
    claim: “the system behavior under nominal control law ... is eventually out of control”
    criterion: {diverges: {low: 20, high: 800}}
    quick: true

  - id: '4.3.1-search'
    title: case 3 example 1, accommodated
    section: '4.3.1'
    figures: Figs. 4.71-4.73
    scenario: s4_3_1_abrupt_incipient
    claim: >-
      “the system failures have been properly accommodated such that the system output has been
      driven back to the desired trajectory”
    criterion: {tracks_where_nominal_diverges: {fraction: 0.2, held_deviation: true}}
    note_from: case_3
    note: >-
      In 4.3.1 the error grows late in the run, as the failure f1 = 0.05 k/20 cos(y) grows with k
      to 2 cos(y) at step 800 (seed 10: the estimator restarts at 754 and 785, RMS error 0.45; see
      the response figure).

  - id: '4.3.2-search'
    title: case 3 example 2, accommodated
    section: '4.3.2'
    figures: Figs. 4.74-4.76
    scenario: s4_3_2_abrupt
    claim: “the simulation tests in both examples show positive results”
    criterion: {tracks_where_nominal_diverges: {fraction: 0.2, held_deviation: true}}
    note_from: case_3
    note: >-
      In 4.3.2 most of it is the transient after the second failure at 171; the error is small
      again by the end of the run (response figure).

  - id: '4.4.1-nominal'
    title: case 4 example 1, nominal control
    section: '4.4.1'
    figures: Fig. 4.77
    scenario: s4_4_1_abrupt
    law: nominal
    claim: >-
      “the nominal control law cannot place the behavior of the time-varying system under control”
    criterion: {diverges: {low: 25, high: 500}}

  - id: '4.4.1-search'
    title: case 4 example 1, accommodated
    section: '4.4.1'
    figures: Figs. 4.78-4.79
    scenario: s4_4_1_abrupt
    claim: “the system failures have been properly accommodated”
    criterion: {tracks_where_nominal_diverges: {fraction: 0.2}}

  - id: '4.4.2-search'
    title: case 4 example 2, recovery time
    section: '4.4.2'
    figures: Figs. 4.80-4.81
    scenario: s4_4_2_abrupt
    claim: >-
      “within 25 time steps, the failure condition has been properly controlled ... It takes almost
      the same time” after the second failure
    criterion: {recovers_within: {steps: 25, tolerance: 0.1}}
    note: >-
      After the first failure the output is back within 25 steps, as in the text. After the second
      (171) the 20-sample window holds samples of the dynamics before it until step 191; the fit
      compromises between the two, its one-step error is 0.02-0.04 over 186-194 and the error rises
      again to 0.25 before it decays at the sliding surface's rate (a = 10, 9 % per step). So the
      recovery after a later failure is allowed the window's 20 steps more. The tests claim
      tracking back before the second failure (the weaker criterion in the row) and the ratio of
      4.4.2-ratio, not the text's 25 steps after the second failure.

  - id: '4.4.2-ratio'
    title: case 4 example 2, against nominal control
    section: '4.4.2'
    figures: Fig. 4.80
    scenario: s4_4_2_abrupt
    claim: >-
      “the failure condition has been properly controlled”; nominal control stays bounded here, so
      the issue asks for 5x lower RMS error
    criterion: {beats_nominal: {factor: 0.2}}

  - id: '4.4.3-nominal'
    title: MIMO, nominal control
    section: '4.4.3'
    figures: (Figs. 4.82-4.83)
    scenario: s4_4_3_mimo
    law: nominal
    claim: >-
      “the nominal controller alone fails to maintain the system stability under multiple failures”
    criterion: {diverges: {low: 15, high: 500}}

  - id: '4.4.3-search'
    title: MIMO, both outputs
    section: '4.4.3'
    figures: Figs. 4.82-4.89
    scenario: s4_4_3_mimo
    claim: 'Figs. 4.82-4.83: both outputs follow their desired outputs'
    criterion: {mimo_tracks: {tolerance: 0.05}}
    quick: true

  - id: '4.4.3-error-110'
    title: MIMO, larger error around step 110
    section: '4.4.3'
    figures: Figs. 4.82-4.87
    scenario: s4_4_3_mimo
    claim: >-
      “A relatively large tracking error appears in both system outputs around time step, 110.” “a
      relatively large estimation error has occurred at that time”
    criterion: {mimo_error_around: {step: 110, half: 10, ratio: 3.0, settled_from: 60}}
    plot_from: '4.4.3-search'
    show: [response, estimator, sliding_surface]
    note: >-
      Nothing in (4.14) changes near step 110: f20 acts from 15, f10 from 25 and grows linearly,
      f11 starts at 123. Our estimator has converged on the first two by then; our large error
      follows the third failure at 123. The text's error at 110, before its third failure, is not
      explained by the text, so we cannot tell what caused it. docs/scenarios.md lists it.

  - id: '4.4.4-false-alarm'
    title: case 4, false alarm at 26
    section: '4.4.4'
    figures: Fig. 4.90
    scenario: s4_4_4_false_alarm
    claim: >-
      “the on-line estimator tries to approximate the differences between the outputs of the NN
      nominal model and the actual measurements”
    criterion: {false_alarm: {max_rms: 0.001, searched: true}}
