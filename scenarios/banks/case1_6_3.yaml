# Post-failure model bank of section 6.2.1 (case 1, the NARMA plant (4.1)): the four anticipated
# failures (6.3), each with the post-failure control action (6.4), i.e. the nominal law (4.3)
# aimed at y_d(k+1) - pf(k+1).
description: Section 6.2.1, anticipated failures (6.3) and their control actions (6.4).
bank:
  - name: post_failure_1
    signature: '1 - exp(-0.7*abs(y(k) - y(k-1)))'
    action: compensate
  - name: post_failure_2
    signature: '0.46*y(k)*y(k-1)'
    action: compensate
  - name: post_failure_3
    signature: '0.5*sin(y(k)*y(k-1))'
    action: compensate
  - name: post_failure_4
    signature: '0.6*cos(y(k)*y(k-1))'
    action: compensate
