"""The standard main() of an FDA node: spin until done or interrupted, then clean up within a
deadline."""
from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
from typing import Callable

import rclpy
from fda_core.errors import FdaError
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .executor import make_executor
from .parameters import check_params_files, params_file_of, params_files, read_params_file


def check_dds_profile() -> None:
    """Refuse to start DDS with a profile path that does not exist: Fast DDS would silently
    fall back to its default transports, which use every network interface."""
    path = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE')
    if path and not os.path.isfile(path):
        raise FdaError(f'FASTRTPS_DEFAULT_PROFILES_FILE={path} does not exist; refusing to start '
                       'DDS on its default (all-interface) transports')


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
    argv = sys.argv if args is None else list(args)
    try:
        check_dds_profile()
        for path in params_files(argv):
            read_params_file(path)
        _init_rclpy(args, last_words)
    except FdaError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    except _rclpy.RCLError as err:  # e.g. a --params-file rcl cannot parse: it names the file
        print(f'error: {" ".join(str(err).split())}', file=sys.stderr)
        return 2
    node = executor = None
    code = 0
    try:
        node = factory()
        check_params_files(argv, node)
        # One executor for the node's life: rclpy.spin_once(node) adds and removes the node on
        # every call, which costs more than the callbacks of a lock-step step.
        executor = make_executor(batch_period=batch_period)
        executor.add_node(node)
        _spin_until_finished(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # SIGTERM/SIGINT shut the context down in the middle of a callback, whose next
        # publish then fails: that is the shutdown asked for, not an error of the node.
        if rclpy.ok():
            raise
    except FdaError as err:
        where = params_file_of(argv, err)
        print(f'error: {where}{err}', file=sys.stderr)
        code = 2
    finally:
        with _cleanup_deadline(cleanup_timeout, keep_armed=args is None):
            # the executor goes first: its wait set refers to the node's entities
            if executor is not None:
                executor.shutdown()
            if node is not None:
                close = getattr(node, 'close', None)
                if close is not None:
                    close()
                node.destroy_node()
            rclpy.try_shutdown()
    return code


def _init_rclpy(args, last_words: bool) -> None:
    """rclpy.init(args); with ``last_words``, Python's SIGINT/SIGTERM handlers instead of
    rclpy's, so that the context outlives the interrupt until ``close()`` has published."""
    if last_words:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, _interrupt)
    else:
        rclpy.init(args=args)


def _spin_until_finished(executor, node: Node) -> None:
    """Spin ``node`` on ``executor`` until it is ``finished`` or the context shuts down."""
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < (os.cpu_count() or len(cpus)):   # scripts/run.sh --cpu-affinity
        node.get_logger().info(f'pinned to CPU {",".join(map(str, cpus))}')
    freeze_heap()
    while rclpy.ok() and not getattr(node, 'finished', False):
        executor.spin_once(timeout_sec=0.1)


@contextlib.contextmanager
def _cleanup_deadline(cleanup_timeout: int, *, keep_armed: bool):
    """The cleanup inside runs with SIGINT ignored and SIGALRM, at its default action, armed
    ``cleanup_timeout`` s ahead (see :func:`run_node`). ``keep_armed``: the alarm stays armed
    after the block (a node's own main, through the interpreter's exit); otherwise the caller's
    SIGALRM handler and pending alarm are restored."""
    # A second Ctrl-C (the terminal's, then the launcher's) must not cut the cleanup short:
    # the recorder finalizes its bag here.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    previous = signal.signal(signal.SIGALRM, signal.SIG_DFL)
    pending = signal.alarm(max(1, int(cleanup_timeout)))
    try:
        yield
    finally:
        if not keep_armed:   # an in-process caller (tests) gets its own SIGALRM back
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous)
            if pending:
                signal.alarm(pending)
