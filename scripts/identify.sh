#!/usr/bin/env bash
# Off-line identification of the DC motor's nominal model (chapter V, (5.3)-(5.5)): the
# excitation (5.4) for 20,000 steps at 100 Hz (200 s real time) through the motor bridge, the
# bag, the batch least-squares fit of f_linear, g_linear, and the detection threshold suggested
# from the nominal residuals (window 5, absolute value), written to <out>/nominal_motor.yaml
# (sets up on first use). Arguments go to python -m fda_experiments.identify, e.g.
#   scripts/identify.sh --steps 300 --rate 50 --out /tmp/ident   # a short run
#   scripts/identify.sh --no-driver            # real hardware: your driver, not the simulation
#   scripts/identify.sh --from-bag runs/identify-X/bag           # refit a recorded bag
# Any other bridged plant (fda_experiments.identify_bridge; README "Your own plant"):
#   scripts/identify.sh --excite --bridge config/bridges/pendulum.yaml --driver pendulum \
#       --model arx                          # excite, record, fit the nominal model
#   scripts/identify.sh --from-bag RUN... --model arx                  # fit recorded runs
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
. "$here/lib.sh"
fda_activate
cd "$FDA_ROOT"
module=fda_experiments.identify
for arg in "$@"; do
  case "$arg" in --excite|--bridge|--bridge=*|--model|--model=*) module=fda_experiments.identify_bridge ;; esac
done
exec python -m "$module" "$@"
