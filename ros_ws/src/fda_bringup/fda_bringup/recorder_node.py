"""Recorder node: every fda topic into a rosbag2 bag with MCAP storage.

Stops by itself once the run's last step has arrived on every topic (``steps`` > 0), or on
SIGINT/SIGTERM (rclpy turns both into a shutdown); the bag is finalized on every exit path.
Killed with SIGKILL, it leaves a bag readable up to its last complete chunk: a chunk is
closed every 500 messages and every ``flush_period`` s, so at most that much is lost; each
closed chunk is logged (debug level: 'bag: N messages committed').
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticStatus
from fda_core.errors import FdaError
from fda_msgs.msg import FailureSchedule
from fda_ros.endpoints import subscription
from fda_ros.health import health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import Param, declare
from fda_ros.topics import GROUND_TRUTH, GROUND_TRUTH_TYPE, QUEUE_DEPTH, TYPES
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from .bag import BagRecorder, RunCompletion, message_class, step_of, write_progress
from .scenario import load_scenario

BATCH_PERIOD = 0.002  # s
EXTRA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

PARAMS = (
    Param('bag', '', 'folder of the bag to write (must not exist)'),
    Param('steps', 0, 'stop after the last step of an N-step run; 0: record until stopped',
          low=0, high=10_000_000),
    Param('topics', list(TYPES), 'topics to record (relative names)'),
    Param('extra_topics', [''], 'other topics to record, as topic=package/msg/Type (e.g. a '
          "motor driver's joint_states=sensor_msgs/msg/JointState); not step-counted"),
    Param('scenario', '', 'scenario file of a simulated run: its failure schedule is written '
          'into the bag as ground truth (topic ground_truth); empty: none'),
    Param('progress_file', '', 'write "done total" (steps every topic delivered, of N) here '
          'at every flush, for a parent process to show; empty: none'),
    Param('flush_period', 1.0, 'close the open bag chunk this often, so a recorder killed '
          'with SIGKILL loses at most this long (s)', low=0.01, high=3600.0),
)


def failure_schedule(scenario):
    """The FailureSchedule message (ground truth) of ``scenario``."""
    f = scenario.failures
    return FailureSchedule(
        scenario=scenario.run.name, names=[x.name for x in f], onsets=[x.onset for x in f],
        profiles=[x.profile for x in f], alphas=[float(x.alpha) for x in f],
        origins=[-1 if x.origin is None else x.origin for x in f],
        expressions=[x.expression.source for x in f], channels=[x.channel for x in f],
        bank_models=[x.bank_model for x in f])


class RecorderNode(Node):
    """Thin wrapper of :class:`fda_bringup.bag.BagRecorder`."""

    def __init__(self) -> None:
        super().__init__('recorder', start_parameter_services=False)
        p = declare(self, PARAMS)
        if not p['bag']:
            raise FdaError('parameter bag: required (folder of the bag to write)')
        unknown = [t for t in p['topics'] if t not in TYPES]
        if unknown:
            raise FdaError(f'parameter topics: unknown topic {unknown[0]!r}')
        topics = {t: TYPES[t] for t in p['topics']}
        extra = parse_extra_topics([t for t in p['extra_topics'] if t])
        schedule = failure_schedule(load_scenario(p['scenario'])) if p['scenario'] else None
        try:
            self.recorder = BagRecorder(p['bag'], {**topics, **extra, **(
                {GROUND_TRUTH: GROUND_TRUTH_TYPE} if schedule is not None else {})})
        except Exception as err:  # rosbags raises its own errors for an existing folder etc.
            raise FdaError(f'parameter bag: cannot write {p["bag"]}: {err}') from err
        self.completion = RunCompletion(p['steps'], topics) if p['steps'] else None
        self.progress_file = p['progress_file']
        self.finished = False
        self._clock = self.get_clock()
        if schedule is not None:
            schedule.header.stamp = self._clock.now().to_msg()
            self.recorder.write(GROUND_TRUTH, self._clock.now().nanoseconds,
                                serialize_message(schedule))
        self._subs = {topic: subscription(self, message_class(msgtype), topic,
                                          self._callback(topic), raw=True)
                      for topic, msgtype in topics.items()}
        for topic, msgtype in extra.items():
            # volatile: a transient-local subscription would not match the volatile
            # publishers drivers use (the system default QoS)
            subscription(self, message_class(msgtype), topic, self._callback(topic, counted=False),
                         EXTRA_QOS, raw=True)
        self.create_timer(p['flush_period'], self.flush)
        health_reporter(self, self._health)

    def flush(self) -> None:
        if self.recorder.flush():
            self._log_committed()
        if self.progress_file and self.completion is not None:
            write_progress(self.progress_file, self.completion)

    def _log_committed(self) -> None:
        self.get_logger().debug(f'bag: {self.recorder.committed} messages committed')

    def _health(self) -> tuple:
        missing = self.completion.missing() if self.completion else {}
        return DiagnosticStatus.OK, f'{self.recorder.count} messages in {self.recorder.path}', {
            'messages': self.recorder.count,
            'waiting_for': ', '.join(f'{t} ({last + 1}/{n + 1})' for t, (last, n) in
                                     sorted(missing.items())) or 'nothing',
            # A writer that dies before it is matched never reaches the bag: say who is matched.
            'publishers': ', '.join(f'{t}={sub.get_publisher_count()}'
                                    for t, sub in sorted(self._subs.items()))}

    def _callback(self, topic: str, *, counted: bool = True):
        """Write each message of ``topic``; ``counted``: an fda topic, whose steps tell when
        the run is complete (extra topics are only recorded)."""
        def on_message(raw: bytes) -> None:
            committed = self.recorder.committed
            self.recorder.write(topic, self._clock.now().nanoseconds, raw)
            if self.recorder.committed != committed:
                self._log_committed()
            if counted and self.completion is not None:
                self.completion.observe(topic, step_of(raw))
                if self.completion.done:
                    self.finished = True
        return on_message

    def close(self) -> None:
        if not self.recorder.closed:
            self.recorder.close()
            if self.progress_file and self.completion is not None:
                write_progress(self.progress_file, self.completion)
            # What it received, to compare with what the bag gives back (fault-injection suite).
            self.get_logger().info(f'bag finalized: {self.recorder.count} messages in '
                                   f'{self.recorder.path}')


def parse_extra_topics(items) -> dict:
    """``['topic=pkg/msg/Type', ...]`` as {topic: type}; FdaError naming the bad item."""
    extra = {}
    for item in items:
        topic, sep, msgtype = item.partition('=')
        if not sep or not topic or msgtype.count('/') != 2 or topic in TYPES:
            raise FdaError(f'parameter extra_topics: expected topic=package/msg/Type (not an fda '
                           f'topic), got {item!r}')
        try:
            message_class(msgtype)
        except Exception as err:  # an unknown package or type
            raise FdaError(f'parameter extra_topics: unknown message type {msgtype!r}') from err
        extra[topic] = msgtype
    return extra


def main(args=None) -> None:
    # The recorder is off the lock-step chain: batch its wake-ups (see LeanExecutor).
    sys.exit(run_node(RecorderNode, args, batch_period=BATCH_PERIOD))


if __name__ == '__main__':
    main()
