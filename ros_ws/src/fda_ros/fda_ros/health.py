"""A node's health on /diagnostics (diagnostic_msgs/DiagnosticArray)."""
from __future__ import annotations

from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from .endpoints import publisher
from .topics import DIAGNOSTICS


def health_reporter(node: Node, report: Callable[[], tuple], *, period: float = 1.0,
                    name: str = '', hardware_id: str = ''):
    """Publish the node's health on /diagnostics (diagnostic_msgs/DiagnosticArray) every
    ``period`` s, the way standard ROS tools (rqt_robot_monitor, Foxglove) show it.
    ``report()`` returns (level, message, {key: value}); level is a DiagnosticStatus constant.
    The entry is named after the node, with ``name`` appended ('node: name') if given.
    Returns a function that publishes at once (call it on a change)."""
    pub = publisher(node, DiagnosticArray, DIAGNOSTICS)

    def publish() -> None:
        status = diagnostic_status(node, report(), name=name, hardware_id=hardware_id)
        array = DiagnosticArray(status=[status])
        array.header.stamp = node.get_clock().now().to_msg()
        pub.publish(array)
    node.create_timer(period, publish)
    return publish


def first_rule(rules, otherwise: tuple) -> tuple:
    """The (level, message) of the first of ``rules`` whose condition holds, else
    ``otherwise``: a node's health is its worst condition, its rules listed worst first.

    Parameters
    ----------
    rules : iterable of (bool, int, str)
        (condition, DiagnosticStatus level, message), worst first.
    otherwise : (int, str)
        The level and message when no condition holds.
    """
    for condition, level, message in rules:
        if condition:
            return level, message
    return otherwise


def diagnostic_status(node: Node, report: tuple, *, name: str = '', hardware_id: str = ''):
    """``report`` = (level, message, {key: value}) as a diagnostic_msgs/DiagnosticStatus
    named after the node ('node: name' with ``name``), the values as strings."""
    level, message, values = report
    return DiagnosticStatus(
        name=node.get_fully_qualified_name() + (f': {name}' if name else ''), level=level,
        message=message, hardware_id=hardware_id,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
