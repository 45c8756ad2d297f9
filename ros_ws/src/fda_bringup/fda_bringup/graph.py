"""The FDA node graph of a run: its nodes, their ROS parameters, and how to start them."""
from __future__ import annotations

import math
import os
import pathlib
import shutil
from dataclasses import dataclass

import yaml
from ament_index_python.packages import get_package_prefix
from fda_core.errors import FdaError
from fda_ros.parameters import read_params_file
from fda_ros.topics import (COMMAND, COMMANDS, DIAGNOSIS_STATUS, JOINT_STATES, PLANT_OUTPUT,
                            PLANT_TRUTH, TYPES)


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: ROS package, executable, node name; ``command_path``: the node
    is on the path from a sample y(k) to its command u(k) in real time (the detector is not:
    the real-time regulator takes the newest fault status)."""

    package: str
    executable: str
    name: str
    command_path: bool = False


NODES = (
    NodeSpec('fda_bringup', 'recorder', 'recorder'),
    NodeSpec('fda_diagnosis', 'detector', 'detector'),
    NodeSpec('fda_diagnosis', 'diagnosis', 'diagnosis'),
    NodeSpec('fda_regulator', 'regulator', 'regulator', command_path=True),
    NodeSpec('fda_plant', 'plant', 'plant', command_path=True),
)


# Hardware mode: a bridge stands where the plant stands, in front of a ros2_control driver (a
# simulated one here, or the user's): the motor bridge of chapter V, or the generic bridge of a
# bridge params file (scenario block hardware).
MOTOR_BRIDGE = NodeSpec('fda_plant', 'motor_bridge', 'motor_bridge', command_path=True)
BRIDGE = NodeSpec('fda_plant', 'bridge', 'bridge', command_path=True)
DRIVERS = {'dc_motor': NodeSpec('fda_plant', 'motor_driver', 'motor_driver', command_path=True),
           'pendulum': NodeSpec('fda_plant', 'pendulum_driver', 'pendulum_driver',
                                command_path=True)}
BRIDGE_NAMES = (MOTOR_BRIDGE.name, BRIDGE.name)
# The live view (run.sh --foxglove): off the command path, it subscribes only for a client.
FOXGLOVE = NodeSpec('fda_bringup', 'foxglove_bridge', 'foxglove_bridge')


def hardware_nodes(hardware, *, driver: bool = True) -> tuple:
    """The bridge of ``hardware`` (fda_plant.spec.HardwareSpec) and, with ``driver``, its
    simulated driver."""
    bridge = BRIDGE if hardware.bridge else MOTOR_BRIDGE
    return (bridge,) + ((DRIVERS[hardware.driver],) if driver and hardware.driver else ())


def graph_nodes(*, diagnosis: bool, hardware=None, driver: bool = True,
                inject=(), foxglove: bool = False) -> tuple:
    """The nodes of a run: the diagnosis node only with the multiple-model FDA (chapter VI);
    with ``hardware`` (fda_plant.spec.HardwareSpec) its bridge (and, with ``driver``, the
    simulated driver) instead of the plant; a relay for each of ``inject``
    (fda_bringup.inject.InjectSpec), on the command path when its topic is; with ``foxglove``
    the live view's bridge."""
    nodes = tuple(n for n in NODES if diagnosis or n.name != 'diagnosis')
    if hardware is not None:
        nodes = tuple(n for n in nodes if n.name != 'plant') + hardware_nodes(
            hardware, driver=driver)
    relays = tuple(NodeSpec('fda_bringup', 'relay', spec.relay,
                            command_path=spec.topic in (COMMAND, PLANT_OUTPUT))
                   for spec in inject)
    return nodes + relays + ((FOXGLOVE,) if foxglove else ())


def cpu_affinity(nodes, setting: str, *, cpus=None) -> dict | None:
    """Which CPUs each node process may run on, for ``--cpu-affinity`` (real time only).

    On a VM, one virtual CPU at a time stalls for tens of milliseconds (the host runs something
    else); a process on it stalls with it. The command path crosses three processes in the
    hardware mode (driver, bridge, regulator, bridge, driver): spread over both CPUs it misses
    a deadline when either CPU stalls, and then keeps missing while the other works off what
    queued. Pinned to one CPU it stalls only with that CPU, and as a whole, and the other CPU
    keeps the recorder and the detector out of its way. ros2_control's controller manager has
    the same knob (``cpu_affinity``).

    Parameters
    ----------
    nodes : sequence of NodeSpec
        The graph (see :func:`graph_nodes`).
    setting : str
        ``'off'``: no pinning; ``'auto'``: the command path on the highest CPU this process
        may use, the other nodes on the rest (no pinning with a single CPU); an integer: the
        command path on that CPU, the rest elsewhere.
    cpus : set of int or None
        The CPUs available (default: this process's affinity).

    Returns
    -------
    dict or None
        Node name to the set of CPUs, or None for no pinning.

    Raises
    ------
    ValueError
        If ``setting`` is none of the above or names a CPU that is not available.
    """
    available = set(os.sched_getaffinity(0) if cpus is None else cpus)
    chosen = command_path_cpu(setting, cpus=available)
    if chosen is None:
        return None
    rest = (available - {chosen}) or {chosen}
    return {n.name: ({chosen} if n.command_path else rest) for n in nodes}


def command_path_cpu(setting: str, *, cpus=None) -> int | None:
    """The CPU ``--cpu-affinity`` ``setting`` puts the command path on (see
    :func:`cpu_affinity`), or None for no pinning.

    Raises
    ------
    ValueError
        If ``setting`` is not auto, off or an available CPU number.
    """
    available = set(os.sched_getaffinity(0) if cpus is None else cpus)
    if setting == 'off':
        return None
    if setting == 'auto':
        return max(available) if len(available) > 1 else None
    try:
        chosen = int(setting)
    except ValueError:
        raise ValueError(f'--cpu-affinity: expected auto, off or a CPU number, got '
                         f'{setting!r}') from None
    if chosen not in available:
        raise ValueError(f'--cpu-affinity: CPU {chosen} is not available (this process '
                         f'may use {sorted(available)})')
    return chosen


def hardware_params(scenario, *, scenario_file: str, driver: bool) -> dict:
    """ROS params of the bridge (and the simulated driver) of ``scenario``'s hardware block.

    The motor (no bridge file): the scenario's period and voltage limits; a slew limit of 5000
    V/s (50 V a sample at 100 Hz: the nominal controller's first step to speed must pass, or
    the start-up lag trips the detector); the stale alarm and the command watchdog after
    max(5, 0.3 s) periods, since this kind of VM pauses for 50-60 ms at times. A bridge file
    states all of that itself; the pendulum driver takes the scenario's seed, the file's rate
    and ``hardware.driver_params``."""
    hardware = scenario.hardware
    if hardware.bridge:
        params = {BRIDGE.name: {'ros__parameters': {'config': hardware.bridge}}}
        if driver and hardware.driver == 'pendulum':
            params['pendulum_driver'] = {'ros__parameters': {
                'rate': 1.0 / hardware.file.config.period, 'seed': int(scenario.run.seed),
                **hardware.driver_params}}
    else:
        rate = 1.0 / scenario.run.period
        params = {MOTOR_BRIDGE.name: {'ros__parameters': {
            'period': float(scenario.run.period), 'units': 'rpm', 'rate_limit': 5000.0,
            'v_min': float(scenario.plant.u_limits[0]),
            'v_max': float(scenario.plant.u_limits[1]),
            'stale_periods': max(5, math.ceil(0.3 * rate)),
            'command_timeout_periods': max(5, math.ceil(0.3 * rate)),
            'joint_states_topic': JOINT_STATES, 'command_topic': COMMANDS}}}
        if driver:
            params['motor_driver'] = {'ros__parameters': {'scenario': scenario_file,
                                                          'rate': float(rate)}}
    # the regulator answers y(k) at once, with the newest fault status it has: a sample's
    # command then crosses two hops (bridge, regulator) instead of three within the period
    params['regulator'] = {'ros__parameters': {'wait_for_fault_status': False}}
    return params


def driver_topics(hardware) -> list:
    """The driver's topics as the recorder's ``extra_topics`` entries (``topic=type``)."""
    state, command, kind = JOINT_STATES, COMMANDS, 'joint'
    if hardware.file is not None:
        state = hardware.file.state_topic or state
        command = hardware.file.command_topic or command
        kind = hardware.file.config.source
    state_type = ('sensor_msgs/msg/JointState' if kind == 'joint'
                  else 'std_msgs/msg/Float64MultiArray')
    return [f'{state}={state_type}', f'{command}=std_msgs/msg/Float64MultiArray']


def node_params(*, scenario_file: str, bag: str | None, steps: int, mode: str,
                diagnosis: bool = False, hardware=None, driver_topics=()) -> dict:
    """ROS params YAML content (``--ros-args --params-file``) for every node of a run;
    ``hardware``: the params of :func:`hardware_params` (the bridge replaces the plant),
    ``driver_topics``: what of the driver the recorder records too (:func:`driver_topics`)."""
    # detector, regulator (+ diagnosis) (+ recorder) listen to plant/output
    plant_subscribers = 2 + (1 if diagnosis else 0) + (1 if bag else 0)
    params = {
        'plant': {'ros__parameters': {'scenario': scenario_file, 'mode': mode,
                                      'expected_subscribers': plant_subscribers}},
        'detector': {'ros__parameters': {'scenario': scenario_file}},
        # real time: the regulator answers y(k) at once with the newest fault status, so the
        # detector is off the sample-to-command path (lock-step keeps the strict contract)
        'regulator': {'ros__parameters': {'scenario': scenario_file,
                                          'wait_for_fault_status': mode != 'realtime'}},
    }
    if diagnosis:
        params['diagnosis'] = {'ros__parameters': {'scenario': scenario_file}}
    if hardware is not None:
        del params['plant']
        for name, node in hardware.items():
            params.setdefault(name, {'ros__parameters': {}})['ros__parameters'].update(
                node['ros__parameters'])
    if bag:
        topics = [t for t in TYPES if (diagnosis or t != DIAGNOSIS_STATUS)
                  and (hardware is None or t != PLANT_TRUTH)]   # no truth from hardware
        recorder = {'bag': bag, 'steps': steps, 'topics': topics, 'scenario': scenario_file}
        if hardware is not None and driver_topics:
            recorder['extra_topics'] = list(driver_topics)
            # both are volatile (as a ros2_control driver has them): the bridge starts once the
            # recorder listens to them as well
            bridge = next(name for name in BRIDGE_NAMES if name in hardware)
            params[bridge]['ros__parameters'].update(
                {'expected_command_subscribers': 2, 'expected_state_subscribers': 2})
        params['recorder'] = {'ros__parameters': recorder}
    return params


def merge_ros_params(params: dict, path) -> dict:
    """``params`` (node -> ros__parameters) with a user's ROS params YAML ``path`` over it,
    node by node and parameter by parameter: e.g. a real driver's joint name and topics for
    ``motor_bridge``. Raises FdaError naming the file on anything but that layout."""
    user = read_params_file(str(path))   # unreadable, not YAML, not that layout: FdaError
    for name, node in user.items():
        values = node.get('ros__parameters') if isinstance(node, dict) else None
        if not isinstance(name, str) or not isinstance(values, dict) or len(node) != 1:
            raise FdaError(f'{path}: {name}: expected {{ros__parameters: {{name: value}}}}')
    return merge_params(params, user)


def merge_params(params: dict, over: dict) -> dict:
    """``params`` with ``over`` (both node -> {'ros__parameters': {...}}) over it, node by
    node and parameter by parameter; neither is changed."""
    merged = {name: {'ros__parameters': dict(node['ros__parameters'])}
              for name, node in params.items()}
    for name, node in over.items():
        merged.setdefault(name, {'ros__parameters': {}})['ros__parameters'].update(
            node['ros__parameters'])
    return merged


def write_params(path: pathlib.Path, params: dict) -> None:
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def node_command(spec: NodeSpec, params_file: str, remaps=()) -> list[str]:
    """How a ROS user starts the node: ``ros2 run`` where it exists, else the installed exe;
    ``remaps``: rules passed on as ``-r`` (node-scoped ones reach only their node). A node
    whose name is not its executable's (a relay of fda_bringup.inject) is renamed."""
    ros_args = ['--ros-args', '--params-file', params_file]
    if spec.name != spec.executable:
        ros_args += ['-r', f'__node:={spec.name}']
    for rule in remaps:
        ros_args += ['-r', rule]
    if shutil.which('ros2') and os.environ.get('FDA_NO_ROS2_RUN') != '1':
        return ['ros2', 'run', spec.package, spec.executable] + ros_args
    exe = pathlib.Path(get_package_prefix(spec.package)) / 'lib' / spec.package / spec.executable
    return [str(exe)] + ros_args
