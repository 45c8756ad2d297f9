#!/usr/bin/env bash
# Reproduction report of chapters IV and VI (sets up on first use): runs every experiment,
# checks the text's claims, regenerates the figures and writes docs/reproduction.md. E.g.
#   scripts/reproduce.sh            # every experiment: docs/reproduction.md + docs/reproduction/
#   scripts/reproduce.sh --quick    # one experiment per section (CI): runs/reproduction-quick.md
# A full report is followed by the whole path on a plant the project has never seen (issue 19,
# fda_experiments.own_plant, about 5 min of real-time runs): docs/own_plant.md + docs/own_plant/.
# Options: --out DIR, --jobs N, --graph, --seeds N, --only PATTERN, --list, --cluster ADDRESS
# (local, or tcp://HOST:PORT of a running Dask cluster: README "Campaigns on a cluster"); --help.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh"
. "$here/lib.sh"
fda_activate
cd "$FDA_ROOT"
python -m fda_experiments.reproduce "$@"
for arg in "$@"; do
  case "$arg" in --quick|--list|--only|--only=*|--out|--out=*|--help|-h) exit 0 ;; esac
done
exec python -m fda_experiments.own_plant
