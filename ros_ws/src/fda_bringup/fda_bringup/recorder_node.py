"""Recorder node: every fda topic into a rosbag2 bag with MCAP storage.

Stops by itself once the run's last step has arrived on every topic (``steps`` > 0), or on
SIGINT/SIGTERM (rclpy turns both into a shutdown); the bag is finalized on every exit path.
"""
from __future__ import annotations

import sys

from fda_plant.errors import FdaError
from fda_plant.ros_common import Param, declare, subscription, run_node
from fda_plant.topics import TYPES
from rclpy.node import Node

from .bag import BagRecorder, RunCompletion, message_class, step_of

BATCH_PERIOD = 0.002  # s

PARAMS = (
    Param('bag', '', 'folder of the bag to write (must not exist)'),
    Param('steps', 0, 'stop after the last step of an N-step run; 0: record until stopped',
          low=0, high=10_000_000),
    Param('topics', list(TYPES), 'topics to record (relative names)'),
)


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
        try:
            self.recorder = BagRecorder(p['bag'], topics)
        except Exception as err:  # rosbags raises its own errors for an existing folder etc.
            raise FdaError(f'parameter bag: cannot write {p["bag"]}: {err}') from err
        self.completion = RunCompletion(p['steps'], topics) if p['steps'] else None
        self.finished = False
        self._clock = self.get_clock()
        for topic, msgtype in topics.items():
            subscription(self, message_class(msgtype), topic, self._callback(topic), raw=True)

    def _callback(self, topic: str):
        def on_message(raw: bytes) -> None:
            self.recorder.write(topic, self._clock.now().nanoseconds, raw)
            if self.completion is not None:
                self.completion.observe(topic, step_of(raw))
                if self.completion.done:
                    self.finished = True
        return on_message

    def close(self) -> None:
        self.recorder.close()


def main(args=None) -> None:
    # The recorder is off the lock-step chain: batch its wake-ups (see LeanExecutor).
    sys.exit(run_node(RecorderNode, args, batch_period=BATCH_PERIOD))


if __name__ == '__main__':
    main()
