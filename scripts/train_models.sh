#!/usr/bin/env bash
# Train the off-line NN nominal models and controllers (sections 4.3.1, 4.4.3) described in
# ros_ws/src/fda_experiments/fda_experiments/training.yaml (sets up on first use). Without --out
# the files go to that models folder in the source tree, so a re-run reproduces the committed
# artifacts. Arguments go to python -m fda_experiments.train_models, e.g.
#   scripts/train_models.sh --only case3_nominal_model case3_nominal_controller
#   scripts/train_models.sh --check      # retrain into a temporary folder and compare
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
. "$here/lib.sh"
fda_activate
cd "$FDA_ROOT"
exec python -m fda_experiments.train_models "$@"
