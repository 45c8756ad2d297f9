# Chapter V (sections 5.1 to 5.4: the DC motor under an unknown load): what the text claims, and
# the criterion each row of the reproduction report (scripts/reproduce.sh) is judged by. Read by
# fda_experiments.reproduction_claims; a criterion names a check of fda_experiments.reproduce (its
# docstring states what it measures and why its band is what it is) and gives its parameters.
#
# A row: id (unique; its figures go to <out>/<id>/), title, section, figures (the text's), scenario
# (scenarios/<name>.yaml), law (optional: regulator.law override), claim (the text's words in curly
# quotes, our reading outside them), criterion ({check: {parameters}}), and optionally quick (part
# of --quick) with quick_steps (its run length there), plot_from (the row whose figures show this
# row's run) with show (the figure stems to link), note_from (a shared note of notes:) and note
# (printed under the table when the row does not pass).
format: fda-reproduction-claims
version: 1
rows:

  - id: '5.1-nominal'
    title: 'DC motor, sinusoid (5.8), 15-17 %: nominal control'
    section: '5.1'
    figures: Fig. 5.4
    scenario: s5_1_sinusoid
    law: nominal
    claim: “Performance degradation is observed once the unknown workload occurs”
    criterion: {motor_nominal: {stops: null}}

  - id: '5.1-first'
    title: 'DC motor, sinusoid (5.8), 15-17 %: first law'
    section: '5.1'
    figures: Figs. 5.5-5.6
    scenario: s5_1_sinusoid
    law: first
    claim: “better control performances” (at least 3x lower RMS error under the load, no stop)
    criterion: {motor_accommodated: {factor: 0.3333333333333333}}   # 1/3: 3x lower

  - id: '5.1-corrective'
    title: 'DC motor, sinusoid (5.8), 15-17 %: corrective law'
    section: '5.1'
    figures: Figs. 5.5-5.6
    scenario: s5_1_sinusoid
    law: corrective
    claim: >-
      “successful fault tolerant mission” (at least 3x lower RMS error under the load, no stop)
    criterion: {motor_accommodated: {factor: 0.3333333333333333}}   # 1/3: 3x lower

  - id: '5.2-nominal'
    title: 'DC motor, 1200 rpm, 18-22 %: nominal control'
    section: '5.2'
    figures: Fig. 5.7
    scenario: s5_2_constant_1200rpm
    law: nominal
    claim: “the nominal control law results in drop of rotational speed up to 300 rpm”
    criterion: {motor_nominal: {stops: false}}

  - id: '5.2-first'
    title: 'DC motor, 1200 rpm, 18-22 %: first law'
    section: '5.2'
    figures: Figs. 5.8-5.9
    scenario: s5_2_constant_1200rpm
    law: first
    claim: “better control performances” (at least 3x lower RMS error under the load, no stop)
    criterion: {motor_accommodated: {factor: 0.3333333333333333}}   # 1/3: 3x lower

  - id: '5.2-corrective'
    title: 'DC motor, 1200 rpm, 18-22 %: corrective law'
    section: '5.2'
    figures: Figs. 5.8-5.9
    scenario: s5_2_constant_1200rpm
    law: corrective
    claim: >-
      “successful fault tolerant mission” (at least 3x lower RMS error under the load, no stop)
    criterion: {motor_accommodated: {factor: 0.3333333333333333}}   # 1/3: 3x lower
    quick: true
    quick_steps: 1500

  - id: '5.3-nominal'
    title: 'DC motor, 500 rpm, 18-30 %: nominal control'
    section: '5.3'
    figures: Fig. 5.10
    scenario: s5_3_constant_500rpm
    law: nominal
    claim: “the motor rotational speed almost reaches zero from time step 2500 to 3850”
    criterion: {motor_nominal: {stops: true, periods: [[2500, 3850]]}}
    quick: true
    quick_steps: 3500

  - id: '5.3-first'
    title: 'DC motor, 500 rpm, 18-30 %: first law'
    section: '5.3'
    figures: Figs. 5.11-5.12
    scenario: s5_3_constant_500rpm
    law: first
    claim: “better control performances” (at least 3x lower RMS error under the load, no stop)
    criterion: {motor_accommodated: {factor: 0.3333333333333333}}   # 1/3: 3x lower

  - id: '5.3-corrective'
    title: 'DC motor, 500 rpm, 18-30 %: corrective law'
    section: '5.3'
    figures: Figs. 5.11-5.12
    scenario: s5_3_constant_500rpm
    law: corrective
    claim: >-
      “successful fault tolerant mission” (at least 3x lower RMS error under the load, no stop)
    criterion: {motor_accommodated: {factor: 0.3333333333333333}}   # 1/3: 3x lower

  - id: '5.4-nominal'
    title: 'DC motor, sinusoid (5.9), 15-28 %: nominal control'
    section: '5.4'
    figures: Fig. 5.13
    scenario: s5_4_sinusoid_low_speed
    law: nominal
    claim: >-
      “the rotation actually stops during the time periods, from time step 1300 to 1700 and 3200 to
      4000”
    criterion: {motor_nominal: {stops: true, periods: [[1300, 1700], [3200, 4000]]}}

  - id: '5.4-first'
    title: 'DC motor, sinusoid (5.9), 15-28 %: first law'
    section: '5.4'
    figures: Figs. 5.14-5.15
    scenario: s5_4_sinusoid_low_speed
    law: first
    claim: “better control performances” (at least 3x lower RMS error under the load, no stop)
    criterion: {motor_accommodated: {factor: 0.3333333333333333}}   # 1/3: 3x lower

  - id: '5.4-corrective'
    title: 'DC motor, sinusoid (5.9), 15-28 %: corrective law'
    section: '5.4'
    figures: Figs. 5.14-5.15
    scenario: s5_4_sinusoid_low_speed
    law: corrective
    claim: >-
      “successful fault tolerant mission” (at least 3x lower RMS error under the load, no stop)
    criterion: {motor_accommodated: {factor: 0.3333333333333333}}   # 1/3: 3x lower
