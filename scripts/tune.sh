#!/usr/bin/env bash
# Offline tuning of fault detection and diagnosis on recorded runs (no ROS graph needed):
#   scripts/tune.sh BAG... --grid 'detector.threshold=1e-6:1e-3:log:13' \
#                   --grid 'diagnosis.window=5,10,20' [--out DIR] [--jobs N] [--top N] [--quiet]
#                   [--cluster local|tcp://HOST:PORT]   # the grid on a Dask cluster (README)
# BAG: a run folder of scripts/run.sh, its bag/ or the .mcap. Writes runs/tune-<timestamp>/
# (scores.csv, tradeoff.png, params.yaml for scripts/run.sh --params) and prints the best rows.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh" >&2
. "$here/lib.sh"
fda_activate
exec python -m fda_experiments.tune "$@"
