#!/usr/bin/env bash
# Run the whole test suite (sets up on first use). Extra arguments go to pytest, e.g.
#   scripts/test.sh tests/fda_plant -k expr
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
. "$here/lib.sh"
fda_activate
cd "$FDA_ROOT"
echo "[test] ROS_DOMAIN_ID=$ROS_DOMAIN_ID FASTRTPS_DEFAULT_PROFILES_FILE=$FASTRTPS_DEFAULT_PROFILES_FILE"
exec python -m pytest -p no:cacheprovider "${@:-tests}"
