"""``scripts/bench.sh robustness``: is every accommodated scenario bounded whatever the rounding?

Runs are bit-for-bit reproducible on one machine, but another CPU makes OpenBLAS pick other
kernels, and the last bits of a dot product differ. A closed loop at the edge of its stability
turns such a difference into another trajectory, as a different seed would. So the claims of
the project (bounded, the RMS after the fault) are measured here over many seeds under several
kernels: each kernel runs in a subprocess of its own with ``OPENBLAS_CORETYPE`` set (the only
place the project sets it), and every scenario x documented law x seed runs the offline core
(:func:`fda_bringup.simulate.simulate`, bit-identical to a lock-step graph run).

The scenarios are every accommodated one of scenarios/, each under the laws the text documents
for it (:func:`documented_combinations`).

A kernel's runs go to ``--jobs`` processes of its subprocess, or with ``--cluster local`` to a
Dask cluster that subprocess starts (its workers inherit ``OPENBLAS_CORETYPE``). The workers of a
running cluster (``--cluster tcp://HOST:PORT``) loaded their OpenBLAS kernel when they started:
start them with ``OPENBLAS_CORETYPE`` set and pass ``--kernels default``; the report names the
kernels the runs reported.
"""
from __future__ import annotations

import argparse
import ctypes
import glob
import json
import math
import os
import pathlib
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np
from fda_bringup.run import resolve_scenario, scenario_dirs
from fda_bringup.scenario import load_scenario
from fda_bringup.simulate import simulate
from fda_core.models import LINEAR_IN_CONTROL

from .campaign import LOCAL, add_cluster_argument, run_tasks

KERNELS = ('default', 'Sandybridge', 'Prescott')
SEEDS = 20
# --quick: the combinations that were nearest the edge, and one of each law
QUICK = (('s4_1_5_noise_consecutive_abrupt', 'corrective'),
         ('s4_1_2_1_consecutive_abrupt', 'first'),
         ('s4_2_3_noise_example2_incipient', 'search'), ('s4_4_1_abrupt', 'search'),
         ('s6_2_2_3_nn_anticipated_then_unanticipated', 'search'))
QUICK_SEEDS = 5


def documented_combinations() -> list[tuple[str, str]]:
    """(scenario, law) of every accommodated scenario of scenarios/, in name order: a failure,
    a forced alarm or noise bursts to accommodate, and each law the text documents for it. The
    scenarios that run the nominal controller by default on a linear-in-control plant (§4.1,
    chapter V) document the first law (3.30) and the corrective law (3.51)-(3.56); the others
    their own law (the search of cases 2-4, the laws of chapter VI)."""

    combinations = []
    for path in sorted(scenario_dirs()[0].glob('s*.yaml')):
        scenario = load_scenario(path)
        if not (scenario.failures or scenario.noise.bursts
                or scenario.detector.forced_alarm_step >= 0):
            continue   # nothing that raises an alarm: nothing to accommodate
        case_1 = (scenario.plant.model in LINEAR_IN_CONTROL
                  and scenario.regulator.nominal.model == 'analytic')
        laws = ('first', 'corrective') if scenario.regulator.law == 'nominal' and case_1 else (
            (scenario.regulator.law,) if scenario.regulator.law != 'nominal' else ())
        combinations += [(scenario.run.name, law) for law in laws]
    return combinations


def blas_core() -> str:
    """The kernel OpenBLAS picked in this process (numpy's bundled library), or '?'."""
    pattern = os.path.join(os.path.dirname(np.__file__), os.pardir, 'numpy.libs',
                           'libscipy_openblas*.so')
    for path in glob.glob(pattern):
        try:
            corename = ctypes.CDLL(path).scipy_openblas_get_corename64_
        except (OSError, AttributeError):
            continue
        corename.restype = ctypes.c_char_p
        return corename().decode()
    return '?'


def run_one(task: tuple[str, str, int]) -> dict:
    """One run of ``(scenario, law, seed)``: bounded, first step out of bounds, RMS error
    after the first fault (bounded runs), estimator restarts, and ``core``, the OpenBLAS kernel
    of the process that ran it."""
    name, law, seed = task
    scenario = load_scenario(resolve_scenario(name),
                             overrides={'seed': seed, 'regulator.law': law})
    with warnings.catch_warnings(), np.errstate(all='ignore'):
        warnings.simplefilter('ignore')   # a diverging run overflows on its way out
        out = simulate(scenario)
    y, error = out['y'], out['y_desired'] - out['y']
    inside = np.all(np.abs(y) < scenario.plant.output_limit, axis=1)
    first = min((f.onset for f in scenario.failures), default=0)
    bounded = bool(inside.all())
    rms = math.sqrt(float(np.mean(np.sum(error[first + 1:] ** 2, axis=1)))) if bounded else None
    return {'scenario': name, 'law': law, 'seed': seed, 'bounded': bounded, 'rms': rms,
            'out_of_bounds_step': None if bounded else int(np.argmin(inside)),
            'restarts': int(out['estimator_restarts'].max(initial=0)), 'core': blas_core()}


def worker(args) -> int:
    """The runs of one kernel (this process's ``OPENBLAS_CORETYPE``), written as JSON: ``core``
    the kernels the runs reported (comma-separated), ``runs`` in task order."""
    tasks = [((name, law, seed),) for name, law in _combinations(args.quick)
             for seed in range(args.seeds)]
    kernel = os.environ.get('OPENBLAS_CORETYPE', 'default')
    runs = run_tasks(run_one, tasks, jobs=args.jobs, cluster=args.cluster,
                     desc=f'robustness {kernel}', unit='run')
    cores = sorted({run.pop('core') for run in runs})
    pathlib.Path(args.worker).write_text(json.dumps({'core': ','.join(cores), 'runs': runs}))
    return 0


def _combinations(quick: bool) -> list[tuple[str, str]]:
    return list(QUICK) if quick else documented_combinations()


def run_kernel(kernel: str, *, seeds: int, jobs: int, quick: bool,
               cluster: str | None = None) -> dict:
    """The runs under ``kernel`` ('default': the machine's own choice), in a subprocess (its
    runs on ``jobs`` processes, or on ``cluster``)."""
    env = dict(os.environ)
    env.pop('OPENBLAS_CORETYPE', None)
    if kernel != 'default':
        env['OPENBLAS_CORETYPE'] = kernel
    with tempfile.TemporaryDirectory() as tmp:
        result = pathlib.Path(tmp) / 'runs.json'
        command = [sys.executable, '-m', 'fda_experiments.robustness', '--worker', str(result),
                   '--seeds', str(seeds), '--jobs', str(jobs)] + (['--quick'] if quick else [])
        if cluster:
            command += ['--cluster', cluster]
        subprocess.run(command, env=env, check=True)
        return json.loads(result.read_text())


def table(results: dict, *, seeds: int) -> tuple[list[str], int]:
    """Report lines (one per scenario x law, a column per kernel) and the number of
    combinations that fall short of ``seeds`` bounded seeds under some kernel."""
    kernels = list(results)
    rows = {}
    for kernel in kernels:
        for run in results[kernel]['runs']:
            rows.setdefault((run['scenario'], run['law']), {}).setdefault(kernel, []).append(run)
    head = f'{"scenario":46s} {"law":10s}' + ''.join(
        f' | {k + " (" + results[k]["core"] + ")":32s}' for k in kernels)
    lines = [head, f'{"":57s}' + ''.join(f' | {"bounded  RMS mean / worst  rst":32s}'
                                         for _ in kernels)]
    short = 0
    for (name, law), by_kernel in rows.items():
        cells, ok = [], True
        for kernel in kernels:
            runs = by_kernel.get(kernel, [])
            bounded = sum(r['bounded'] for r in runs)
            ok &= bounded == seeds
            rms = [r['rms'] for r in runs if r['bounded']]
            figures = f'{np.mean(rms):.4g} / {max(rms):.4g}' if rms else '-'
            cells.append(f' | {bounded:2d}/{len(runs):<2d}  {figures:18s} '
                         f'{sum(r["restarts"] for r in runs):4d}')
        short += not ok
        lines.append(f'{name:46s} {law:10s}' + ''.join(cells) + ('' if ok else '   <- SHORT'))
    return lines, short


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='bench.sh robustness', description=__doc__.split(
        '\n\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--quick', action='store_true',
                        help=f'{len(QUICK)} combinations nearest the edge, {QUICK_SEEDS} seeds')
    parser.add_argument('--seeds', type=int, default=None,
                        help=f'seeds 0..N-1 (default {SEEDS}, --quick {QUICK_SEEDS})')
    parser.add_argument('--kernels', default=','.join(KERNELS),
                        help='OPENBLAS_CORETYPE values, comma-separated; default: the '
                        "machine's own choice (default: %(default)s)")
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                        help='worker processes per kernel (default: all cores)')
    parser.add_argument('--json', type=pathlib.Path, help='also write every run here')
    parser.add_argument('--worker', help=argparse.SUPPRESS)
    add_cluster_argument(parser)
    args = parser.parse_args(argv)
    if args.seeds is None:
        args.seeds = QUICK_SEEDS if args.quick else SEEDS
    if args.seeds < 1 or args.jobs < 1:
        parser.error('--seeds and --jobs must be >= 1')
    kernels = [k.strip() for k in args.kernels.split(',') if k.strip()]
    if args.cluster not in (None, LOCAL) and kernels != ['default']:
        parser.error("--cluster ADDRESS: a running cluster's workers keep the OpenBLAS kernel "
                     'they started with; start them with OPENBLAS_CORETYPE set and pass '
                     '--kernels default')
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.worker:
        return worker(args)
    kernels = [k.strip() for k in args.kernels.split(',') if k.strip()]
    start = time.monotonic()
    results = {}
    for kernel in kernels:
        t0 = time.monotonic()
        results[kernel] = run_kernel(kernel, seeds=args.seeds, jobs=args.jobs, quick=args.quick,
                                     cluster=args.cluster)
        print(f'[robustness] {kernel} ({results[kernel]["core"]}): '
              f'{len(results[kernel]["runs"])} runs in {time.monotonic() - t0:.0f} s', flush=True)
    lines, short = table(results, seeds=args.seeds)
    print('\n'.join(lines))
    print(f'{short} of {len(lines) - 2} combinations bounded on fewer than {args.seeds} of '
          f'{args.seeds} seeds under some kernel; {time.monotonic() - start:.0f} s in all')
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == '__main__':
    # as fda_experiments.robustness, not __main__: a cluster's workers import run_one by that
    # name
    from fda_experiments.robustness import main as robustness_main
    sys.exit(robustness_main())
