# Post-failure model bank of section 6.2.2 (the case-4 plant (4.13)): the three anticipated
# failures (6.8), each realized off-line by an NN model of its failure dynamics (3-30-1, 2-20-1,
# 1-20-1) and an NN post-failure controller (3-20-1, 3-20-1, 3-10-1), both made by
# scripts/train_models.sh (steps 1-4 of section 6.2.2).
description: Section 6.2.2, NN-realized anticipated failures (6.8) and their NN control actions.
bank:
  - name: post_failure_1      # -(0.3 y + 0.6 y1 + u^2 - 5 u) + 0.06 y^2 + 4 u
    signature_model: case4_post_failure_1_model
    action: controller
    action_controller: case4_post_failure_1_controller
  - name: post_failure_2      # 0.05 y cos(u)
    signature_model: case4_post_failure_2_model
    action: controller
    action_controller: case4_post_failure_2_controller
  - name: post_failure_3      # -0.8 u^2 + 3.5 u
    signature_model: case4_post_failure_3_model
    action: controller
    action_controller: case4_post_failure_3_controller
