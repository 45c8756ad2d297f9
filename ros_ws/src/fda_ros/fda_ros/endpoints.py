"""Publishers and subscriptions without rclpy's default QoS-event handlers, the answer to a
re-sent sample (:class:`Answer`), and filling a message from a core's result."""
from __future__ import annotations

import time
from typing import Sequence

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSProfile

from .qos import RELIABLE
from .step_join import NEW, RESENT, StepJoin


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

    def new_sample(self, join: StepJoin, msg, received_ns: int | None) -> bool:
        """Offer the sample ``msg`` (y(k), the 'output' part of its step) to ``join``: True
        for a new step; a re-sent copy of the step answered last gets the answer again."""
        verdict = join.offer('output', msg.step, msg)
        if verdict == RESENT:
            self.repeat(received_ns)
        return verdict == NEW

    def repeat(self, received_ns: int | None) -> bool:
        """A copy of the answered sample came in at ``received_ns`` (``None``: unknown, as for
        a direct call): send the answer again if the copy is newer than it. Returns whether
        it was sent."""
        if self._msg is None or (received_ns is not None and received_ns <= self._sent_ns):
            return False
        self.publish(self._msg)
        return True


def copy_fields(msg, source, names: Sequence[str]) -> None:
    """Set each field ``names`` of message ``msg`` from the same-named attribute of
    ``source`` (a core's dataclass: the node only converts)."""
    for name in names:
        setattr(msg, name, getattr(source, name))


def stamp(node: Node, header) -> None:
    header.stamp = node.get_clock().now().to_msg()
