"""Foxglove bridge node: serves the FDA graph's topics live over the Foxglove WebSocket protocol.

Open ``ws://127.0.0.1:8765`` in the Foxglove app (Open connection > Foxglove WebSocket) and
import the layout docs/foxglove/fda.json. Each of ``topics`` (relative names, so a namespace or
a remap moves them) is a channel named by its fully qualified name (``/plant/output``), with its
ros2msg schema; the messages are the CDR bytes DDS delivered, never re-encoded.

A topic is subscribed to on DDS only while a client subscribes to its channel (checked every
``demand_period`` s): with no client the bridge costs the graph one timer, and the plant's
start-up wait (``expected_subscribers``) does not count it. Runs next to a graph launched by
hand (``ros2 run fda_bringup foxglove_bridge``, or the installed exe) or in the graph's own
process and executor. Thin wrapper of :class:`fda_bringup.foxglove_bridge.LiveView`.
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticStatus
from fda_core.errors import FdaError
from fda_ros.endpoints import subscription
from fda_ros.health import health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import Param, declare
from fda_ros.qos import RELIABLE
from fda_ros.topics import DIAGNOSTICS, QUEUE_DEPTH
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .bag import message_class
from .foxglove_bridge import DEFAULT_HOST, DEFAULT_PORT, LIVE_TOPICS, LiveView

BATCH_PERIOD = 0.002  # s; in its own process the bridge is off the lock-step chain
# /diagnostics is every ROS node's: volatile, so that volatile publishers match too
VOLATILE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

PARAMS = (
    Param('host', DEFAULT_HOST, 'address the WebSocket server binds to (127.0.0.1: this '
          'machine only; 0.0.0.0: every interface)'),
    Param('port', DEFAULT_PORT, 'TCP port of the WebSocket server; 0: a free one (logged)',
          low=0, high=65535),
    Param('topics', list(LIVE_TOPICS), 'topics served as channels (relative names)'),
    Param('demand_period', 0.1, 'how often the clients\' subscriptions are followed on DDS (s)',
          low=0.001, high=60.0),
)


class FoxgloveBridgeNode(Node):
    """Thin wrapper of :class:`fda_bringup.foxglove_bridge.LiveView`."""

    def __init__(self) -> None:
        super().__init__('foxglove_bridge', start_parameter_services=False)
        p = declare(self, PARAMS)
        unknown = [t for t in p['topics'] if t not in LIVE_TOPICS]
        if unknown:
            raise FdaError(f'parameter topics: unknown topic {unknown[0]!r} (one of '
                           f'{", ".join(LIVE_TOPICS)})')
        # channel topic (fully qualified, remaps applied) -> relative name
        self.relative = {self.resolve_topic_name(t): t for t in p['topics']}
        try:
            self.view = LiveView({name: LIVE_TOPICS[t] for name, t in self.relative.items()},
                                 host=p['host'], port=p['port'], name=self.get_name())
        except RuntimeError as err:   # the port is taken, the host is no local address
            raise FdaError(f'parameter port: cannot serve on {p["host"]}:{p["port"]}: '
                           f'{err}') from err
        self._subs: dict = {}
        self._clock = self.get_clock()
        self.create_timer(p['demand_period'], self.follow_demand)
        health_reporter(self, self._health)
        self.get_logger().info(f'Foxglove live view on {self.view.url}: '
                               f'{len(self.relative)} channels')

    def follow_demand(self) -> None:
        """Subscribe to the topics clients want, drop those no client wants any more."""
        add, drop = self.view.changes(self._subs)
        for name in drop:
            self.destroy_subscription(self._subs.pop(name))
        for name in add:
            topic = self.relative[name]
            qos = VOLATILE if topic == DIAGNOSTICS else RELIABLE
            self._subs[name] = subscription(self, message_class(LIVE_TOPICS[topic]), topic,
                                            self._forward(name), qos, raw=True)

    def _forward(self, name: str):
        log, clock = self.view.log, self._clock

        def on_message(raw: bytes) -> None:
            log(name, raw, clock.now().nanoseconds)
        return on_message

    def _health(self) -> tuple:
        return DiagnosticStatus.OK, (f'{self.view.url}: {self.view.demand.clients()} clients, '
                                     f'{len(self._subs)} topics subscribed'), {
            'url': self.view.url, 'messages': self.view.count,
            'subscribed': ', '.join(sorted(self._subs)) or 'nothing'}

    def close(self) -> None:
        if not self.view.closed:
            self.view.close()
            self.get_logger().info(f'Foxglove live view closed: {self.view.count} messages '
                                   'sent')


def main(args=None) -> None:
    sys.exit(run_node(FoxgloveBridgeNode, args, batch_period=BATCH_PERIOD))


if __name__ == '__main__':
    main()
