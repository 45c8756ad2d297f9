#!/usr/bin/env bash
# Lock-step runs of every scenario, bit for bit against another commit (sets up on first use):
#   scripts/same_runs.sh REF            # y, u, status and source of every step, this tree vs REF
#   scripts/same_runs.sh REF -k s6_     # only scenarios whose name contains s6_
# See scripts/same_runs.py.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh" >&2
. "$here/lib.sh"
fda_activate
exec python "$here/same_runs.py" "$@"
