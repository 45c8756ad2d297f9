#!/usr/bin/env bash
# Main job: set up on first use, then run a scenario through the node graph.
#   scripts/run.sh [--scenario NAME|PATH] [--out DIR] [--mode lockstep|realtime]
#                  [--in-process|--processes] [--law L] [--seed N] [--steps N]
# Writes runs/<scenario>-<timestamp>/ (bag/, summary.json, plots/) and prints a summary table.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh" >&2
. "$here/lib.sh"
fda_activate
exec python -m fda_bringup.run "$@"
