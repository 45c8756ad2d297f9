"""Node-side helpers shared by the FDA nodes (this module imports rclpy; the core does not)."""
from __future__ import annotations

import gc
import os
import pathlib
import signal
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

from fda_core.errors import FdaError, ParameterError
from .executor import make_executor
from .topics import QUEUE_DEPTH

# Reliable, and transient-local so that a sample published before a subscription has matched
# (start-up: the detector's first status may beat the recorder's match) still reaches it.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)

# Commands (regulator/command) also offer a deadline and an automatic liveliness lease, so the
# plant can watch its regulator with QoS events. A subscriber's requested deadline and lease
# must be at least the offered ones, or the two do not match: the plant requests longer ones
# (command_qos(deadline=..., lease=...)); the recorder requests none (infinite), which matches.
# Their cost: Fast DDS restarts both timers on every sample, about 8 % of the in-process
# lock-step speed and within the noise of the multi-process one.
COMMAND_DEADLINE = 0.1   # s, offered by every command publisher
COMMAND_LEASE = 1.0      # s, offered by every command publisher


def command_qos(*, deadline: float = COMMAND_DEADLINE,
                lease: float = COMMAND_LEASE) -> QoSProfile:
    """The QoS of regulator/command: :data:`RELIABLE` with a deadline and a liveliness lease
    (s). Publishers use the defaults; the watching plant passes values >= them. A publisher
    without them (plain :data:`RELIABLE`) offers neither and does not match the plant."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      deadline=Duration(seconds=max(deadline, COMMAND_DEADLINE)),
                      liveliness=LivelinessPolicy.AUTOMATIC,
                      liveliness_lease_duration=Duration(seconds=max(lease, COMMAND_LEASE)))


# What ros2_control's joint_state_broadcaster and forward_command_controller use: reliable,
# keep last 10, volatile (the system default QoS).
DRIVER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class Param:
    """One declared parameter: name, default, description, optional numeric range/choices."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: Sequence[str] = ()
    read_only: bool = True


def declare(node: Node, params: Sequence[Param]) -> dict:
    """Declare every parameter in one block with a descriptor; return their values.

    Updates after start-up are rejected with a reason when read-only (the core was built from
    them), out of range, or not one of the choices.
    """
    by_name = {p.name: p for p in params}
    for p in params:
        descriptor = ParameterDescriptor(description=p.description, read_only=False)
        if p.choices:
            descriptor.additional_constraints = 'one of: ' + ', '.join(p.choices)
        if p.low is not None and isinstance(p.default, float):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(p.low), to_value=float(p.high), step=0.0)]
        elif p.low is not None and isinstance(p.default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(p.low),
                                                     to_value=int(p.high), step=0)]
        try:
            node.declare_parameter(p.name, p.default, descriptor)
        except ParameterException as err:  # wrong type, out of range: one line, exit code 2
            raise ParameterError(' '.join(str(err).split()), name=p.name) from err
    values = {p.name: node.get_parameter(p.name).value for p in params}
    for name, value in values.items():
        reason = _check(by_name[name], value)
        if reason:
            raise ParameterError(reason, name=name)
    node.fda_parameters = tuple(by_name)  # what the node takes (run_node checks the files)

    def on_set(updates) -> SetParametersResult:
        for update in updates:
            p = by_name.get(update.name)
            if p is None:
                continue
            if p.read_only:
                return SetParametersResult(successful=False,
                                           reason=f'{p.name} is fixed once the node has started')
            reason = _check(p, update.value)
            if reason:
                return SetParametersResult(successful=False, reason=f'{p.name}: {reason}')
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return values


SCENARIO = Param('scenario', '', 'path of the scenario YAML file of the run')


def scenario_path(values: dict) -> str:
    """The scenario file named by a node's ``scenario`` parameter (see :data:`SCENARIO`)."""
    if not values['scenario']:
        raise ParameterError('required (path of a scenario file)', name='scenario')
    return values['scenario']


def _check(p: Param, value: Any) -> str:
    if p.choices and value not in p.choices:
        return f'{value!r} is not one of {", ".join(p.choices)}'
    if p.low is not None and not (p.low <= value <= p.high):
        return f'{value!r} is outside [{p.low}, {p.high}]'
    return ''


def publisher(node: Node, msg_type, topic: str, qos: QoSProfile = RELIABLE):
    """A publisher without rclpy's default QoS-event handlers.

    Each default handler is a waitable the executor polls on every spin; the FDA graph sets
    the QoS of both ends itself, and these handlers cost more than a lock-step step's work.
    """
    return node.create_publisher(
        msg_type, topic, qos,
        event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))


def subscription(node: Node, msg_type, topic: str, callback, qos: QoSProfile = RELIABLE, *,
                 raw: bool = False):
    """A subscription without rclpy's default QoS-event handlers (see :func:`publisher`)."""
    return node.create_subscription(
        msg_type, topic, callback, qos, raw=raw,
        event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))


def sample_subscription(node: Node, msg_type, topic: str, callback,
                        qos: QoSProfile = RELIABLE):
    """A :func:`subscription` whose callback also learns when DDS received each message:
    ``callback(msg, received_ns=...)``, in ns of the system clock (``None`` where the middleware
    does not say). :class:`Answer` compares it with when an answer went out."""
    def take(msg, info: dict) -> None:
        callback(msg, received_ns=info.get('received_timestamp') or None)
    return subscription(node, msg_type, topic, take, qos)


class Answer:
    """A node's answer to the newest sample it acted on, sent again for a re-sent copy of that
    sample, unless the copy had come in before the answer went out: the answer followed it.

    The plant re-sends y(k) when no command came (lock-step), and a bridge re-sends y(0) every
    sample until the first command; while a node is not spinning yet they queue in its reader
    (QUEUE_DEPTH deep), and answering each would make the real steps behind them late.
    """

    def __init__(self, pub) -> None:
        self._pub = pub
        self._msg = None
        self._sent_ns = 0        # when the answer last went out (system clock, ns)

    def publish(self, msg) -> None:
        """Send ``msg``, the answer to the newest sample."""
        self._pub.publish(msg)
        self._msg = msg
        self._sent_ns = time.time_ns()   # the clock of DDS's received timestamps

    def repeat(self, received_ns: int | None) -> bool:
        """A copy of the answered sample came in at ``received_ns`` (``None``: unknown, as for
        a direct call): send the answer again if the copy is newer than it. Returns whether
        it was sent."""
        if self._msg is None or (received_ns is not None and received_ns <= self._sent_ns):
            return False
        self.publish(self._msg)
        return True


def health_reporter(node: Node, report: Callable[[], tuple], *, period: float = 1.0,
                    name: str = '', hardware_id: str = ''):
    """Publish the node's health on /diagnostics (diagnostic_msgs/DiagnosticArray) every
    ``period`` s, the way standard ROS tools (rqt_robot_monitor, Foxglove) show it.
    ``report()`` returns (level, message, {key: value}); level is a DiagnosticStatus constant.
    The entry is named after the node, with ``name`` appended ('node: name') if given.
    Returns a function that publishes at once (call it on a change)."""
    from diagnostic_msgs.msg import DiagnosticArray

    from .topics import DIAGNOSTICS
    pub = publisher(node, DiagnosticArray, DIAGNOSTICS)

    def publish() -> None:
        status = diagnostic_status(node, report(), name=name, hardware_id=hardware_id)
        array = DiagnosticArray(status=[status])
        array.header.stamp = node.get_clock().now().to_msg()
        pub.publish(array)
    node.create_timer(period, publish)
    return publish


def diagnostic_status(node: Node, report: tuple, *, name: str = '', hardware_id: str = ''):
    """``report`` = (level, message, {key: value}) as a diagnostic_msgs/DiagnosticStatus
    named after the node ('node: name' with ``name``), the values as strings."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    level, message, values = report
    return DiagnosticStatus(
        name=node.get_fully_qualified_name() + (f': {name}' if name else ''), level=level,
        message=message, hardware_id=hardware_id,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def stamp(node: Node, header) -> None:
    header.stamp = node.get_clock().now().to_msg()


def check_dds_profile() -> None:
    """Refuse to start DDS with a profile path that does not exist: Fast DDS would silently
    fall back to its default transports, which use every network interface."""
    path = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE')
    if path and not os.path.isfile(path):
        raise FdaError(f'FASTRTPS_DEFAULT_PROFILES_FILE={path} does not exist; refusing to start '
                       'DDS on its default (all-interface) transports')


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths of a node's command line (those after ``--ros-args``)."""
    argv = list(argv)
    return [argv[i + 1] for i, a in enumerate(argv[:-1])
            if a == '--params-file' and '--ros-args' in argv[:i]]


def read_params_file(path: str) -> dict:
    """The content of ROS params file ``path``, checked the way rcl reads it (node names
    mapping to ``ros__parameters`` mappings, possibly under namespaces), so that a broken file
    is one error naming the file and the field before rcl is started.

    Raises
    ------
    FdaError
        Unreadable, not UTF-8, not YAML, or not such a mapping.
    """
    import yaml
    try:
        data = pathlib.Path(path).read_bytes()
    except OSError as err:
        raise FdaError(f'{path}: cannot read the params file: {err.strerror}') from err
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise FdaError(f'{path}: not a UTF-8 text file (byte {err.start})') from err
    try:
        content = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark else ''
        raise FdaError(f'{path}: not valid YAML{where}: '
                       f'{" ".join(str(getattr(err, "problem", err)).split())}') from err
    except (ValueError, RecursionError) as err:
        raise FdaError(f'{path}: not a usable YAML file: {err}') from err
    if content is None:
        raise FdaError(f'{path}: empty params file')

    def walk(node, where: str) -> None:
        if not isinstance(node, dict) or not node:
            raise FdaError(f'{path}: {where or "(top level)"}: expected a mapping of node names '
                           'to {ros__parameters: {...}}')
        for key, value in node.items():
            field_name = f'{where}.{key}' if where else str(key)
            if key == 'ros__parameters':
                if not isinstance(value, dict):
                    raise FdaError(f'{path}: {field_name}: expected a mapping of parameter '
                                   f'names to values, got {type(value).__name__}')
            else:
                walk(value, field_name)
    walk(content, '')
    return content


def _sections(path: str) -> dict:
    """Node name -> ``ros__parameters`` of params file ``path``; empty if unreadable (rcl has
    read the file already and said so)."""
    try:
        data = read_params_file(path)
    except FdaError:
        return {}
    return {str(name): section['ros__parameters'] for name, section in data.items()
            if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict)}


def check_params_files(argv: Sequence[str], node: Node) -> None:
    """Refuse a parameter that a params file gives this node by name (``plant:`` or
    ``/plant:``; wildcard sections are shared by every node) and the node does not take: a
    misspelled parameter would otherwise be silently ignored."""
    name = node.get_name()
    known = set(getattr(node, 'fda_parameters', ())) | {'use_sim_time'}
    for path in params_files(argv):
        for section, values in _sections(path).items():
            if section.lstrip('/') != name:
                continue
            for key in values:
                if str(key) not in known and not str(key).startswith('qos_overrides'):
                    raise FdaError(f'{path}: {section}.ros__parameters.{key}: unknown '
                                   f'parameter; {name} takes: {", ".join(sorted(known))}')


def _params_file_of(argv: Sequence[str], err: FdaError) -> str:
    """'FILE: ' of the params file that sets the parameter ``err`` is about, else ''."""
    if not isinstance(err, ParameterError):
        return ''
    for path in reversed(params_files(argv)):  # the last file given wins in rcl
        if any(err.name in values for values in _sections(path).values()):
            return f'{path}: '
    return ''


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def freeze_heap() -> None:
    """Leave what start-up made (the imports of rclpy, numpy, torch: some 175,000 objects)
    out of the garbage collector's full passes from now on.

    A full pass over that heap takes 40-50 ms on a 2-core VM, four periods of the motor's
    100 Hz: a node stalled in one misses a deadline and then misses more while it works off the
    samples that queued meanwhile. Frozen objects are never collected, which is right for
    modules, classes and the node's own long-lived entities; what the run allocates from here
    on is collected as usual.
    """
    gc.collect()
    gc.freeze()


CLEANUP_TIMEOUT = 30  # s a node's cleanup may take before the kernel ends the process


def run_node(factory: Callable[[], Node], args=None, *, batch_period: float = 0.0,
             last_words: bool = False, cleanup_timeout: int = CLEANUP_TIMEOUT) -> int:
    """The standard main(): spin until done or interrupted, then clean up.

    A bad scenario or parameter is reported in one line and exits with code 2 (no traceback).
    ``last_words``: the node's ``close()`` publishes (the motor bridge's final safe command).
    rclpy's own SIGINT/SIGTERM handlers shut the context down first, after which nothing can
    be published; so here Python's handlers stop the spin instead, and the context lives until
    ``close()`` has run.

    The cleanup (``close()``, destroying the node, shutting rclpy down) gets ``cleanup_timeout``
    seconds; then SIGALRM, at its default action, ends the process: a hang inside rclpy's C++
    teardown holds the GIL, so no Python timer or handler could end it, but the kernel does.
    With ``args`` None (a node's own main) the alarm stays armed through the interpreter's
    exit, which tears the DDS participant down too; with ``args`` given (in-process callers)
    it is cleared on return.
    """
    try:
        check_dds_profile()
    except FdaError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    argv = sys.argv if args is None else list(args)
    try:
        for path in params_files(argv):
            read_params_file(path)
    except FdaError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    try:
        if last_words:
            from rclpy.signals import SignalHandlerOptions
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            signal.signal(signal.SIGINT, signal.default_int_handler)
            signal.signal(signal.SIGTERM, _interrupt)
        else:
            rclpy.init(args=args)
    except _rclpy.RCLError as err:  # e.g. a --params-file rcl cannot parse: it names the file
        print(f'error: {" ".join(str(err).split())}', file=sys.stderr)
        return 2
    node = None
    code = 0
    try:
        node = factory()
        check_params_files(argv, node)
        # One executor for the node's life: rclpy.spin_once(node) adds and removes the node on
        # every call, which costs more than the callbacks of a lock-step step.
        executor = make_executor(batch_period=batch_period)
        executor.add_node(node)
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) < (os.cpu_count() or len(cpus)):   # scripts/run.sh --cpu-affinity
            node.get_logger().info(f'pinned to CPU {",".join(map(str, cpus))}')
        freeze_heap()
        while rclpy.ok() and not getattr(node, 'finished', False):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # SIGTERM/SIGINT shut the context down in the middle of a callback, whose next
        # publish then fails: that is the shutdown asked for, not an error of the node.
        if rclpy.ok():
            raise
    except FdaError as err:
        where = _params_file_of(argv, err)
        print(f'error: {where}{err}', file=sys.stderr)
        code = 2
    finally:
        # A second Ctrl-C (the terminal's, then the launcher's) must not cut the cleanup short:
        # the recorder finalizes its bag here.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        previous = signal.signal(signal.SIGALRM, signal.SIG_DFL)
        pending = signal.alarm(max(1, int(cleanup_timeout)))
        try:
            if node is not None:
                close = getattr(node, 'close', None)
                if close is not None:
                    close()
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            if args is not None:   # an in-process caller (tests) gets its own SIGALRM back
                signal.alarm(0)
                signal.signal(signal.SIGALRM, previous)
                if pending:
                    signal.alarm(pending)
    return code
