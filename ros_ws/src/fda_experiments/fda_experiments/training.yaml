# Off-line stage of sections 4.3.1 (SISO cases 3 and 4) and 4.4.3 (MIMO): the NN nominal models
# and the NN nominal controllers; of section 6.2.2 (case 4): the NN post-failure models and
# controllers. Read by `python -m fda_experiments.train_models`
# (scripts/train_models.sh), which writes <name>.json next to this file; re-running it with the
# same seed reproduces those files byte for byte (see --check).
#
# Our choices where the text is silent or where we depart from it:
# - Training data, `sampling: box`: "2,000 uniformly distributed random inputs from -1.5 to 1.5"
#   is read as each network input vector, e.g. [y(k), y(k-1), u(k)], drawn uniformly in the box
#   [-1.5, 1.5]^n, the target given by the nominal equation (a static map on a box that holds
#   the closed-loop operating region). Simulating the plant with random u instead
#   (`sampling: trajectory`, supported) spreads y(k) over about +-100 for case 3 and leaves the
#   model coarse near 0.
# - Normalization: min-max to [-1, 1] (MATLAB mapminmax); inputs over the box, outputs over the
#   training targets. Stored in each file.
# - Training: torch, float64, full batch. The text's Levenberg-Marquardt with Bayesian
#   regularization (trainbr) becomes Levenberg-Marquardt on sum(e^2) + weight_decay*|w|^2 with a
#   fixed, small weight_decay standing in for the Bayesian term (normalized units). L-BFGS
#   (`method: lbfgs`, supported) stalls at a test RMSE of about 1e-2 on case 3 where LM reaches
#   a few 1e-6 in a few seconds.
# - Controllers (section 4.3.1): controller inputs [y(k), y(k-1), y*(k+1)] are drawn uniformly
#   in the box (whatever `sampling` says), y*(k+1) being the desired next output (Desire(k) of (3.10)); the u that makes
#   the NN nominal MODEL (not the true plant) output y*(k+1) is found by Newton's method on
#   |y*(k+1) - NN(y, u)|^2 within the model's u domain times `margin`; samples where no u there
#   reaches the target are dropped (the count is recorded); then the controller
#   [y(k), y(k-1), y*(k+1)] -> u(k) is fitted.
# - Closed-loop check (step 3 of the off-line stage, sets the detector threshold lambda): the
#   true nominal equation driven by the NN controller, target = Desire(k) =
#   (y_d(k+1) - y_d(k) + y(k) + a dt y_d(k+1)) / (1 + a dt), the reference model of section
#   4.1.1, y_d(k+1) = 0.6 y_d(k) + 0.2 y_d(k-1) + r(k), r(k) = 0.2 sin(k pi/100), from rest.
#   For the MIMO plant y2 follows a second reference with r(k) = 0.2 cos(k pi/100): our choice,
#   the text does not give it. Reported: RMS and max |e|, and the largest mean of e^2 over a
#   sliding window of `window` samples.
# - Errors are also reported on `regions`: every input within [-bound, bound]. The reference
#   above swings to about +-0.98, so 1.0 covers the closed-loop operating region; 0.5 its
#   central part.
# - Post-failure bank of section 6.2.2 (failures (6.8) of case 4), `kind: post_failure_model`:
#   the residual f_i of failure i on top of the NN nominal model named by `model`. As for the
#   nominal models, "3,000 uniformly distributed random input signals from -1.5 to 1.5" is read
#   as the box: the nominal model's inputs [y(k), y(k-1), u(k)] are drawn uniformly in
#   [-1.5, 1.5]^3 (the network's own inputs in its `box`, the others in the nominal model's
#   domain), the target is (nominal + f_i)(y, y1, u) - NN_nominal(y, y1, u) ("the differences
#   between the system outputs and the outputs from the NN nominal model"), so the nominal
#   model's error enters the target, and the network fits it on its own inputs (2-20-1 and
#   1-20-1 see only part of them). The file records its errors both against f_i alone (test_*)
#   and against the target (test_target_*).
# - Post-failure controllers, `kind: post_failure_controller`: as the nominal controllers (the
#   technique of section 4.3, 2,000 patterns), the search going through NN_nominal + NN_f_i
#   (`model` + `failure_model`); targets no u in [-1.5, 1.5] reaches are dropped (counted).
#   Closed-loop check on the true plant with failure i, the nominal equations plus f_i, with the
#   reference of the nominal controllers.
format: fda-nn-training
version: 1
seed: 0

defaults:
  sampling: box
  box: [-1.5, 1.5]             # every input; or one [low, high] per input
  samples: 2000                # training patterns (the text's 2,000)
  test_samples: 10000          # held-out, uniform over the box (and over each region)
  regions: [0.5, 1.0]
  optimizer:
    method: levenberg_marquardt   # or lbfgs
    iterations: 1000
    weight_decay: 1.0e-12      # on sum of squared errors in normalized output units
    mu: 1.0e-3                 # initial LM damping; x10 on a rejected step, /10 on a success
    mu_max: 1.0e+10            # stop when the damping exceeds this
  search:                      # controllers only
    margin: 1.0                # u searched in the model's u domain times margin
    iterations: 50             # Newton iterations (with step halving)
    tolerance: 1.0e-10         # |y*(k+1) - NN(y, u)| accepted, output units
  closed_loop:                 # controllers only
    steps: 1000
    a: 10.0                    # sliding-surface slope (1/s)
    dt: 0.01                   # sampling period (s)
    window: 5                  # omega of the detector (3.57)
    references:                # one per controlled output: y_d(k+1) = sum a_i y_d(k-i) + r(k)
      - {r: '0.2*sin(k*pi/100)', a: [0.6, 0.2]}

artifacts:
  case3_nominal_model:
    kind: nominal_model
    description: Case 3 nominal plant (4.12), 3-30-1 MLP (section 4.3.1)
    layers: [3, 30, 1]
    inputs: ['y(k)', 'y(k-1)', 'u(k)']
    outputs: ['y(k+1)']
    equations: ['0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 20*u(k)']
    optimizer: {iterations: 2500}

  case3_nominal_controller:
    kind: nominal_controller
    description: Case 3 NN nominal controller, 3-30-1 MLP searched through case3_nominal_model
    model: case3_nominal_model
    layers: [3, 30, 1]
    inputs: ['y(k)', 'y(k-1)', 'y*(k+1)']
    outputs: ['u(k)']

  case4_nominal_model:
    kind: nominal_model
    description: Case 4 nominal plant (4.13), 3-30-1 MLP (section 4.3.1)
    layers: [3, 30, 1]
    inputs: ['y(k)', 'y(k-1)', 'u(k)']
    outputs: ['y(k+1)']
    equations: ['0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 5*u(k)']
    optimizer: {iterations: 2500}

  case4_nominal_controller:
    kind: nominal_controller
    description: Case 4 NN nominal controller, 3-30-1 MLP searched through case4_nominal_model
    model: case4_nominal_model
    layers: [3, 30, 1]
    inputs: ['y(k)', 'y(k-1)', 'y*(k+1)']
    outputs: ['u(k)']

  mimo_nominal_model:
    kind: nominal_model
    description: MIMO nominal plant (4.14), 4-75-2 MLP (section 4.4.3)
    layers: [4, 75, 2]
    inputs: ['y1(k)', 'y2(k)', 'u1(k)', 'u2(k)']
    outputs: ['y1(k+1)', 'y2(k+1)']
    equations:
      - 'y1(k)/(1 + y2(k)**2) + u1(k)**2 + u2(k)**2 - 16*u1(k) - 20*u2(k)'
      - 'y1(k)*y2(k)/(1 + y2(k)**2) + u1(k)*u2(k) + 20*u1(k) - 5*u2(k)'
    optimizer: {iterations: 3000}

  mimo_nominal_controller:
    kind: nominal_controller
    description: MIMO NN nominal controller, 4-40-2 MLP searched through mimo_nominal_model
    model: mimo_nominal_model
    layers: [4, 40, 2]
    inputs: ['y1(k)', 'y2(k)', 'y1*(k+1)', 'y2*(k+1)']
    outputs: ['u1(k)', 'u2(k)']
    closed_loop:
      references:
        - {r: '0.2*sin(k*pi/100)', a: [0.6, 0.2]}
        - {r: '0.2*cos(k*pi/100)', a: [0.6, 0.2]}   # our choice for y2

  # Section 6.2.2: post-failure bank of case 4, failures (6.8) of the nominal plant (4.13).
  case4_post_failure_1_model:
    kind: post_failure_model
    description: Case 4 post failure 1 (6.8), 3-30-1 MLP, residual on case4_nominal_model
    model: case4_nominal_model
    layers: [3, 30, 1]
    inputs: ['y(k)', 'y(k-1)', 'u(k)']
    outputs: ['fy(k+1)']
    equations: ['-(0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 5*u(k)) + 0.06*y(k)**2 + 4*u(k)']
    samples: 3000
    optimizer: {iterations: 2500}

  case4_post_failure_2_model:
    kind: post_failure_model
    description: Case 4 post failure 2 (6.8), 2-20-1 MLP, residual on case4_nominal_model
    model: case4_nominal_model
    layers: [2, 20, 1]
    inputs: ['y(k)', 'u(k)']
    outputs: ['fy(k+1)']
    equations: ['0.05*y(k)*cos(u(k))']
    samples: 3000

  case4_post_failure_3_model:
    kind: post_failure_model
    description: Case 4 post failure 3 (6.8), 1-20-1 MLP, residual on case4_nominal_model
    model: case4_nominal_model
    layers: [1, 20, 1]
    inputs: ['u(k)']
    outputs: ['fy(k+1)']
    equations: ['-0.8*u(k)**2 + 3.5*u(k)']
    samples: 3000
    optimizer: {iterations: 3000}   # 1,000 stop at a test RMSE of ~1e-5, 3,000 reach ~2e-6

  case4_post_failure_1_controller:
    kind: post_failure_controller
    description: Case 4 post-failure 1 NN controller, 3-20-1 MLP searched through
      case4_nominal_model + case4_post_failure_1_model
    model: case4_nominal_model
    failure_model: case4_post_failure_1_model
    layers: [3, 20, 1]
    inputs: ['y(k)', 'y(k-1)', 'y*(k+1)']
    outputs: ['u(k)']

  case4_post_failure_2_controller:
    kind: post_failure_controller
    description: Case 4 post-failure 2 NN controller, 3-20-1 MLP searched through
      case4_nominal_model + case4_post_failure_2_model
    model: case4_nominal_model
    failure_model: case4_post_failure_2_model
    layers: [3, 20, 1]
    inputs: ['y(k)', 'y(k-1)', 'y*(k+1)']
    outputs: ['u(k)']

  case4_post_failure_3_controller:
    kind: post_failure_controller
    description: Case 4 post-failure 3 NN controller, 3-10-1 MLP searched through
      case4_nominal_model + case4_post_failure_3_model
    model: case4_nominal_model
    failure_model: case4_post_failure_3_model
    layers: [3, 10, 1]
    inputs: ['y(k)', 'y(k-1)', 'y*(k+1)']
    outputs: ['u(k)']
