"""Helpers of the graph-level fault-injection tests: scenarios, in-process graphs spun in
lock-step with a probe, node processes started as ROS users start them, and a probe that
records what it saw (the peer subscriber the recorder is compared against)."""
from __future__ import annotations

import math
import os
import pathlib
import signal
import subprocess
import sys
import time

import yaml

# A short fault-free NARMA run with tight actuator limits, so that limits are visible.
SCENARIO = '''
name: fi_graph
steps: {steps}
mode: {mode}
period: {period}
seed: 3
failures:
  - {{T: 40, expression: '0.5*sin(y(k)*y(k-1))'}}
plant: {{u_limits: [-{u_max}, {u_max}]}}
'''

TIMEOUT = 120.0   # s; generous: the machine is shared and pauses


def write_scenario(folder: pathlib.Path, *, steps: int = 200, mode: str = 'lockstep',
                   period: float = 0.01, u_max: float = 2.0) -> pathlib.Path:
    path = folder / 'scenario.yaml'
    path.write_text(SCENARIO.format(steps=steps, mode=mode, period=period, u_max=u_max))
    return path


def finite_within(values, low: float, high: float) -> bool:
    return all(math.isfinite(v) and low <= v <= high for v in values)


class Probe:
    """A node of the test that records plant/output, regulator/command and /diagnostics."""

    def __init__(self, name: str = 'probe', *, topics: dict | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from fda_msgs.msg import PlantOutput
        from fda_ros.qos import RELIABLE
        from rclpy.node import Node
        self.node = Node(name, start_parameter_services=False)
        self.outputs: list = []          # PlantOutput in arrival order
        self.diagnostics: list = []      # (monotonic s, DiagnosticStatus)
        self.raw: dict = {}              # topic -> [(monotonic s, raw bytes)]
        self.node.create_subscription(PlantOutput, 'plant/output', self.outputs.append,
                                      RELIABLE)
        self.node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diag, RELIABLE)
        from fda_bringup.bag import message_class
        for topic, msgtype in (topics or {}).items():
            self.raw[topic] = []
            self.node.create_subscription(message_class(msgtype), topic,
                                          self._raw_cb(topic), RELIABLE, raw=True)

    def _on_diag(self, array) -> None:
        now = time.monotonic()
        for status in array.status:
            self.diagnostics.append((now, status))

    def _raw_cb(self, topic):
        def on_raw(raw: bytes) -> None:
            self.raw[topic].append((time.monotonic(), bytes(raw)))
        return on_raw

    def by_step(self) -> dict:
        """The first PlantOutput of each step (re-sent samples are duplicates)."""
        out = {}
        for m in self.outputs:
            out.setdefault(m.step, m)
        return out

    @property
    def last_step(self) -> int:
        return max((m.step for m in self.outputs), default=-1)

    def statuses(self, name_part: str) -> list:
        return [s for _, s in self.diagnostics if name_part in s.name]


def spin(executor, until, timeout: float = TIMEOUT) -> bool:
    """Spin until ``until()`` or the timeout; True if it came."""
    deadline = time.monotonic() + timeout
    while not until():
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            return False
    return True


class InProcess:
    """rclpy initialised with ``args`` (params, remaps), nodes in one lean executor."""

    def __init__(self, args: list) -> None:
        import rclpy
        from fda_ros.executor import make_executor
        self.rclpy = rclpy
        rclpy.init(args=['--ros-args'] + args)
        self.executor = make_executor()
        self.nodes: list = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(getattr(node, 'node', node))
        return node

    def spin(self, until, timeout: float = TIMEOUT) -> bool:
        return spin(self.executor, until, timeout)

    def close(self) -> None:
        for node in reversed(self.nodes):
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            getattr(node, 'node', node).destroy_node()
        self.executor.shutdown()
        self.rclpy.try_shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def exe(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_prefix
    return str(pathlib.Path(get_package_prefix(package)) / 'lib' / package / name)


class Processes:
    """Graph nodes as processes (stdout+stderr into logs/<name>.log); every one inherits the
    loopback DDS profile and the session's ROS_DOMAIN_ID from os.environ."""

    def __init__(self, folder: pathlib.Path, params: dict) -> None:
        assert os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_loopback.xml')
        assert os.environ.get('ROS_DOMAIN_ID')
        self.folder = folder
        self.logs = folder / 'logs'
        self.logs.mkdir(exist_ok=True)
        self.params_file = folder / 'params.yaml'
        self.params_file.write_text(yaml.safe_dump(params, sort_keys=False))
        self.procs: dict = {}
        self.starts: dict = {}

    def start(self, name: str, package: str, executable: str, extra=()) -> subprocess.Popen:
        count = self.starts.get(name, 0)
        self.starts[name] = count + 1
        log = self.logs / (f'{name}.log' if not count else f'{name}.{count}.log')
        cmd = [exe(package, executable), '--ros-args', '--params-file', str(self.params_file),
               *extra]
        with open(log, 'wb') as out:
            proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=os.environ)
        self.procs[name] = proc
        return proc

    def signal(self, name: str, sig) -> int:
        proc = self.procs[name]
        proc.send_signal(sig)
        return proc.wait(timeout=30)

    def log(self, name: str, index: int = 0) -> str:
        path = self.logs / (f'{name}.log' if not index else f'{name}.{index}.log')
        return path.read_text(errors='replace')

    def stop_all(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def python_script(path: pathlib.Path, *args) -> subprocess.Popen:
    """Run a helper script with this interpreter, inheriting the DDS environment."""
    return subprocess.Popen([sys.executable, str(path), *map(str, args)], env=os.environ,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
