"""The command a simulated ros2_control driver holds (the motor's and the pendulum's).

A forward command controller applies element 0 of the last ``std_msgs/Float64MultiArray`` it
received until the next one; an empty or non-finite command is ignored (and counted), so the
driver holds the last valid value, as a real one must. No rclpy here.
"""
from __future__ import annotations

import math


class HeldCommand:
    """Element 0 of the last valid forward command, in the driver's units.

    Attributes
    ----------
    value : float
        The command held (0 until the first valid one).
    received : int
        Valid commands taken.
    ignored : int
        Empty or non-finite commands left out.
    """

    def __init__(self) -> None:
        self.value = 0.0
        self.received = 0
        self.ignored = 0

    def take(self, data) -> bool:
        """Hold ``data[0]`` if there is one and it is finite; returns whether it was taken."""
        if len(data) < 1 or not math.isfinite(data[0]):
            self.ignored += 1
            return False
        self.value = float(data[0])
        self.received += 1
        return True
