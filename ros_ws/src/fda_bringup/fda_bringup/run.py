"""Run a scenario through the node graph and write the run folder.

runs/<scenario>-<timestamp>/ holds scenario.yaml (resolved), params.yaml (ROS params of every
node), bag/ (rosbag2, MCAP), summary.json and plots/*.png.
"""
from __future__ import annotations

import argparse
import datetime
import functools
import os
import pathlib
import signal
import subprocess
import sys
import time

import rclpy
from fda_core.config import MODES, Fields
from fda_core.errors import FdaError, ScenarioError, command_exit
from fda_core.progress import Progress
from fda_diagnosis.detector_node import DetectorNode
from fda_diagnosis.detectors import scenario_detector
from fda_diagnosis.diagnosis import DiagnosisCore, replay_signatures
from fda_diagnosis.diagnosis_node import DiagnosisNode
from fda_plant.bridge_node import BridgeNode
from fda_plant.build import make_plant
from fda_plant.motor_driver_node import MotorDriverNode
from fda_plant.pendulum_driver_node import PendulumDriverNode
from fda_plant.plant_node import PlantNode
from fda_regulator.regulator import Regulator
from fda_regulator.regulator_node import RegulatorNode
from fda_regulator.spec import LAWS
from fda_ros.executor import make_executor
from fda_ros.node_main import check_dds_profile, freeze_heap
from rclpy.executors import ExternalShutdownException

from .bag import read_progress
from .foxglove_bridge import DEFAULT_HOST, DEFAULT_PORT
from .foxglove_bridge_node import FoxgloveBridgeNode
from .graph import (cpu_affinity, driver_topics, graph_nodes, hardware_params, merge_params,
                    merge_ros_params, node_command, node_params, write_params)
from .inject import (InjectSpec, inject_report, merge_inject, parse_inject_option, relay_params,
                     relay_remaps)
from .recorder_node import RecorderNode
from .relay_node import RelayNode
from .scenario import Scenario, dump_scenario, load_params_file, load_scenario
from .simulate import compute_saving
from .summary import plot_run, run_arrays, summarize, table, write_summary


def scenario_dirs() -> list[pathlib.Path]:
    """Where scenario names are looked up: $FDA_ROOT/scenarios, then the installed share."""
    dirs = []
    if os.environ.get('FDA_ROOT'):
        dirs.append(pathlib.Path(os.environ['FDA_ROOT']) / 'scenarios')
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(pathlib.Path(get_package_share_directory('fda_bringup')) / 'scenarios')
    except (ImportError, LookupError, ValueError):
        pass
    return dirs


def resolve_scenario(name_or_path: str) -> pathlib.Path:
    """A scenario path, or a name looked up in :func:`scenario_dirs` (with or without .yaml)."""
    path = pathlib.Path(name_or_path)
    if os.sep in name_or_path or (path.suffix in ('.yaml', '.yml') and path.exists()):
        return path  # a path; load_scenario reports it if it cannot be read
    for folder in scenario_dirs():
        for candidate in (folder / name_or_path, folder / f'{name_or_path}.yaml'):
            if candidate.is_file():
                return candidate
    known = sorted({p.stem for d in scenario_dirs() if d.is_dir() for p in d.glob('*.yaml')})
    raise ScenarioError(f'no scenario named {name_or_path!r}; known: {", ".join(known)}',
                        path=name_or_path)


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='run.sh', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--scenario', default='s6_2_1_1_anticipated_then_combined',
                    help='scenario name (scenarios/NAME.yaml) or path (default: %(default)s)')
    ap.add_argument('--out', default=None, help='run folder (default: runs/<scenario>-<time>)')
    ap.add_argument('--mode', choices=MODES, default=None, help='override the scenario mode')
    how = ap.add_mutually_exclusive_group()
    how.add_argument('--in-process', dest='processes', action='store_false',
                     help='all nodes in this process, one executor (default)')
    how.add_argument('--processes', dest='processes', action='store_true',
                     help='each node its own process, started as a ROS user starts it')
    ap.add_argument('--law', choices=LAWS, default=None, help='override regulator.law')
    ap.add_argument('--seed', type=int, default=None, help='override the seed')
    ap.add_argument('--steps', type=int, default=None, help='override the number of steps')
    ap.add_argument('--no-plots', action='store_true', help='skip plots/*.png')
    ap.add_argument('--no-saving', action='store_true',
                    help='chapter VI: skip the offline timing of what the bank saves '
                         '(compute_saving_vs_unanticipated: 14 offline runs)')
    ap.add_argument('--no-bank', action='store_true',
                    help='diagnosis without the post-failure bank: every alarm unanticipated')
    ap.add_argument('--timeout', type=float, default=None,
                    help='give up after this many seconds (default: generous, from the steps)')
    ap.add_argument('--hardware', action='store_true',
                    help='hardware mode: the bridge instead of the plant, in front of a '
                    'ros2_control driver (chapter V\'s motor bridge on joint_states / '
                    'voltage_controller/commands, or the scenario\'s hardware.bridge file); '
                    'real time')
    ap.add_argument('--no-driver', action='store_true',
                    help='with --hardware: do not start the simulated driver (your '
                    'ros2_control driver serves those topics)')
    ap.add_argument('--ros-params', default=None, metavar='FILE',
                    help='ROS params YAML (node: {ros__parameters: ...}) merged over the ones '
                    'the run generates, e.g. motor_bridge joint, joint_states_topic, '
                    'command_topic, v_min, v_max for your motor driver')
    ap.add_argument('--cpu-affinity', default='auto', metavar='auto|off|CPU',
                    help='real time with --processes: pin the nodes from a sample to its '
                    'command (plant or bridge and driver, regulator) to one CPU and the others '
                    'to the rest; auto: the highest CPU (default: %(default)s)')
    ap.add_argument('--inject', action='append', default=[], metavar='TOPIC:drop=F,max_delay=N',
                    help='a relay on TOPIC (regulator/command, plant/output, '
                    'diagnosis/fault_status, diagnosis/status) drops each message with '
                    'probability F and delays the others by 0..N periods (optionally '
                    ',seed=S); repeatable; replaces the scenario\'s inject entry of that topic')
    ap.add_argument('--foxglove', nargs='?', type=int, const=DEFAULT_PORT, default=None,
                    metavar='PORT', help='serve the running graph to Foxglove over its '
                    'WebSocket protocol on PORT (default %(const)s); open '
                    'ws://HOST:PORT in Foxglove and import docs/foxglove/fda.json')
    ap.add_argument('--foxglove-host', default=DEFAULT_HOST, metavar='HOST',
                    help='address the live view binds to (default: %(default)s, this machine '
                    'only)')
    ap.add_argument('--params', default=None, metavar='FILE',
                    help='YAML mapping of dotted scenario fields to values (e.g. the params.yaml '
                    'of scripts/tune.sh), applied over the scenario; the flags above win')
    ap.set_defaults(processes=False)
    return ap.parse_args(argv)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    # Ctrl-C and `kill` stop a run cleanly even where the shell started us with SIGINT ignored.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    args = parse_args(argv)
    return command_exit(execute, args)


def execute(args: argparse.Namespace) -> int:
    """Run the scenario ``args`` name through the node graph and write its run folder.

    Returns the exit code: 0, 1 if the run failed or stopped early, 130 if interrupted; a bad
    scenario, flag or ``--out`` raises :class:`FdaError`.
    """
    check_dds_profile()
    scenario, source = load_run_scenario(args)
    preflight(scenario)
    run_dir, params_file = write_run_folder(args, scenario, source)
    bag = run_dir / 'bag'
    timeout = args.timeout or 60.0 + scenario.run.steps * max(scenario.run.period, 0.005) * 4
    nodes = graph_nodes(diagnosis=scenario.diagnosis.enabled, hardware=_hardware(args, scenario),
                        driver=not args.no_driver, inject=scenario.inject,
                        foxglove=args.foxglove is not None)
    remaps = relay_remaps(scenario.inject, [n.name for n in nodes])
    pinned, how = _placement(args, scenario, nodes)
    injected = ''.join(f', {s.topic} drop {s.drop:g} delay 0-{s.max_delay}'
                       for s in scenario.inject)
    print(f'[run] {scenario.run.name}: {scenario.run.steps} steps, {scenario.run.mode}, {how}, '
          f'law {scenario.regulator.law}, seed {scenario.run.seed}{injected} -> {run_dir}',
          flush=True)
    if args.foxglove is not None:
        print(f'[run] live view: ws://{args.foxglove_host}:{args.foxglove} (Foxglove: Open '
              f'connection > Foxglove WebSocket; layout docs/foxglove/fda.json)', flush=True)
    start = time.monotonic()
    with Progress(scenario.run.steps, desc=f'run {scenario.run.name}', unit='step') as shown:
        if args.processes:
            code = run_processes(params_file, run_dir, timeout, nodes=nodes, affinity=pinned,
                                 remaps=remaps, progress=shown)
        else:
            code = run_in_process(params_file, timeout, nodes=nodes, remaps=remaps,
                                  progress=shown)
    wall = time.monotonic() - start
    (run_dir / 'progress').unlink(missing_ok=True)   # the recorder's count, shown above
    if not (bag / 'metadata.yaml').exists():
        print(f'error: the run left no finalized bag in {bag}', file=sys.stderr)
        return code or 1
    summary = write_results(args, scenario, run_dir, wall)
    print(table(summary))
    print(f'[run] wrote {run_dir}')
    if summary['steps'] < scenario.run.steps:
        print(f'[run] stopped early: {summary["steps"]} of {scenario.run.steps} steps',
              file=sys.stderr)
        return code or 1
    return code


def load_run_scenario(args: argparse.Namespace) -> tuple[Scenario, pathlib.Path]:
    """The scenario ``args`` name with the overrides of the flags and the params file, and the
    file it was read from; raises :class:`FdaError` for a flag the scenario cannot take."""
    overrides = {k: v for k, v in (('regulator.law', args.law), ('seed', args.seed),
                                   ('steps', args.steps), ('mode', args.mode)) if v is not None}
    if args.no_bank:
        overrides['diagnosis.use_bank'] = False
    sources = {}
    if args.params:
        from_file = load_params_file(args.params)
        # an error in a field the params file set names the params file
        sources = {k: str(args.params) for k in from_file if k not in overrides}
        overrides = {**from_file, **overrides}
    source = resolve_scenario(args.scenario)
    if args.inject:
        options = [parse_inject_option(text) for text in args.inject]
        for text, entry in zip(args.inject, options):   # errors name the flag, not the file
            InjectSpec.from_mapping(entry, Fields(f'--inject {text}'), 'inject')
        own = load_scenario(source, overrides=overrides, override_sources=sources).raw
        overrides['inject'] = merge_inject(own['inject'], options)
    if args.hardware:
        if args.mode == 'lockstep':
            raise FdaError('--hardware runs in real time: the driver samples the motor on its '
                           'own clock (drop --mode lockstep)')
        overrides['mode'] = 'realtime'
    elif args.no_driver:
        raise FdaError('--no-driver goes with --hardware')
    scenario = load_scenario(source, overrides=overrides, override_sources=sources)
    if args.hardware and not scenario.hardware.available:
        raise ScenarioError(f'--hardware needs a bridge: a {scenario.plant.model!r} plant '
                            f'takes a bridge params file here (the motor bridge is for '
                            f'dc_motor plants)', path=str(source), field='hardware.bridge')
    return scenario, source


def _hardware(args: argparse.Namespace, scenario: Scenario):
    """What stands for the plant: the scenario's hardware block with --hardware, else None."""
    return scenario.hardware if args.hardware else None


def write_run_folder(args: argparse.Namespace, scenario: Scenario,
                     source: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path]:
    """Create the run folder (``--out`` or runs/<scenario>-<time>) with scenario.yaml (the
    resolved scenario) and params.yaml (every node's ROS parameters); returns the folder and
    params.yaml. Raises :class:`FdaError` if the folder holds a bag already."""
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S-%f')
    root = pathlib.Path(os.environ.get('FDA_ROOT', '.'))
    run_dir = (pathlib.Path(args.out) if args.out
               else root / 'runs' / f'{scenario.run.name}-{stamp}')
    if (run_dir / 'bag').exists():
        raise FdaError(f'{run_dir}/bag exists already: choose another --out')
    run_dir.mkdir(parents=True, exist_ok=True)
    scenario_file = run_dir / 'scenario.yaml'
    scenario_file.write_text(f'# resolved from {source}\n' + dump_scenario(scenario))
    bag = run_dir / 'bag'
    hardware = None
    if args.hardware:
        hardware = hardware_params(scenario, scenario_file=str(scenario_file.resolve()),
                                   driver=not args.no_driver)
    params = node_params(scenario_file=str(scenario_file.resolve()), bag=str(bag.resolve()),
                         steps=scenario.run.steps, mode=scenario.run.mode,
                         diagnosis=scenario.diagnosis.enabled, hardware=hardware,
                         driver_topics=driver_topics(scenario.hardware) if hardware else ())
    params['recorder']['ros__parameters']['progress_file'] = str((run_dir / 'progress').resolve())
    if scenario.inject:
        (run_dir / 'relays').mkdir(exist_ok=True)
        names = [n.name for n in graph_nodes(diagnosis=scenario.diagnosis.enabled,
                                             hardware=_hardware(args, scenario),
                                             driver=not args.no_driver)]
        params = merge_params(params, relay_params(
            scenario.inject, names, period=scenario.run.period, mode=scenario.run.mode,
            counts_dir=str((run_dir / 'relays').resolve())))
    if args.foxglove is not None:
        params['foxglove_bridge'] = {'ros__parameters': {'host': args.foxglove_host,
                                                         'port': args.foxglove}}
    if args.ros_params:
        params = merge_ros_params(params, args.ros_params)
    params_file = run_dir / 'params.yaml'
    write_params(params_file, params)
    return run_dir, params_file


def _placement(args: argparse.Namespace, scenario: Scenario, nodes) -> tuple[dict | None, str]:
    """Where the nodes run: the CPUs each process is pinned to (None: not pinned) and the
    words the start line says it with."""
    how = 'processes' if args.processes else 'in-process'
    if args.hardware:
        bridge = 'bridge' if scenario.hardware.bridge else 'motor bridge'
        driven = bridge if args.no_driver else f'{bridge} + simulated driver'
        how += f', hardware mode ({driven})'
    pinned = None
    # auto pins in real time only; a CPU named on the command line pins in lock-step too
    if args.processes and (scenario.run.mode == 'realtime' or args.cpu_affinity != 'auto'):
        try:
            pinned = cpu_affinity(nodes, args.cpu_affinity)
        except ValueError as err:
            raise FdaError(str(err)) from err
        if pinned:
            path = sorted({c for n in nodes if n.command_path for c in pinned[n.name]})
            how += f', command path on CPU {",".join(map(str, path))}'
    return pinned, how


def write_results(args: argparse.Namespace, scenario: Scenario, run_dir: pathlib.Path,
                  wall: float) -> dict:
    """summary.json and plots/*.png of the finished run in ``run_dir`` (``wall``: its wall
    time, s); returns the summary."""
    bag = run_dir / 'bag'
    arrays = run_arrays(bag)
    baseline = None
    if scenario.diagnosis.enabled and scenario.diagnosis.use_bank and not args.no_saving:
        # the cost the bank saves, against the same scenario with every alarm unanticipated
        baseline = compute_saving(scenario)
    summary = summarize(scenario, arrays, mode=scenario.run.mode, wall_s=wall,
                        bag=str(bag), baseline=baseline)
    if scenario.inject:
        summary['inject'] = inject_report(scenario.inject, run_dir / 'relays')
    write_summary(run_dir / 'summary.json', summary)
    if not args.no_plots and len(arrays['step']):
        if arrays['diagnosed']:
            arrays['signatures'] = replay_signatures(scenario.detection_setup, arrays['y'],
                                                     arrays['u_applied'])
        plot_run(arrays, summary, run_dir / 'plots')
    return summary


def preflight(scenario) -> None:
    """Build every node's core once, before the run folder exists: what the scenario file only
    names (NN model files, bank controllers) is read here, so a bad one is an error of the
    user's scenario file (exit code 2) rather than of a node started from the run folder."""
    make_plant(scenario.plant_setup)
    scenario_detector(scenario.detection_setup)
    Regulator(scenario.regulator_setup)
    if scenario.diagnosis.enabled:
        DiagnosisCore(scenario.detection_setup)


def make_node(spec):
    """The node of graph node ``spec`` (a NodeSpec of :mod:`fda_bringup.graph`), in this
    process."""
    classes = {'recorder': RecorderNode, 'detector': DetectorNode, 'diagnosis': DiagnosisNode,
               'regulator': RegulatorNode, 'plant': PlantNode, 'motor_bridge': BridgeNode,
               'bridge': functools.partial(BridgeNode, name='bridge'),
               'motor_driver': MotorDriverNode, 'pendulum_driver': PendulumDriverNode,
               'foxglove_bridge': FoxgloveBridgeNode}
    if spec.executable == 'relay':
        return RelayNode(spec.name)
    if spec.name not in classes:
        raise ValueError(f'unknown node {spec.name!r}')
    return classes[spec.name]()


def run_in_process(params_file: pathlib.Path, timeout: float, *, nodes=None, remaps=(),
                   progress: Progress | None = None) -> int:
    """All ``nodes`` (NodeSpecs; default: the simulated graph without the diagnosis) in this
    process, one executor (see fda_ros.executor); ``remaps``: rules for ``-r``; ``progress``
    shows the steps recorded."""

    specs = graph_nodes(diagnosis=False) if nodes is None else nodes
    args = ['--ros-args', '--params-file', str(params_file)]
    for rule in remaps:
        args += ['-r', rule]
    rclpy.init(args=args)
    nodes = []
    try:
        for spec in specs:
            nodes.append(make_node(spec))
        recorder = nodes[0]
        if not spin_until_recorded(nodes, recorder, timeout, progress=progress):
            print(f'error: run timed out after {timeout:.0f} s; missing: '
                  f'{recorder.completion.missing()}', file=sys.stderr)
            return 1
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        print('[run] interrupted: finalizing the bag', file=sys.stderr)
        return 130
    finally:
        close_nodes(nodes)
        rclpy.try_shutdown()


def spin_until_recorded(nodes, recorder, timeout: float, *,
                        progress: Progress | None = None) -> bool:
    """Spin ``nodes`` in one executor until ``recorder`` has every step; False on timeout."""
    executor = make_executor()
    for node in nodes:
        executor.add_node(node)
    freeze_heap()
    deadline = time.monotonic() + timeout
    completion = recorder.completion
    try:
        while rclpy.ok() and not recorder.finished:
            executor.spin_once(timeout_sec=0.1)
            if progress is not None and completion is not None:
                progress.set(completion.steps_done)
            if time.monotonic() > deadline:
                return False
        return True
    finally:   # before the nodes go: its wait set refers to their entities
        executor.shutdown()


def close_nodes(nodes) -> None:
    """Destroy ``nodes`` in reverse order, closing first those that own a file (the recorder
    finalizes its bag)."""
    for node in reversed(nodes):
        close = getattr(node, 'close', None)
        if close is not None:
            close()
        node.destroy_node()


def run_processes(params_file: pathlib.Path, run_dir: pathlib.Path, timeout: float, *,
                  nodes=None, affinity: dict | None = None, remaps=(),
                  progress: Progress | None = None) -> int:
    """Each node in its own process; the recorder ends the run when it has every step.
    ``affinity``: node name to the CPUs its process may use (see
    :func:`fda_bringup.graph.cpu_affinity`); ``ros2 run`` passes it on to the node.
    ``remaps``: rules for ``-r``; ``progress`` shows the steps the recorder reports in
    ``run_dir/progress``."""
    logs = run_dir / 'logs'
    logs.mkdir(exist_ok=True)
    procs = {}
    interrupted = False
    try:
        for spec in (graph_nodes(diagnosis=False) if nodes is None else nodes):
            cmd = node_command(spec, str(params_file), remaps)
            with open(logs / f'{spec.name}.log', 'wb') as log:
                cpus = (affinity or {}).get(spec.name)
                procs[spec.name] = subprocess.Popen(
                    cmd, stdout=log, stderr=subprocess.STDOUT,
                    preexec_fn=(lambda c=cpus: os.sched_setaffinity(0, c)) if cpus else None)
        recorder = procs['recorder']
        deadline = time.monotonic() + timeout
        while recorder.poll() is None:
            for name, proc in procs.items():
                if name != 'recorder' and proc.poll() not in (None, 0):
                    print(f'error: node {name} exited with {proc.returncode}; see '
                          f'{logs}/{name}.log', file=sys.stderr)
                    _tail(logs / f'{name}.log')
                    recorder.send_signal(signal.SIGINT)
                    recorder.wait(timeout=10)
                    return 1
            if time.monotonic() > deadline:
                print(f'error: run timed out after {timeout:.0f} s', file=sys.stderr)
                return 1
            if progress is not None:
                progress.set(read_progress(run_dir / 'progress') or 0)
            time.sleep(0.05)
        if progress is not None:
            progress.set(read_progress(run_dir / 'progress') or 0)
        if recorder.returncode != 0:
            print(f'error: recorder exited with {recorder.returncode}', file=sys.stderr)
            _tail(logs / 'recorder.log')
            return 1
        return 0
    except KeyboardInterrupt:
        interrupted = True
        print('[run] interrupted: stopping every node, finalizing the bag', file=sys.stderr)
        return 130
    finally:
        _stop(procs, first_interrupted=interrupted)


def _stop(procs: dict, *, first_interrupted: bool) -> None:
    # SIGINT (Ctrl-C) is the clean stop of an rclpy node; escalate only if it is ignored.
    # After a terminal Ctrl-C every node got it already: give them time before repeating it.
    if first_interrupted:
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(p.poll() is None for p in procs.values()):
            time.sleep(0.05)
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs.values():
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _tail(path: pathlib.Path, lines: int = 15) -> None:
    try:
        text = path.read_text(errors='replace').splitlines()[-lines:]
    except OSError:
        return
    for line in text:
        print(f'    {line}', file=sys.stderr)


if __name__ == '__main__':
    sys.exit(main())
