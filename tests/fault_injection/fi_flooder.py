"""A foreign publisher for the fault-injection suite: floods regulator/command.

    python fi_flooder.py KIND QOS        KIND: plausible | absurd | both; QOS: graph | default

plausible: commands for the plant's current step (learnt from plant/output) with a sensible u;
absurd: NaN, +-inf, 1e300 and wrong-length u for any step. QOS graph offers what the regulator
offers (so it matches the plant and only the publisher check stops it); default is rclpy's
reliable depth-10 QoS. Publishes bursts every millisecond until SIGINT/SIGTERM, then prints
'published N'.
"""
import itertools
import math
import sys

import rclpy
from fda_msgs.msg import ControlCommand, PlantOutput
from fda_ros.qos import RELIABLE, command_qos
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

ABSURD = ([math.nan], [math.inf], [-math.inf], [1e300], [-1e300], [], [1.0, 2.0, 3.0])


class Flooder(Node):
    def __init__(self, kind: str, qos: str) -> None:
        super().__init__('flooder')
        self.kind = kind
        self.step = 0
        self.published = 0
        self.pub = self.create_publisher(ControlCommand, 'regulator/command',
                                         command_qos() if qos == 'graph' else 10)
        self.create_subscription(PlantOutput, 'plant/output', self.on_output, RELIABLE)
        self._absurd = itertools.cycle(ABSURD)
        self.create_timer(0.001, self.on_timer)

    def on_output(self, msg) -> None:
        self.step = max(self.step, msg.step)
        if self.kind in ('plausible', 'both'):
            self.send(msg.step, [0.5])     # race the regulator for this very step

    def on_timer(self) -> None:
        for offset in range(3):
            if self.kind in ('plausible', 'both'):
                self.send(self.step + offset, [0.25 * offset])
            if self.kind in ('absurd', 'both'):
                self.send(self.step + offset, next(self._absurd))

    def send(self, step: int, u) -> None:
        msg = ControlCommand(step=step, u=u, source=ControlCommand.REGULATOR, law='flood')
        self.pub.publish(msg)
        self.published += 1


def main() -> None:
    rclpy.init()
    node = Flooder(sys.argv[1], sys.argv[2])
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        print(f'published {node.published}', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
