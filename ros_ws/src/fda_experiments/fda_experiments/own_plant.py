"""FDA on a plant the project has never seen, the whole path (issue 19, point 5).

The simulated pendulum joint (:mod:`fda_plant.pendulum_driver_node`, torque in, JointState out)
stands for a user's machine behind ros2_control topics. Nothing in the project models it. The
path is the one a user follows (README "Your own plant"), each step the user's command:

1. excite and record: ``scripts/identify.sh --excite --bridge config/bridges/pendulum.yaml
   --driver pendulum --model arx`` (seed 0), which also
2. identifies the nominal model (ARX, orders on held-out data), the detection threshold and
   ``params.yaml``;
3. runs the nominal controller of the identified model, ``scripts/run.sh --scenario
   own_pendulum_added_friction --hardware --params params.yaml --law nominal``, under the
   failure the scenario injects through the driver's own parameters (an added friction from
   10 s), for every seed;
4. detects and accommodates: the same with ``--law tde`` (time-delay estimation from the first
   alarm, on the identified model).

The acceptance (issue 19): the held-out free-run error below 5 % of the output's range; under
the failure the nominal control leaves the desired trajectory, and the accommodated run stays
bounded with an RMS at least 3x lower, on every seed. Each run is real time; ``--jobs`` runs
that many at once, each on a ROS_DOMAIN_ID of its own.

Usage::

    python -m fda_experiments.own_plant [--quick] [--seeds N] [--jobs N] [--report FILE]

writes ``docs/own_plant.md`` with its figures in ``docs/own_plant/`` (``--quick``: one seed,
shorter runs, into ``runs/own-plant-quick/``). ``scripts/reproduce.sh`` runs it after the
text's experiments.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import datetime
import json
import os
import pathlib
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import yaml
from fda_core.errors import FdaError, command_exit

SCENARIO = 'own_pendulum_added_friction'
BRIDGE_FILE = pathlib.Path('config') / 'bridges' / 'pendulum.yaml'
LAWS = ('nominal', 'tde')
FREE_RUN_PERCENT = 5.0     # acceptance: held-out free-run RMS below this % of the range
FACTOR = 3.0               # acceptance: the accommodated RMS at least this many times lower
LEAVES = 3.0               # the nominal run "leaves" y_d: RMS after the onset > LEAVES x before


@dataclass(frozen=True)
class PathSettings:
    """How long each step runs.

    Parameters
    ----------
    excite_steps : int
        Samples of the excitation (at the bridge file's 50 Hz).
    steps : int
        Samples of each closed-loop run (the failure sets in at step 500, 10 s).
    seeds : tuple of int
        Seeds of the closed-loop runs (the pendulum's measurement noise).
    jobs : int
        Real-time runs at once.
    processes : bool
        Run each graph with one process per node (``--processes``) instead of one process.
    nn : bool
        Also fit the NN model and controller (``--model nn``) from the same bag and run both
        laws with them on the first seed.
    """

    excite_steps: int = 3000
    steps: int = 1500
    seeds: tuple = (0, 1, 2, 3, 4)
    jobs: int = 2
    processes: bool = False
    nn: bool = True


QUICK = PathSettings(excite_steps=1000, steps=800, seeds=(0,), jobs=2, nn=False)


def _child(cmd, *, log: pathlib.Path, domain: bool = True) -> None:
    """Run ``cmd`` (a python -m command) to completion on a ROS_DOMAIN_ID of its own, its
    output in ``log``; raises FdaError with the log's tail if it fails."""
    from fda_ros.domain import claim_ros_domain
    env = dict(os.environ, FDA_PROGRESS='off')
    handle = None
    if domain:
        claimed, handle = claim_ros_domain()
        env['ROS_DOMAIN_ID'] = str(claimed)
    try:
        with open(log, 'w') as out:
            code = subprocess.run([sys.executable, '-m', *cmd], stdout=out,
                                  stderr=subprocess.STDOUT, env=env).returncode
    finally:
        if handle is not None:
            handle.close()
    if code != 0:
        tail = ' | '.join(log.read_text().strip().splitlines()[-3:])
        raise FdaError(f'{" ".join(cmd[:3])} failed (exit {code}, {log}): {tail}')


def identify(work: pathlib.Path, settings: PathSettings, *, root: pathlib.Path) -> dict:
    """Steps 1-2: excite, record and identify into ``work/identify``; returns the model file's
    content and the params file's path."""
    out = work / 'identify'
    _child(['fda_experiments.identify_bridge', '--excite', '--bridge',
            str(root / BRIDGE_FILE), '--driver', 'pendulum', '--steps',
            str(settings.excite_steps), '--seed', '0', '--model', 'arx', '--out', str(out)],
           log=work / 'identify.log')
    doc = yaml.safe_load((out / 'nominal_model.yaml').read_text())
    ident = {'model': doc, 'params': out / 'params.yaml', 'folder': out}
    if settings.nn:
        nn = work / 'identify-nn'
        _child(['fda_experiments.identify_bridge', '--from-bag', str(out), '--model', 'nn',
                '--out', str(nn)], log=work / 'identify-nn.log', domain=False)
        ident['nn'] = {'model': yaml.safe_load((nn / 'nominal_model.yaml').read_text()),
                       'params': nn / 'params.yaml'}
    return ident


def closed_loop(work: pathlib.Path, params: pathlib.Path, law: str, seed: int,
                settings: PathSettings, *, root: pathlib.Path, tag: str = '') -> pathlib.Path:
    """Steps 3-4: one real-time run of the scenario with the identified ``params``
    (``tag``: a prefix of the run's folder)."""
    out = work / f'{tag}{law}-seed{seed}'
    cmd = ['fda_bringup.run', '--scenario', str(root / 'scenarios' / f'{SCENARIO}.yaml'),
           '--hardware', '--params', str(params), '--law', law, '--seed', str(seed),
           '--steps', str(settings.steps), '--out', str(out), '--no-plots']
    if settings.processes:
        cmd.append('--processes')
    _child(cmd, log=work / f'{tag}{law}-seed{seed}.log')
    return out


def measure(run: pathlib.Path) -> dict:
    """The figures of one run: RMS of y_d - y before and after the failure's onset (degrees),
    bounded, first alarm, deadline misses."""
    from fda_bringup.scenario import load_scenario
    from fda_bringup.summary import run_arrays
    scenario = load_scenario(run / 'scenario.yaml')
    onset = round(scenario.hardware.driver_params['friction_onset'] / scenario.plant.dt)
    arrays = run_arrays(run / 'bag')
    summary = json.loads((run / 'summary.json').read_text())
    error = arrays['y_desired'][:, 0] - arrays['y'][:, 0]
    start = scenario.detector.start_step
    return {'onset_step': int(onset),
            'rms_before': float(np.sqrt(np.mean(error[start:onset] ** 2))),
            'rms_after': float(np.sqrt(np.mean(error[onset:] ** 2))),
            'bounded': bool(summary['bounded']), 'first_alarm': summary['first_alarm_step'],
            'deadline_misses': int(summary['deadline_misses']), 'steps': int(summary['steps']),
            'arrays': {'y': arrays['y'][:, 0], 'y_desired': arrays['y_desired'][:, 0],
                       'u': arrays['u_applied'][:, 0], 'alarm': arrays['alarm']}}


def verdicts(ident: dict, results: dict) -> list:
    """The acceptance, claim by claim: (claim, holds, what was measured)."""
    held_out = ident['model']['identification']['held_out']
    worst = max(h['free_run_percent'] for h in held_out)
    out = [(f'identified model: held-out free-run RMS below {FREE_RUN_PERCENT:g} % of the '
            'output range', worst < FREE_RUN_PERCENT, f'{worst:.2f} %')]
    seeds = sorted({seed for _, seed in results})
    nominal = [results['nominal', s] for s in seeds]
    accommodated = [results['tde', s] for s in seeds]
    leaves = [m['rms_after'] / m['rms_before'] for m in nominal]
    out.append((f'nominal control under the failure leaves y_d: RMS after the onset more than '
                f'{LEAVES:g}x the RMS before, every seed', min(leaves) > LEAVES,
                ', '.join(f'{x:.1f}x' for x in leaves)))
    ratios = [n['rms_after'] / a['rms_after'] for n, a in zip(nominal, accommodated)]
    out.append((f'accommodated (tde) bounded and its RMS after the onset at least {FACTOR:g}x '
                'lower than nominal, every seed',
                all(a['bounded'] for a in accommodated) and min(ratios) >= FACTOR,
                ', '.join(f'{x:.1f}x' for x in ratios)))
    alarms = [a['first_alarm'] for a in accommodated]
    onset = accommodated[0]['onset_step']
    out.append(('the failure detected after its onset, no false alarm before it, every seed',
                all(a is not None and a >= onset for a in alarms),
                ', '.join(f'step {a}' for a in alarms) + f' (onset {onset})'))
    return out


def run_path(work: pathlib.Path, settings: PathSettings, *, root: pathlib.Path,
             progress=print) -> tuple:
    """Steps 1-4 into ``work``: the identification and every (law, seed) run, ``jobs`` at a
    time; returns (identification, {(law, seed): measure(run)}); with ``settings.nn`` the
    NN model's runs on the first seed go into ``identification['nn']['results']``."""
    work.mkdir(parents=True, exist_ok=True)
    progress(f'[own-plant] excite and identify ({settings.excite_steps} steps, real time) '
             f'-> {work / "identify"}')
    ident = identify(work, settings, root=root)
    jobs = [(law, seed) for seed in settings.seeds for law in LAWS]
    progress(f'[own-plant] {len(jobs)} closed-loop runs of {settings.steps} steps, '
             f'{settings.jobs} at a time')
    with concurrent.futures.ThreadPoolExecutor(max_workers=settings.jobs) as pool:
        runs = {job: pool.submit(closed_loop, work, ident['params'], *job, settings, root=root)
                for job in jobs}
        nn_runs = {law: pool.submit(closed_loop, work, ident['nn']['params'], law,
                                    settings.seeds[0], settings, root=root, tag='nn-')
                   for law in LAWS} if settings.nn else {}
        results = {job: measure(future.result()) for job, future in runs.items()}
        if nn_runs:
            ident['nn']['results'] = {law: measure(f.result()) for law, f in nn_runs.items()}
    return ident, results


def plot_path(ident: dict, results: dict, folder: pathlib.Path, *, dt: float) -> list:
    """The figures: the identification's validation (copied) and, for the first seed, the
    angle and the torque under nominal control and under the accommodation."""
    import shutil

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for png in sorted((ident['folder'] / 'plots').glob('*.png')):
        files.append(folder / f'identification_{png.name}')
        shutil.copyfile(png, files[-1])
    seed = min(s for _, s in results)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8.0, 5.6), sharex=True)
    first = results['nominal', seed]['arrays']
    t = np.arange(len(first['y_desired'])) * dt
    top.plot(t, first['y_desired'], 'k', lw=1.0, label='desired y_d')
    for law, style in (('nominal', 'C3'), ('tde', 'C0')):
        a = results[law, seed]['arrays']
        n, m = min(len(t), len(a['y'])), min(len(t), len(a['u']))
        top.plot(t[:n], a['y'][:n], style, lw=0.9, label=f'y, law {law}')
        bottom.plot(t[:m], a['u'][:m], style, lw=0.7, label=f'torque, law {law}')
    onset = results['nominal', seed]['onset_step'] * dt
    for ax in (top, bottom):
        ax.axvline(onset, color='grey', ls=':', lw=1.0)
    alarm = results['tde', seed]['first_alarm']
    if alarm is not None:
        top.axvline(alarm * dt, color='C0', ls='--', lw=0.8, label='first alarm (tde run)')
    top.set_ylabel('angle (deg)')
    top.set_title(f'pendulum, added friction from {onset:g} s (seed {seed}): nominal control '
                  'of the identified model against the accommodation', fontsize=9)
    top.legend(fontsize=7, loc='upper right')
    bottom.set_ylabel('torque applied (N*m)')
    bottom.set_xlabel('time (s)')
    bottom.legend(fontsize=7, loc='upper right')
    fig.tight_layout()
    files.append(folder / 'response.png')
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)
    return files


def report(ident: dict, results: dict, checks: list, figures: list, *, settings: PathSettings,
           report_file: pathlib.Path, seconds: float) -> str:
    """The markdown report."""
    held = ident['model']['identification']['held_out'][0]
    params = ident['model']['plant']['params']
    threshold = ident['model']['identification']['residuals']['threshold']
    lines = ['# FDA on a plant the project has never seen: the pendulum', '',
             'Generated by `python -m fda_experiments.own_plant` (`scripts/reproduce.sh` runs '
             f'it) in {seconds:.0f} s. The path and its commands: README "Your own plant". '
             'Every run is real time, through the generic bridge '
             f'(`{BRIDGE_FILE}`) in front of the simulated pendulum driver.', '',
             '## Identification', '',
             f'{settings.excite_steps} samples of the bridge file\'s PRBS excitation (seed 0), '
             f'fitted by `identify.sh --model arx`: na = '
             f'{ident["model"]["identification"]["orders"]["na"]}, '
             + ', '.join(f'{k} = {v:.6g}' for k, v in params.items() if v) + '.', '',
             f'Held-out free-run RMS {held["free_run_rms"]:.3g} deg over a range of '
             f'{held["range"]:.3g} deg: **{held["free_run_percent"]:.2f} %** (one-step RMS '
             f'{held["one_step_rms"]:.3g} deg). Suggested threshold of the residual detector: '
             f'{threshold:.4g} deg.', '',
             '## Nominal control and accommodation under the added friction', '',
             f'Scenario `{SCENARIO}` with the identified `params.yaml`, {settings.steps} steps, '
             f'seeds {", ".join(map(str, settings.seeds))}; RMS of y_d - y in degrees.', '',
             '| seed | law | RMS before the onset | RMS after the onset | bounded | first alarm '
             '| deadline misses |', '|---|---|---|---|---|---|---|']
    for (law, seed), m in sorted(results.items(), key=lambda item: (item[0][1], item[0][0])):
        lines.append(f'| {seed} | {law} | {m["rms_before"]:.3f} | {m["rms_after"]:.3f} | '
                     f'{"yes" if m["bounded"] else "no"} | {m["first_alarm"]} | '
                     f'{m["deadline_misses"]} |')
    lines += _nn_section(ident, settings)
    lines += ['', '## Acceptance', '', '| claim | holds | measured |', '|---|---|---|']
    lines += [f'| {claim} | {"yes" if ok else "**no**"} | {detail} |'
              for claim, ok, detail in checks]
    lines += ['']
    lines += [f'![{p.stem}]({os.path.relpath(p, report_file.parent)})' for p in figures]
    return '\n'.join(lines) + '\n'


def _nn_section(ident: dict, settings: PathSettings) -> list:
    """The rows of the NN model's runs (``identify.sh --model nn`` on the same bag)."""
    nn = ident.get('nn')
    if not nn or 'results' not in nn:
        return []
    held = nn['model']['identification']['held_out'][0]
    lines = ['', '### The same with the NN model (`--model nn`)', '',
             f'The (4.12) MLP fitted to the same bag runs free on the held-out part with an RMS '
             f'of {held["free_run_rms"]:.3g} deg, **{held["free_run_percent"]:.2f} %** of the '
             'range (the ARX: above); the regulator inverts it through its NN controller '
             f'(section 4.3.1). Seed {settings.seeds[0]}:', '',
             '| law | RMS before the onset | RMS after the onset | bounded | first alarm | '
             'deadline misses |', '|---|---|---|---|---|---|']
    for law, m in nn['results'].items():
        lines.append(f'| {law} | {m["rms_before"]:.3f} | {m["rms_after"]:.3f} | '
                     f'{"yes" if m["bounded"] else "no"} | {m["first_alarm"]} | '
                     f'{m["deadline_misses"]} |')
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='own_plant', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--quick', action='store_true',
                    help=f'one seed, {QUICK.excite_steps} excitation and {QUICK.steps} run '
                    'steps (CI)')
    ap.add_argument('--seeds', type=int, default=None, help='seeds 0..N-1 (default: 5)')
    ap.add_argument('--jobs', type=int, default=2, help='real-time runs at once (default 2)')
    ap.add_argument('--processes', action='store_true', help='each graph one process a node')
    ap.add_argument('--report', default=None, help='report file (default: docs/own_plant.md, '
                    'with --quick runs/own-plant-quick/own_plant.md)')
    ap.add_argument('--work', default=None, help='folder of the runs (default: '
                    'runs/own-plant-<time>)')
    args = ap.parse_args(argv)
    return command_exit(execute, args)


def execute(args: argparse.Namespace) -> int:
    """Run the path of ``args`` and write the report; 0 if every claim holds, else 1."""
    root = pathlib.Path(os.environ.get('FDA_ROOT', '.')).resolve()
    settings = QUICK if args.quick else PathSettings()
    seeds = settings.seeds if args.seeds is None else tuple(range(args.seeds))
    settings = PathSettings(excite_steps=settings.excite_steps, steps=settings.steps,
                            seeds=seeds, jobs=max(1, args.jobs), processes=args.processes,
                            nn=settings.nn)
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    work = pathlib.Path(args.work) if args.work else root / 'runs' / (
        'own-plant-quick' if args.quick else f'own-plant-{stamp}')
    report_file = pathlib.Path(args.report) if args.report else (
        work / 'own_plant.md' if args.quick else root / 'docs' / 'own_plant.md')
    start = datetime.datetime.now()
    ident, results = run_path(work, settings, root=root)
    checks = verdicts(ident, results)
    dt = float(ident['model']['plant']['params']['dt'])
    figures = plot_path(ident, results, report_file.parent / report_file.stem, dt=dt)
    seconds = (datetime.datetime.now() - start).total_seconds()
    report_file.write_text(report(ident, results, checks, figures, settings=settings,
                                  report_file=report_file, seconds=seconds))
    (work / 'results.json').write_text(json.dumps({
        'checks': [{'claim': c, 'holds': ok, 'measured': d} for c, ok, d in checks],
        'runs': {f'{law}-seed{seed}': {k: v for k, v in m.items() if k != 'arrays'}
                 for (law, seed), m in results.items()}}, indent=1))
    for claim, ok, detail in checks:
        print(f'[own-plant] {"PASS" if ok else "FAIL"} {claim}: {detail}')
    print(f'[own-plant] wrote {report_file}')
    return 0 if all(ok for _, ok, _ in checks) else 1


if __name__ == '__main__':
    sys.exit(main())
