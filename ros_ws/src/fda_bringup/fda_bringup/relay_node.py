"""Relay node (fault injection): forwards one fda topic to another, dropping and delaying.

Subscribes ``in`` and publishes ``out`` (remap both: ``-r in:=regulator/command_raw -r
out:=regulator/command``), raw CDR of message type ``type``. Each message is dropped with
probability ``drop`` or forwarded after 0 .. ``max_delay`` periods of ``period`` s, seeded
(:class:`fda_bringup.relay.RelaySchedule`). Thin wrapper of :mod:`fda_bringup.relay`.
"""
from __future__ import annotations

import sys
import time

from fda_core.errors import FdaError
from fda_ros.endpoints import publisher, subscription
from fda_ros.health import health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import Param, declare
from fda_ros.qos import command_qos
from rclpy.node import Node

from .bag import message_class
from .relay import DelayLine, RelaySchedule, write_counts
from diagnostic_msgs.msg import DiagnosticStatus

PARAMS = (
    Param('type', 'fda_msgs/msg/ControlCommand', 'message type of the relayed topic'),
    Param('drop', 0.0, 'fraction of the messages dropped', low=0.0, high=1.0),
    Param('max_delay', 0, 'largest delay of a forwarded message (periods)', low=0, high=1000),
    Param('period', 0.01, 'the period the delays count in (s)', low=1e-4, high=60.0),
    Param('seed', 0, 'seed of the drop and delay schedule', low=0, high=2**31 - 1),
    Param('counts_file', '', 'write the counts here as JSON when the relay stops (a run\'s '
          'summary.json reads them); empty: none'),
)


class RelayNode(Node):
    """Thin wrapper of :class:`fda_bringup.relay.RelaySchedule`."""

    def __init__(self, name: str = 'relay') -> None:
        super().__init__(name, start_parameter_services=False)
        p = declare(self, PARAMS)
        try:
            msg_type = message_class(p['type'])
        except (ImportError, AttributeError, ValueError) as err:
            raise FdaError(f'parameter type: unknown message type {p["type"]!r}') from err
        self.schedule = RelaySchedule(drop=p['drop'], max_delay=p['max_delay'], seed=p['seed'])
        self.period = p['period']
        self.counts_file = p['counts_file']
        self.line = DelayLine()
        # Offers what command publishers offer, which every fda subscriber accepts.
        self.pub = publisher(self, msg_type, 'out', command_qos())
        subscription(self, msg_type, 'in', self.on_message, raw=True)
        self.create_timer(self.period, self.on_timer)
        health_reporter(self, self._health)

    def on_message(self, raw: bytes) -> None:
        delay = self.schedule.fate()
        if delay is None:
            return
        if delay == 0:
            self._forward(raw)
        else:
            self.line.push(time.monotonic() + delay * self.period, raw)

    def on_timer(self) -> None:
        for raw in self.line.pop_due(time.monotonic()):
            self._forward(raw)

    def _forward(self, raw: bytes) -> None:
        self.schedule.counts.forwarded += 1
        self.pub.publish(raw)

    def _health(self) -> tuple:
        c = self.schedule.counts
        return DiagnosticStatus.OK, (f'{c.received} in, {c.dropped} dropped, {c.delayed} '
                                     f'delayed, {c.forwarded} forwarded'), vars(c)

    def close(self) -> None:
        c = self.schedule.counts
        if self.counts_file:
            write_counts(self.counts_file, c, waiting=len(self.line))
        self.get_logger().info(f'relay done: {c.received} in, {c.dropped} dropped, '
                               f'{c.delayed} delayed, {c.forwarded} forwarded, '
                               f'{len(self.line)} still waiting')


def main(args=None) -> None:
    sys.exit(run_node(RelayNode, args))


if __name__ == '__main__':
    main()
