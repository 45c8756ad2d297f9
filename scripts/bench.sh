#!/usr/bin/env bash
# Benchmarks (print figures, never assert):
#   scripts/bench.sh graph     [--steps N] [--repeats R]   lock-step graph vs bare round trip
#   scripts/bench.sh realtime  [--steps N] [--rates 100 1000]  deadline misses vs bare timer
#   scripts/bench.sh regulator [--scenario S]              per-law compute per step, numpy vs torch
#        estimator; case 4 (4.4.1): search-step compute, LM vs scipy on the run's window fits, RSS
#        growth [--skip-case1] [--case4-steps N] [--case4-runs R] [--case4-windows W]
#        [--case4-repeats R] [--memory-steps N (default 100000, ~1-2 min)]
#   scripts/bench.sh tune      [--steps N] [--points P]   tune.sh scorer: steps x points/s per core
#   scripts/bench.sh motor     [--scenario S] [--law L] [--steps N]  chapter V hardware mode at 100 Hz
#        (bridge, driver, regulator as processes): deadline misses vs bare timer late ticks
#   scripts/bench.sh robustness [--quick] [--seeds N] [--kernels default,Sandybridge,Prescott]
#        [--cluster local|tcp://HOST:PORT]
#        every accommodated scenario x documented law: bounded seeds and RMS after the first
#        fault under each OpenBLAS kernel (OPENBLAS_CORETYPE set in its subprocesses only)
#   scripts/bench.sh all       graph and realtime
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
"$here/setup.sh" >&2
. "$here/lib.sh"
fda_activate
if [ "${1:-}" = all ]; then
  shift
  python -m fda_experiments.bench graph "$@"
  python -m fda_experiments.bench realtime
else
  exec python -m fda_experiments.bench "$@"
fi
