"""Benchmarks of the graph; they print figures (ratios measured in the same run), never assert.

  bench graph     lock-step steps/s of the multi-process graph (plant, detector, regulator,
                  recorder) against the bare rclpy round-trip rate between two processes
  bench realtime  deadline-miss rate of the graph in real-time mode at 100 Hz and 1 kHz against
                  the late-tick rate of a bare rclpy timer at the same rate
  bench regulator per-law p50/p99 compute time of one regulator step (in-process, no DDS), and
                  the numpy estimator's training step against a plain torch implementation
"""
from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

PONG_TOPIC, PING_TOPIC = 'bench/pong', 'bench/ping'


def _qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE)


def pong() -> int:
    """Echo every ping back: the far end of the bare round trip (stock rclpy, nothing else)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Float64MultiArray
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
    import rclpy
    from std_msgs.msg import Float64MultiArray
    proc = subprocess.Popen([sys.executable, '-m', 'fda_bringup.bench', '_pong'])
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
    import rclpy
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


def graph_run(*, steps: int, mode: str, processes: bool, rate: float | None = None) -> dict:
    """One run of the fault-free NARMA scenario through the graph; its summary.json."""
    with tempfile.TemporaryDirectory(prefix='fda-bench-') as tmp:
        scenario = pathlib.Path(tmp) / 'bench.yaml'
        text = (f'name: bench\nsteps: {steps}\nmode: {mode}\n'
                f'failures: []\n' + (f'period: {1.0 / rate}\n' if rate else ''))
        scenario.write_text(text)
        out = pathlib.Path(tmp) / 'run'
        args = ['--scenario', str(scenario), '--out', str(out), '--no-plots']
        args.append('--processes' if processes else '--in-process')
        # Runs in a child so that each one has a fresh rclpy context (same ROS_DOMAIN_ID).
        code = subprocess.call([sys.executable, '-m', 'fda_bringup.run'] + args,
                               stdout=subprocess.DEVNULL)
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


def bench_realtime(args) -> None:
    print(f'real-time mode, {args.steps} steps per rate; late tick = more than half a period '
          'late; deadline miss = command for step k not in by tick k+1')
    for rate in args.rates:
        late = bare_timer_late_fraction(rate, args.steps)
        row = [f'  {rate:6.0f} Hz | bare timer late ticks {100 * late:6.2f} %']
        for processes in (False, True):
            summary = graph_run(steps=args.steps, mode='realtime', processes=processes,
                                rate=rate)
            miss = summary['deadline_misses'] / summary['steps']
            own_late = summary['late_ticks'] / summary['steps']
            ratio = miss / late if late > 0 else float('inf') if miss > 0 else 0.0
            row.append(f'{"multi-process" if processes else "in-process"} misses '
                       f'{100 * miss:6.2f} % ({ratio:.2f}x), plant late ticks '
                       f'{100 * own_late:5.2f} %')
        print(' | '.join(row), flush=True)
    print('target: deadline-miss rate <= 1.5x the bare timer late-tick rate')


def bench_regulator(args) -> None:
    import numpy as np
    from fda_plant.scenario import load_scenario

    from .run import resolve_scenario
    from .simulate import simulate
    path = resolve_scenario(args.scenario)
    print(f'regulator compute per step, {path.stem}, {args.steps} steps (offline core, no DDS)')
    for law in ('nominal', 'first', 'corrective'):
        s = load_scenario(path, overrides={'regulator.law': law, 'steps': args.steps})
        out = simulate(s)
        start = max(out['estimator_start_step'], 0)
        us = out['compute_time'][start:] * 1e6
        print(f'  {law:10s} p50 {np.percentile(us, 50):7.1f} us  p99 {np.percentile(us, 99):7.1f} '
              f'us  (steps {start}..{args.steps - 1})')
    est = load_scenario(path).estimator
    numpy_us, torch_us = _estimator_step_times(est, args.samples)
    print(f'estimator {"-".join(map(str, est.layers))}, {est.steps_per_sample} back-propagation '
          f'steps per sample: numpy p50 {np.percentile(numpy_us, 50):.1f} us, plain torch p50 '
          f'{np.percentile(torch_us, 50):.1f} us (torch / numpy = '
          f'{np.percentile(torch_us, 50) / np.percentile(numpy_us, 50):.1f}x)')
    print('target: corrective law p99 <= 200 us')


def _estimator_step_times(spec, samples: int):
    import numpy as np
    import torch
    from fda_regulator.estimator import OnlineMlp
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
    from fda_plant.ros_common import check_dds_profile
    check_dds_profile()
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ['_pong']:
        return pong()
    ap = argparse.ArgumentParser(prog='bench.sh', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest='what', required=True)
    g = sub.add_parser('graph', help='lock-step steps/s vs bare round trips/s')
    g.add_argument('--steps', type=int, default=5000)
    g.add_argument('--round-trips', type=int, default=5000)
    g.add_argument('--repeats', type=int, default=3)
    r = sub.add_parser('realtime', help='deadline misses vs bare timer late ticks')
    r.add_argument('--steps', type=int, default=10000)
    r.add_argument('--rates', type=float, nargs='+', default=[100.0, 1000.0])
    g = sub.add_parser('regulator', help='per-law compute per step; numpy vs torch estimator')
    g.add_argument('--scenario', default='s4_1_1_1_abrupt')
    g.add_argument('--steps', type=int, default=2000)
    g.add_argument('--samples', type=int, default=2000)
    args = ap.parse_args(argv)
    {'graph': bench_graph, 'realtime': bench_realtime,
     'regulator': bench_regulator}[args.what](args)
    return 0


if __name__ == '__main__':
    sys.exit(main())
