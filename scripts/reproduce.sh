#!/usr/bin/env bash
# Reproduction report of chapters IV and VI (sets up on first use): runs every experiment,
# checks the text's claims, regenerates the figures and writes docs/reproduction.md. E.g.
#   scripts/reproduce.sh            # every experiment: docs/reproduction.md + docs/reproduction/
#   scripts/reproduce.sh --quick    # one experiment per section (CI): runs/reproduction-quick.md
# Options: --out DIR, --jobs N, --graph, --seeds N, --only PATTERN, --list, --cluster ADDRESS
# (local, or tcp://HOST:PORT of a running Dask cluster: README "Campaigns on a cluster"); --help.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
. "$here/lib.sh"
fda_activate
cd "$FDA_ROOT"
exec python -m fda_experiments.reproduce "$@"
