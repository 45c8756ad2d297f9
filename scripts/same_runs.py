"""Lock-step runs of every scenario, bit for bit against another commit (a refactor's check).

    scripts/same_runs.sh REF          # every scenarios/*.yaml, this tree against commit REF
    scripts/same_runs.sh REF -k s6_   # only scenarios whose name contains s6_

Each tree runs the offline lock-step core (bit-for-bit a lock-step graph run; the e2e tests
check that) on the scenario files of the current tree, seed as in the file, and the script
compares y, u, the fault status and the source of every step exactly (NaN equal to NaN). The
reference tree is a ``git worktree`` of REF in a temporary folder, imported ahead of the
installed packages. Exit code 0 when every scenario is identical.
"""
from __future__ import annotations

import argparse
import importlib
import os
import pathlib
import subprocess
import sys
import tempfile
import warnings

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
# the Python packages of a tree: whichever of these it has (the layout changed over time)
PACKAGES = ('fda_core', 'fda_ros', 'fda_plant', 'fda_diagnosis', 'fda_regulator', 'fda_bringup',
            'fda_experiments')
COMPARED = ('y', 'u', 'status', 'source')
# where the lock-step core lives, newest layout first: a layout change adds its location here
SIMULATE = ('fda_bringup.simulate',)
LOAD = ('fda_bringup.scenario', 'fda_plant.scenario')


def _first(modules: tuple[str, ...], name: str):
    for module in modules:
        try:
            return getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            continue
    raise ImportError(f'{name} in none of {modules}')


def dump(scenarios: list[pathlib.Path], out: pathlib.Path) -> None:
    """Run each scenario in this interpreter's tree; one .npz of COMPARED per scenario."""
    simulate, load_scenario = _first(SIMULATE, 'simulate'), _first(LOAD, 'load_scenario')
    warnings.filterwarnings('ignore')
    for path in scenarios:
        with np.errstate(all='ignore'):
            run = simulate(load_scenario(str(path)))
        np.savez(out / f'{path.stem}.npz', **{key: np.asarray(run[key]) for key in COMPARED})
        print(f'[same_runs] {out.name}: {path.stem}', flush=True)


def _run_tree(src: pathlib.Path, scenarios: list[pathlib.Path], out: pathlib.Path) -> None:
    out.mkdir(parents=True)
    env = dict(os.environ)
    tree = [str(src / 'ros_ws' / 'src' / p) for p in PACKAGES]
    env['PYTHONPATH'] = os.pathsep.join(tree + [env.get('PYTHONPATH', '')])
    subprocess.run([sys.executable, __file__, '--dump', str(out), *map(str, scenarios)],
                   env=env, check=True, cwd=src)


def first_difference(a: np.ndarray, b: np.ndarray) -> str | None:
    """None when equal bit for bit (NaN == NaN), else where they first differ."""
    if a.shape != b.shape:
        return f'shape {a.shape} against {b.shape}'
    same = (a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == 'f' else a == b
    rows = same.reshape(same.shape[0], -1).all(axis=1) if same.ndim else same
    bad = np.flatnonzero(~rows)
    return None if bad.size == 0 else f'step {bad[0]}'


def compare(ref: pathlib.Path, new: pathlib.Path, names: list[str]) -> int:
    failures = 0
    for name in names:
        a, b = np.load(ref / f'{name}.npz'), np.load(new / f'{name}.npz')
        diffs = [f'{key} from {d}' for key in COMPARED
                 if (d := first_difference(a[key], b[key])) is not None]
        failures += bool(diffs)
        print(f'{name:48s} {"identical" if not diffs else "DIFFERS: " + ", ".join(diffs)}')
    print(f'{len(names) - failures} of {len(names)} scenarios identical in {", ".join(COMPARED)}')
    return 1 if failures else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('ref', nargs='?', help='commit to compare with')
    parser.add_argument('-k', default='', help='only scenarios whose name contains this')
    parser.add_argument('--dump', help=argparse.SUPPRESS)
    parser.add_argument('scenarios', nargs='*', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.dump:  # the scenario files are all positional there, the first one in ``ref``
        dump([pathlib.Path(p) for p in [args.ref, *args.scenarios] if p],
             pathlib.Path(args.dump))
        return 0
    if not args.ref:
        parser.error('name the commit to compare with')
    scenarios = sorted(p for p in (ROOT / 'scenarios').glob('*.yaml') if args.k in p.stem)
    with tempfile.TemporaryDirectory(prefix='same_runs_') as tmp:
        tmp = pathlib.Path(tmp)
        worktree = tmp / 'ref'
        subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', '-q',
                        str(worktree), args.ref], check=True)
        try:
            _run_tree(worktree, scenarios, tmp / 'ref_runs')
            _run_tree(ROOT, scenarios, tmp / 'new_runs')
        finally:
            subprocess.run(['git', '-C', str(ROOT), 'worktree', 'remove', '--force',
                            str(worktree)], check=False)
        return compare(tmp / 'ref_runs', tmp / 'new_runs', [p.stem for p in scenarios])


if __name__ == '__main__':
    sys.exit(main())
