#!/usr/bin/env bash
# The laws side by side with the classical baselines (time-delay control, ADRC):
#   scripts/compare.sh [--quick] [--laws nominal,tde,...] [--jobs N] [--out FILE] [--spec YAML]
#                      [--cluster local|tcp://HOST:PORT]   # the runs on a Dask cluster (README)
# Every row of fda_experiments/comparison.yaml x law x seed through the offline core, on all
# cores; writes docs/comparison.md and its figures (--quick: the CI subset, runs/comparison-quick.md).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh" >&2
. "$here/lib.sh"
fda_activate
exec python -m fda_experiments.compare "$@"
