#!/usr/bin/env bash
# Replay a recorded run into a live graph (sets up on first use):
#   scripts/replay.sh runs/<run> --lockstep --live --compare   # detector + diagnosis on the bag
#   scripts/replay.sh runs/<run>/bag --rate 2 --topics plant/output --remap plant/output:=rig/y
# See python -m fda_bringup.replay --help.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh" >&2
. "$here/lib.sh"
fda_activate
exec python -m fda_bringup.replay "$@"
