"""QoS profiles of the FDA graph: reliable transient-local samples, commands with a deadline
and a liveliness lease the plant watches, and the ros2_control drivers' default QoS."""
from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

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
