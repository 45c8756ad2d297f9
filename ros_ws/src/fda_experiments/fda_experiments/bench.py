"""Benchmarks of the graph; they print figures (ratios measured in the same run), never assert.

  bench graph     lock-step steps/s of the multi-process graph (plant, detector, regulator,
                  recorder) against the bare rclpy round-trip rate between two processes;
                  --foxglove: also with the live view and no client, against without
  bench realtime  deadline-miss rate of the graph in real-time mode at 100 Hz and 1 kHz against
                  the late-tick rate of a bare rclpy timer at the same rate
  bench regulator per-law p50/p99 compute time of one regulator step (in-process, no DDS), and
                  the numpy estimator's training step against a plain torch implementation;
                  then case 4 (4.4.1): per-step compute of the search law, our LM-BR window
                  fits against scipy's MINPACK LM on the run's own windows, and the
                  regulator's RSS growth over a long run
  bench tune      the replay scorer of scripts/tune.sh: steps x grid points per second on one
                  core (detector (6.1) + diagnoser of Fig. 6.2 on the 4-model bank of 6.2.1)
  bench motor     chapter V's test bed in real time at 100 Hz: the motor bridge, the simulated
                  driver and the regulator (with detector and recorder) as separate processes
                  (run.sh --hardware --processes), its deadline-miss rate against the late-tick
                  rate of a bare rclpy timer at the same rate, measured in the same run
"""
from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import math
import os
import pathlib
import socket
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import rclpy
from fda_bringup.bag import read_bag
from fda_bringup.graph import command_path_cpu
from fda_bringup.run import resolve_scenario
from fda_bringup.scenario import load_scenario
from fda_bringup.simulate import simulate
from fda_diagnosis.stage import DetectionStage
from fda_plant.build import make_plant
from fda_plant.loop import PlantLoop
from fda_regulator.estimator import OnlineMlp
from fda_regulator.lmbr import WindowEstimator
from fda_regulator.regulator import Regulator
from fda_ros.node_main import check_dds_profile
from rclpy.executors import ExternalShutdownException
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from . import robustness, tune
from .lmbr_benchmark import (MAX_ITERATIONS_TO_OPTIMUM, REL_TOL, RecordedComparison,
                             compare_recorded_fits)

PONG_TOPIC, PING_TOPIC = 'bench/pong', 'bench/ping'


def _qos():
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE)


def pong() -> int:
    """Echo every ping back: the far end of the bare round trip (stock rclpy, nothing else)."""
    rclpy.init()
    node = rclpy.create_node('bench_pong')
    pub = node.create_publisher(Float64MultiArray, PONG_TOPIC, _qos())
    node.create_subscription(Float64MultiArray, PING_TOPIC, pub.publish, _qos())
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def bare_round_trips(count: int) -> float:
    """Round trips per second of a Float64MultiArray between this and a pong process."""
    proc = subprocess.Popen([sys.executable, '-m', 'fda_experiments.bench', '_pong'])
    rclpy.init()
    node = rclpy.create_node('bench_ping')
    try:
        pub = node.create_publisher(Float64MultiArray, PING_TOPIC, _qos())
        done = [0]
        msg = Float64MultiArray(data=[1.0])

        def on_pong(_msg) -> None:
            done[0] += 1
            if done[0] < count:
                pub.publish(msg)
        node.create_subscription(Float64MultiArray, PONG_TOPIC, on_pong, _qos())
        deadline = time.monotonic() + 30
        while (pub.get_subscription_count() < 1 or node.count_publishers(PONG_TOPIC) < 1) \
                and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        time.sleep(0.3)
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)
        start = time.perf_counter()
        pub.publish(msg)
        while done[0] < count and time.perf_counter() - start < 120:
            executor.spin_once(timeout_sec=1.0)
        return done[0] / (time.perf_counter() - start)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        proc.terminate()
        proc.wait(timeout=10)


def bare_timer_late_fraction(rate: float, ticks: int) -> float:
    """Fraction of a bare rclpy timer's ticks that came more than half a period late.

    A tick is late when it follows the previous one by more than 1.5 periods.
    """
    rclpy.init()
    node = rclpy.create_node('bench_timer')
    stamps = []
    try:
        node.create_timer(1.0 / rate, lambda: stamps.append(time.perf_counter()))
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)
        while len(stamps) < ticks + 1:
            executor.spin_once(timeout_sec=1.0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    period = 1.0 / rate
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    return sum(g > 1.5 * period for g in gaps) / len(gaps)


def graph_run(*, steps: int, mode: str, processes: bool, rate: float | None = None,
              extra=()) -> dict:
    """One run of the fault-free NARMA scenario through the graph (``extra``: more run.sh
    options); its summary.json."""
    with tempfile.TemporaryDirectory(prefix='fda-bench-') as tmp:
        scenario = pathlib.Path(tmp) / 'bench.yaml'
        text = (f'name: bench\nsteps: {steps}\nmode: {mode}\n'
                f'failures: []\n' + (f'period: {1.0 / rate}\n' if rate else ''))
        scenario.write_text(text)
        out = pathlib.Path(tmp) / 'run'
        args = ['--scenario', str(scenario), '--out', str(out), '--no-plots']
        args.append('--processes' if processes else '--in-process')
        args += list(extra)
        # Runs in a child so that each one has a fresh rclpy context (same ROS_DOMAIN_ID).
        code = subprocess.call([sys.executable, '-m', 'fda_bringup.run'] + args,
                               stdout=subprocess.DEVNULL,
                               env={**os.environ, 'FDA_PROGRESS': 'off'})
        if code != 0:
            raise RuntimeError(f'bench run failed with exit code {code}')
        return json.loads((out / 'summary.json').read_text())


def bench_graph(args) -> None:
    ratios = []
    print(f'lock-step graph, {args.steps} steps, {args.repeats} repeats '
          '(bare = stock rclpy Float64MultiArray ping-pong between two processes)')
    for i in range(args.repeats):
        bare = bare_round_trips(args.round_trips)
        procs = graph_run(steps=args.steps, mode='lockstep', processes=True)['steps_per_s']
        inproc = graph_run(steps=args.steps, mode='lockstep', processes=False)['steps_per_s']
        ratios.append(procs / bare)
        print(f'  [{i + 1}] bare round trips/s {bare:8.0f} | graph multi-process steps/s '
              f'{procs:8.0f} ({procs / bare:.2f}x) | graph in-process steps/s {inproc:8.0f} '
              f'({inproc / bare:.2f}x)', flush=True)
    print(f'graph multi-process / bare round trip: median {statistics.median(ratios):.2f}x '
          f'(target >= 0.30x)')
    if args.foxglove:
        bench_live_view(args)


def free_port() -> int:
    """A TCP port of 127.0.0.1 free now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def bench_live_view(args) -> None:
    """Lock-step speed with ``run.sh --foxglove`` and no client, against the same run
    without it, pairs interleaved so that the machine's drift hits both."""
    print(f'lock-step graph with the Foxglove live view, no client ({args.steps} steps, '
          f'{args.repeats} pairs per placement)')
    for processes in (False, True):
        ratios = []
        for i in range(args.repeats):
            plain = graph_run(steps=args.steps, mode='lockstep', processes=processes)
            live = graph_run(steps=args.steps, mode='lockstep', processes=processes,
                             extra=['--foxglove', str(free_port())])
            ratios.append(live['steps_per_s'] / plain['steps_per_s'])
            print(f'  [{i + 1}] {"processes " if processes else "in-process"} steps/s '
                  f'{plain["steps_per_s"]:8.0f} without, {live["steps_per_s"]:8.0f} with: '
                  f'{ratios[-1]:.3f}', flush=True)
        print(f'{"processes" if processes else "in-process"}: with / without median '
              f'{statistics.median(ratios):.3f} (target >= 0.90)')


def start_bare_timers(rate: float, ticks: int) -> dict:
    """Bare rclpy timers at ``rate`` for ``ticks`` ticks, each in a process of its own, started
    now to run alongside a graph run: ``stock`` as a user starts it, and (with 2+ CPUs)
    ``pinned`` on the CPU a real-time ``--processes`` run pins its command path to
    (:func:`fda_bringup.graph.cpu_affinity`), so the graph is compared with a timer on the
    same CPU as well."""
    cmd = [sys.executable, '-m', 'fda_experiments.bench', '_timer', str(rate), str(ticks)]
    timers = {'stock': subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)}
    cpu = command_path_cpu('auto')
    if cpu is not None:
        timers['pinned'] = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, text=True,
            preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))
    return timers


def late_fractions(timers: dict) -> dict:
    """Wait for :func:`start_bare_timers`' timers; their late-tick fractions by name."""
    return {name: float(proc.communicate()[0].split()[-1]) for name, proc in timers.items()}


def _ratio(miss: float, late: float) -> float:
    """Deadline misses per late bare tick; inf if the timer was never late but the graph
    missed."""
    if late > 0:
        return miss / late
    return float('inf') if miss > 0 else 0.0


def _ratios(miss: float, late: dict) -> str:
    return ', '.join(f'{_ratio(miss, v):.2f}x {k}' for k, v in late.items())


def _lates(late: dict) -> str:
    return ', '.join(f'{100 * v:5.2f} % {k}' for k, v in late.items())


def bench_realtime(args) -> None:
    print(f'real-time mode, {args.steps} steps per rate, bare rclpy timers at the same rate in '
          'processes of their own during each graph run (stock, and pinned to the CPU of the '
          'command path); late tick = more than half a period late; deadline miss = command '
          'for step k not in by tick k+1')
    for rate in args.rates:
        for processes in (False, True):
            timers = start_bare_timers(rate, args.steps)
            summary = graph_run(steps=args.steps, mode='realtime', processes=processes,
                                rate=rate)
            late = late_fractions(timers)
            miss = summary['deadline_misses'] / summary['steps']
            own_late = summary['late_ticks'] / summary['steps']
            print(f'  {rate:6.0f} Hz {"multi-process" if processes else "in-process   "} | '
                  f'bare timer late ticks {_lates(late)} | deadline misses {100 * miss:6.2f} % '
                  f'({_ratios(miss, late)}) | plant late ticks {100 * own_late:5.2f} %',
                  flush=True)
    print('target: deadline-miss rate <= 1.5x the bare timer late-tick rate')


def bench_motor(args) -> None:
    print(f'hardware mode (bridge + simulated driver + regulator + detector + recorder, one '
          f'process each; --cpu-affinity {args.cpu_affinity}), {args.scenario}, law {args.law}, '
          f'{args.steps} steps at 100 Hz, with bare rclpy timers at 100 Hz in processes of '
          'their own at the same time (stock, and pinned to the CPU of the command path); '
          'late tick = '
          'more than half a period late; deadline miss = a driver sample before the command '
          'answering the previous one')
    for i in range(args.repeats):
        # the bare timers run in processes of their own during the graph run: same machine,
        # same time
        timers = start_bare_timers(100.0, args.steps)
        with tempfile.TemporaryDirectory(prefix='fda-bench-') as tmp:
            out = pathlib.Path(tmp) / 'run'
            cmd = [sys.executable, '-m', 'fda_bringup.run', '--scenario',
                   str(resolve_scenario(args.scenario)), '--hardware', '--processes',
                   '--law', args.law, '--steps', str(args.steps), '--out', str(out),
                   '--no-plots', '--cpu-affinity', args.cpu_affinity]
            if subprocess.call(cmd, stdout=subprocess.DEVNULL) != 0:
                raise RuntimeError('bench motor run failed')
            summary = json.loads((out / 'summary.json').read_text())
            driver = read_bag(out / 'bag').get('joint_states', [])
        late = late_fractions(timers)
        miss = summary['deadline_misses'] / summary['steps']
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in driver]
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        driver_late = sum(g > 0.015 for g in gaps) / max(len(gaps), 1)
        print(f'  [{i + 1}] bare timer late ticks {_lates(late)} | deadline misses '
              f'{100 * miss:5.2f} % ({_ratios(miss, late)}) | driver late samples '
              f'{100 * driver_late:5.2f} % | bridge late samples '
              f'{100 * summary["late_ticks"] / summary["steps"]:5.2f} % | rms after the load '
              f'{summary["rms_error_after_first_fault"]:.1f} rpm, stopped steps '
              f'{summary["stopped_steps"]}', flush=True)
    print('target: deadline-miss rate <= 1.5x the bare timer late-tick rate')


def bench_regulator(args) -> None:
    cpu = command_path_cpu(args.cpu_affinity)
    if cpu is not None:
        # as a real-time --processes run pins its regulator (graph.cpu_affinity): the VM's
        # stalls and migrations of an unpinned process make most of the p99 otherwise
        os.sched_setaffinity(0, {cpu})
    print(f'bench process pinned to CPU {cpu} (--cpu-affinity {args.cpu_affinity})'
          if cpu is not None else f'bench process not pinned (--cpu-affinity {args.cpu_affinity})')
    if not args.skip_case1:
        _bench_case1(args)
    _bench_case4(args)


def bench_tune(args) -> None:
    """Throughput of tune.py's vectorized replay scorer on one core: a 6.2.1.1 run made
    offline (the 4-model bank (6.3)), its residual and signatures repeated to ``--steps``."""
    scenario = load_scenario(resolve_scenario(args.scenario))
    run = simulate(scenario)
    u_previous = np.vstack([np.zeros((1, run['u'].shape[1])), run['u']])
    onsets, names, models = tune.failures_of(scenario)
    start = time.perf_counter()
    rec = tune.prepare(scenario, run['y'], u_previous, label=scenario.run.name, onsets=onsets,
                       failure_names=names, bank_models=models)
    prep_s = time.perf_counter() - start
    recorded = rec.steps
    reps = math.ceil(args.steps / recorded)
    rec = dataclasses.replace(rec, det_sq=np.tile(rec.det_sq, reps)[:args.steps],
                              diag_sq=np.tile(rec.diag_sq, (reps, 1))[:args.steps])
    per = max(1, math.ceil(args.points / 4))
    grids = {
        'one detector schedule (window 5, every 5)': [
            f'detector.threshold=1e-5:1e-3:log:{per}', 'diagnosis.window=5,10',
            'diagnosis.confirm_windows=2,3'],
        'four detector windows 3, 5, 10, 20 (every = window)': [
            f'detector.threshold=1e-5:1e-3:log:{per}', 'detector.window=3,5,10,20'],
    }
    print(f'tune replay scorer, {scenario.run.name} ({len(rec.names)}-model bank): {args.steps} '
          f'steps (the {recorded}-step offline run repeated) x {args.points} grid points, one '
          f'process, best of {args.repeats}')
    for label, specs in grids.items():
        _, points = tune.expand_grid(specs)
        settings = [tune.setting_for(p, rec.defaults) for p in points[:args.points]]
        best = math.inf
        for _ in range(args.repeats):
            start = time.perf_counter()
            tune.score(rec, tune.replay(rec, settings), len(settings))
            best = min(best, time.perf_counter() - start)
        rate = args.steps * len(settings) / best
        print(f'  {label}: {best * 1e3:8.1f} ms  ->  {rate:14,.0f} steps/s per core')
    print('  a step = one time step of one grid point: the windowed MSE decision (6.1), the '
          'signature scores (6.2) of every bank model and the status logic of Fig. 6.2, with '
          'its scores')
    print(f'  once per bag, not per grid point: ny(k) and the signatures pf_i(k), '
          f'{recorded / prep_s:,.0f} steps/s')
    print('target: >= 100,000 steps/s per core')


def _bench_case1(args) -> None:
    path = resolve_scenario(args.scenario)
    print(f'regulator compute per step, {path.stem}, {args.steps} steps (offline core, no DDS), '
          f'{args.repeats} runs per law')
    corrective_p99 = []
    for law in ('nominal', 'first', 'corrective', 'tde', 'adrc', 'nf_tde'):
        s = load_scenario(path, overrides={'regulator.law': law, 'steps': args.steps})
        for _ in range(args.repeats):
            out = simulate(s)
            start = max(out['estimator_start_step'], 0)
            p50, p99 = np.percentile(out['compute_time'][start:] * 1e6, [50, 99])
            if law == 'corrective':
                corrective_p99.append(p99)
            print(f'  {law:10s} p50 {p50:7.1f} us  p99 {p99:7.1f} us  (steps {start}..'
                  f'{args.steps - 1})')
    est = load_scenario(path).regulator.estimator
    numpy_us, torch_us = _estimator_step_times(est, args.samples)
    print(f'estimator {"-".join(map(str, est.layers))}, {est.steps_per_sample} back-propagation '
          f'steps per sample: numpy p50 {np.percentile(numpy_us, 50):.1f} us, plain torch p50 '
          f'{np.percentile(torch_us, 50):.1f} us (torch / numpy = '
          f'{np.percentile(torch_us, 50) / np.percentile(numpy_us, 50):.1f}x)')
    median = statistics.median(corrective_p99)
    print(f'target: corrective law p99 <= 200 us: median of the runs {median:.1f} us '
          f'({"met" if median <= 200 else "not met"}; {sum(p <= 200 for p in corrective_p99)} '
          f'of {len(corrective_p99)} runs at or under it)')


CASE4_SCENARIO, STEADY_SCENARIO = 's4_4_1_abrupt', 's4_2_2_abrupt'


def _pct(values, q) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q))


def _bench_case4(args) -> None:
    path = resolve_scenario(CASE4_SCENARIO)
    fits, layers, options = _case4_compute(path, args.case4_steps, max(args.case4_runs, 1))
    _case4_lm_vs_scipy(fits, layers, options, windows=args.case4_windows,
                       repeats=args.case4_repeats)
    _case4_nf_tde(path, args.case4_steps, max(args.case4_runs, 1))
    bounded = _case4_memory(path, args.memory_steps, steady=False)
    if not bounded:
        _case4_memory(resolve_scenario(STEADY_SCENARIO), args.memory_steps, steady=True)


def _after_alarm_p99(scenario, runs: int) -> float:
    """p99 of the regulator's compute per step from the first alarm on (us), per step the
    median over ``runs`` identical runs."""
    outs = [simulate(scenario) for _ in range(runs)]
    alarm = max(outs[0]['first_alarm_step'], 0)
    us = np.median([o['compute_time'] for o in outs], axis=0) * 1e6
    return _pct(us[alarm:], 99)


def _case4_nf_tde(path, steps: int | None, runs: int) -> None:
    """Issue 16's compute budget: nf_tde on the case-4 run against the search law's figure,
    both from the first alarm on, measured here one after the other."""
    overrides = {} if steps is None else {'steps': steps}
    p99 = {}
    for law in ('search', 'nf_tde'):
        scenario = load_scenario(path, overrides={**overrides, 'regulator.law': law})
        p99[law] = _after_alarm_p99(scenario, runs)
    print(f'  nf_tde on {path.stem}: p99 {p99["nf_tde"]:6.1f} us from the alarm on, against '
          f'the search law\'s {p99["search"]:6.1f} us: {p99["nf_tde"] / p99["search"]:.2f}x '
          f'(target <= 1.00x)')


def _case4_compute(path, steps: int | None, runs: int):
    """Per-step compute of the 4.4.1 run (``runs`` identical runs); every window fit of the
    first run, recorded."""
    overrides = {} if steps is None else {'steps': steps}
    scenario = load_scenario(path, overrides=overrides)
    fits = []
    nets = []
    original = WindowEstimator.fit

    def recording_fit(self):
        net = self.network
        if net.alpha is not None:       # the first fit initializes alpha, beta: not comparable
            X, T = self.samples()
            fits.append((X.copy(), T.copy(), net.parameters, net.alpha, net.beta, net.mu))
            # the regulator's estimator, not its start-up warm-up network (default options,
            # one fit, alpha None): the comparison must use the scenario's own options
            if not nets:
                nets.append(net)
        return original(self)
    WindowEstimator.fit = recording_fit
    try:
        outs = [simulate(scenario)]
    finally:
        WindowEstimator.fit = original
    outs += [simulate(scenario) for _ in range(runs - 1)]
    out = outs[0]
    same = all(np.array_equal(out['u'], other['u']) for other in outs[1:])
    n = scenario.run.steps
    alarm = max(out['first_alarm_step'], 0)
    searched = out['searched']
    us = np.median([o['compute_time'] for o in outs], axis=0) * 1e6
    after = us[alarm:]
    print(f'\ncase 4: {path.stem}, {n} steps, offline core in-process (no DDS); first alarm at '
          f'step {alarm}, search law on {int(searched.sum())} steps')
    label = f'per step, median over {runs} identical runs' if runs > 1 else 'per step'
    print(f'  regulator compute ({label}): search steps p50 {_pct(us[searched], 50):6.1f} us  '
          f'p99 {_pct(us[searched], 99):6.1f} us | all {after.size} steps from the alarm on p50 '
          f'{_pct(after, 50):6.1f} us  p99 {_pct(after, 99):6.1f} us')
    single = ', '.join(f'{_pct(o["compute_time"][searched] * 1e6, 50):.1f} / '
                       f'{_pct(o["compute_time"][searched] * 1e6, 99):.1f}' for o in outs)
    print(f'  single runs, search steps p50 / p99 us: {single} (the first records the window '
          f'fits: X, T, parameter copies)')
    its = out['search_iterations'][searched]
    print(f'  search iterations per search step: p50 {_pct(its, 50):.0f}  max {its.max():.0f}'
          + (f'  (the runs gave the same u bit for bit: {"yes" if same else "NO"})'
             if runs > 1 else ''))
    p50, p99 = _pct(us[searched], 50), _pct(us[searched], 99)
    print(f'target: search-step p50 <= 300 us ({"met" if p50 <= 300 else "NOT met"}), p99 <= '
          f'1000 us ({"met" if p99 <= 1000 else "NOT met"})')
    net = nets[0]
    return fits, net.layers, net.options


def _case4_lm_vs_scipy(fits, layers, options, *, windows: int, repeats: int) -> None:
    """Ours (LmbrNetwork.fit at fixed alpha, beta) against scipy least_squares(method='lm') on
    the same objective, start point and window, for the recorded window fits
    (``lmbr_benchmark.compare_recorded_fits``): how they were compared, then the results."""
    found = compare_recorded_fits(fits, layers, options, windows=windows, repeats=repeats)
    print(f'\nLM vs scipy on the window fits of that run: {len(fits)} fits with alpha, beta set '
          f'(the first, which initializes them, left out), {found.compared} compared (evenly '
          f'spaced), windows of {min(found.sizes)}..{max(found.sizes)} samples, {layers[0]}-'
          f'{layers[1]}-{layers[2]} net, the scenario\'s damping {options.damping!r}')
    print('  every solver minimizes F = beta E_D + alpha E_W with the alpha, beta that fit '
          'started with HELD FIXED (no evidence updates),\n  from the fit\'s start parameters '
          f'(ours also from its mu); time = min of {repeats} runs per window; ours timed '
          'including the copy of\n  the window into its work arrays, scipy on least_squares '
          'alone (analytic Jacobian; residual/Jacobian closures over\n  the same numpy code '
          'built outside the timer); the F of every result evaluated by the same code')
    _print_solvers(found, options)
    _print_lm_targets(found, options)


def _print_solvers(found: RecordedComparison, options) -> None:
    """One line per solver of the comparison: its time percentiles, median F, budget."""
    us, obj, iterations = found.us, found.objectives, found.iterations
    nfev, njev = found.scipy_nfev, found.scipy_njev
    rows = (
        ('a', f'(a) ours, {options.max_iterations} LM iterations (the run\'s budget)',
         f'residual evals p50 {_pct(found.ours_evals, 50):.0f}'),
        ('b', '(b) scipy lm, max_nfev = the evals (a) used',
         f'nfev p50 {_pct(nfev["b"], 50):.0f}, njev p50 {_pct(njev["b"], 50):.0f}'),
        ('c', '(c) scipy lm converged (default tolerances)',
         f'nfev p50 {_pct(nfev["c"], 50):.0f}, njev p50 {_pct(njev["c"], 50):.0f}'),
        ('d', f'(d) ours until F <= (c) F (1 + {REL_TOL:g}), <= {MAX_ITERATIONS_TO_OPTIMUM} it.',
         f'LM iterations p50 {_pct(iterations["d"], 50):.0f}, max {max(iterations["d"])}'),
        ('e', f'(e) ours until F <= (b) F (1 + {REL_TOL:g}), <= {MAX_ITERATIONS_TO_OPTIMUM} it.',
         f'LM iterations p50 {_pct(iterations["e"], 50):.0f}, max {max(iterations["e"])}'),
    )
    for key, label, extra in rows:
        print(f'  {label:56s} p50 {_pct(us[key], 50):7.1f} us  p99 {_pct(us[key], 99):7.1f} us'
              f'  median F {np.median(obj[key]):.6g}  ({extra})')


def _print_lm_targets(found: RecordedComparison, options) -> None:
    """The speed ratios against scipy at equal budget and to its objectives, the share of
    windows where ours reached scipy's F, and the target's verdicts."""
    us, obj = found.us, found.objectives
    verdicts = []
    for name, ours, theirs, what in (
            ('equal budget', 'a', 'b', 'ours F <= scipy F'),
            ('to scipy\'s optimum', 'd', 'c', 'ours reached (c)\'s F'),
            ('to scipy\'s equal-budget F', 'e', 'b', 'ours reached (b)\'s F')):
        ratio = _pct(us[theirs], 50) / _pct(us[ours], 50)
        per_window = float(np.median(us[theirs] / us[ours]))
        frac = float(np.mean(obj[ours] <= obj[theirs] * (1.0 + REL_TOL)))
        print(f'  {name} ({theirs})/({ours}): scipy / ours time {ratio:.2f}x on the p50s, '
              f'{per_window:.2f}x median per window; {what} (rel. tol {REL_TOL:g}) on '
              f'{100 * frac:.1f} % of windows')
        meets = 'meets' if ratio >= 3.0 and frac >= 1.0 else 'does not meet'
        verdicts.append(f'({theirs})/({ours}) {meets} it')
    for key, goal in (('d', 'c'), ('e', 'b')):
        stops = found.stops[key]
        share = {s: 100.0 * stops.count(s) / len(stops) for s in ('reached', 'stalled', 'cap')}
        ok = np.asarray(found.reached[key])
        where = ''
        if ok.any():
            ratio = _pct(us[goal][ok], 50) / _pct(us[key][ok], 50)
            where = f'; on those windows scipy / ours time {ratio:.2f}x on the p50s'
        print(f'  ({key}) reached ({goal})\'s F on {share["reached"]:.1f} % of windows, stalled '
              f'(no decrease above rounding, or |grad| < min) on {share["stalled"]:.1f} %, hit '
              f'the {MAX_ITERATIONS_TO_OPTIMUM}-iteration cap on {share["cap"]:.1f} %{where}')
    print(f'target: >= 3x faster than scipy at an equal or lower objective (read as: p50 ratio '
          f'>= 3 and F <= scipy\'s on every window\n  compared), damping {options.damping!r}: '
          f'{"; ".join(verdicts)}  '
          f'[comparison took {found.elapsed_s:.1f} s]')


def _rss_mib() -> float:
    with open('/proc/self/status') as status:
        for row in status:
            if row.startswith('VmRSS:'):
                return int(row.split()[1]) / 1024.0
    return float('nan')


def _case4_memory(path, steps: int, *, steady: bool) -> bool:
    """RSS growth of the core objects stepped ``steps`` times, nothing stored per step; True
    if |y| stayed within the scenario's output limit."""
    begun = time.perf_counter()
    warmup = min(2000, steps // 2)
    s = load_scenario(path, overrides={'steps': steps})
    plant = make_plant(s.plant_setup)
    loop = PlantLoop(plant, steps=s.run.steps, realtime=False)
    stage = DetectionStage(s.detection_setup)
    regulator = Regulator(s.regulator_setup)
    sample = loop.last_sample
    peak, searched, first_over = 0.0, 0, -1
    limit = s.plant.output_limit
    rss0 = start = 0.0
    for k in range(steps):
        if k == warmup:
            gc.collect()
            rss0, start = _rss_mib(), time.perf_counter()
        y = sample.y
        detection = stage.step(k, y, sample.u_applied).detection
        decision = regulator.decide(k, y, detection.first_alarm_step >= 0)
        searched += decision.law == 'search'
        top = float(np.abs(y).max())
        if top > peak:
            peak = top
            if first_over < 0 and not top <= limit:
                first_over = k
        sample = loop.on_command(k, decision.u)
    elapsed = time.perf_counter() - start
    gc.collect()
    rss1 = _rss_mib()
    bounded = first_over < 0
    what = ' (steady failures, same LM-BR estimator and search law)' if steady else ''
    print(f'\nmemory: {path.stem}{what}, {steps} steps of plant, detector and regulator core '
          '(nothing stored per step, no tracemalloc)')
    print(f'  RSS {rss0:.1f} MiB after {warmup} warm-up steps -> {rss1:.1f} MiB after {steps}: '
          f'growth {rss1 - rss0:+.2f} MiB over {steps - warmup} steps (target < 5 MB); '
          f'{(steps - warmup) / elapsed:.0f} steps/s; search law on {searched} steps '
          f'[{time.perf_counter() - begun:.1f} s]')
    if bounded:
        print(f'  y bounded: yes (max |y| {peak:.3g} <= output limit {limit:g})')
    else:
        print(f'  y bounded: NO (|y| > {limit:g} from step {first_over}, max |y| {peak:.3g}, '
              f'plant held at its state limit on {plant.state_clipped} steps; regulator '
              f'emergency: {regulator.emergency_reason or "none"})'
              + ('' if steady else f'; not representative, {STEADY_SCENARIO} follows'))
    return bounded


def _estimator_step_times(spec, samples: int):
    import torch  # heavy and needed by this comparison only
    rng = np.random.default_rng(0)
    xs = rng.uniform(-1, 1, (samples, spec.layers[0]))
    ts = 0.5 * np.sin(xs[:, :1] * xs[:, 1:2]) if spec.layers[0] > 1 else 0.5 * xs[:, :1]
    net = OnlineMlp(layers=spec.layers, learning_rate=spec.learning_rate,
                    steps_per_sample=spec.steps_per_sample, activation=spec.activation)
    numpy_us = []
    for x, t in zip(xs, ts):
        start = time.perf_counter()
        net.train(x, t)
        net.predict(x)
        numpy_us.append((time.perf_counter() - start) * 1e6)
    torch.set_num_threads(1)
    act = torch.nn.Tanh if spec.activation == 'tanh' else torch.nn.Sigmoid
    layers = []
    for i, (a, b) in enumerate(zip(spec.layers, spec.layers[1:])):
        layers.append(torch.nn.Linear(a, b, dtype=torch.float64))
        if i < len(spec.layers) - 2:
            layers.append(act())
    model = torch.nn.Sequential(*layers)
    opt = torch.optim.SGD(model.parameters(), lr=spec.learning_rate)
    torch_us = []
    for x, t in zip(torch.from_numpy(xs), torch.from_numpy(ts)):
        start = time.perf_counter()
        for _ in range(spec.steps_per_sample):
            opt.zero_grad()
            loss = 0.5 * ((model(x) - t) ** 2).sum()
            loss.backward()
            opt.step()
        with torch.no_grad():
            model(x)
        torch_us.append((time.perf_counter() - start) * 1e6)
    return np.array(numpy_us), np.array(torch_us)


def main(argv=None) -> int:
    check_dds_profile()
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ['_pong']:
        return pong()
    if argv[:1] == ['_timer']:     # bench motor's concurrent bare timer: prints its late fraction
        print(bare_timer_late_fraction(float(argv[1]), int(argv[2])))
        return 0
    if argv[:1] == ['robustness']:  # its own options (fda_experiments.robustness)
        return robustness.main(argv[1:])
    ap = argparse.ArgumentParser(prog='bench.sh', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest='what', required=True)
    g = sub.add_parser('graph', help='lock-step steps/s vs bare round trips/s')
    g.add_argument('--steps', type=int, default=5000)
    g.add_argument('--round-trips', type=int, default=5000)
    g.add_argument('--repeats', type=int, default=3)
    g.add_argument('--foxglove', action='store_true',
                   help='also: the speed with run.sh --foxglove and no client against without')
    r = sub.add_parser('realtime', help='deadline misses vs bare timer late ticks')
    r.add_argument('--steps', type=int, default=10000)
    r.add_argument('--rates', type=float, nargs='+', default=[100.0, 1000.0])
    g = sub.add_parser('regulator', help='per-law compute per step; numpy vs torch '
                       'estimator; case 4: compute, LM vs scipy, memory')
    g.add_argument('--scenario', default='s4_1_1_1_abrupt')
    g.add_argument('--steps', type=int, default=2000)
    g.add_argument('--samples', type=int, default=2000)
    g.add_argument('--skip-case1', action='store_true', help='only the case-4 section')
    g.add_argument('--repeats', type=int, default=3, help='case-1 runs per law')
    g.add_argument('--cpu-affinity', default='auto', metavar='auto|off|CPU',
                   help='pin the bench process as run.sh pins a real-time regulator '
                        '(default: %(default)s)')
    g.add_argument('--case4-steps', type=int, default=None,
                   help=f'steps of the {CASE4_SCENARIO} run (default: its own, 500)')
    g.add_argument('--case4-runs', type=int, default=3,
                   help='identical runs; per-step compute is their per-step median')
    g.add_argument('--case4-windows', type=int, default=400,
                   help='window fits compared with scipy (evenly spaced subsample)')
    g.add_argument('--case4-repeats', type=int, default=3,
                   help='timed runs per window fit and solver (the minimum is kept)')
    g.add_argument('--memory-steps', type=int, default=100000,
                   help='regulator steps of the RSS-growth check')
    t = sub.add_parser('tune', help='replay scorer of tune.sh: steps x grid points/s per core')
    t.add_argument('--scenario', default='s6_2_1_1_anticipated_then_combined')
    t.add_argument('--steps', type=int, default=20000)
    t.add_argument('--points', type=int, default=64)
    t.add_argument('--repeats', type=int, default=3)
    sub.add_parser('robustness', help='bounded seeds and RMS of every accommodated scenario x '
                   'law under several OpenBLAS kernels (--quick, --seeds N, --kernels K,...)')
    m = sub.add_parser('motor', help='hardware mode at 100 Hz: deadline misses vs bare timer')
    m.add_argument('--scenario', default='s5_2_constant_1200rpm')
    m.add_argument('--law', default='first', choices=('nominal', 'first', 'corrective'))
    m.add_argument('--steps', type=int, default=5000)
    m.add_argument('--repeats', type=int, default=1)
    m.add_argument('--cpu-affinity', default='auto', metavar='auto|off|CPU',
                   help='scripts/run.sh --cpu-affinity of the graph run (default: %(default)s)')
    args = ap.parse_args(argv)
    {'graph': bench_graph, 'realtime': bench_realtime, 'motor': bench_motor,
     'regulator': bench_regulator, 'tune': bench_tune}[args.what](args)
    return 0


if __name__ == '__main__':
    sys.exit(main())
