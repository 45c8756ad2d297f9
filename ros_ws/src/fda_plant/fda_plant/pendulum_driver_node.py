"""Pendulum driver node: the simulated damped pendulum joint behind ros2_control-style topics.

A second simulated driver, of a kind the text never models (issue 19): a pendulum joint
driven by torque (:mod:`fda_plant.pendulum`). It publishes ``sensor_msgs/JointState`` on
``joint_states`` at ``rate`` Hz as joint_state_broadcaster does: name [joint], position [rad],
velocity [rad/s] and effort [N*m], the command torque it applied (clipped to ``tau_max``; its
own account, which does not see a torque loss). It takes the torque from a forward command
controller's ``std_msgs/Float64MultiArray`` on ``command_topic`` (default
``effort_controller/commands``), data[0] in N*m, held until the next command.

The pendulum rests at ``initial_angle`` until the first command; from then on it moves, and
the failure clock runs (onsets count from when the graph took over, so a run is
reproducible). The failures act through the driver's own parameters: ``torque_gain``
(a torque loss), ``damping_added`` and ``coulomb_added`` (an added friction), each with an
onset and a time constant (0: abrupt). They may be set at start-up or changed at run time
(``ros2 param set /pendulum_driver torque_gain 0.5``), as a user injects a failure; a value
outside its bounds is rejected with the reason. Every other parameter is fixed once started.
"""
from __future__ import annotations

import dataclasses
import math
import sys

from diagnostic_msgs.msg import DiagnosticStatus
from fda_core.errors import ParameterError
from fda_ros.endpoints import publisher, stamp, subscription
from fda_ros.health import health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import Param, declare
from fda_ros.qos import DRIVER_QOS
from fda_ros.topics import JOINT_STATES
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .driver_command import HeldCommand
from .pendulum import FieldValueError, Pendulum, PendulumFailures, PendulumParams, failure_fields

COMMAND_TOPIC = 'effort_controller/commands'
MODEL_FIELDS = ('mass', 'length', 'damping', 'coulomb', 'gravity', 'tau_max',
                'noise_std_position', 'noise_std_velocity', 'substeps')
FAILURE_FIELDS = tuple(name for name, *_ in failure_fields())


def _model_params() -> tuple:
    """The model's constants as read-only parameters (checked by :class:`PendulumParams`)."""
    fields = {f.name: f for f in dataclasses.fields(PendulumParams)}
    return tuple(Param(name, fields[name].default, fields[name].metadata['doc'])
                 for name in MODEL_FIELDS)


def _failure_params() -> tuple:
    """The failure schedule as parameters settable at run time, within the model's bounds."""
    return tuple(Param(name, default, f'{doc}; settable at run time', low=low, high=high,
                       read_only=False)
                 for name, default, low, high, doc in failure_fields())


PARAMS = (
    Param('joint', 'pendulum_joint', 'name of the pendulum joint in joint_states'),
    Param('rate', 100.0, 'sampling and publishing rate (Hz)', low=1.0, high=1000.0),
    Param('seed', 0, 'seed of the measurement noise', low=0, high=2 ** 31 - 1),
    Param('command_topic', COMMAND_TOPIC, 'topic of the forward command controller\'s '
          'commands (std_msgs/Float64MultiArray, data[0] the torque in N*m)'),
    Param('initial_angle', 0.0, 'angle the pendulum rests at until the first command (rad)'),
) + _model_params() + _failure_params()


def make_pendulum(values: dict) -> Pendulum:
    """The pendulum of the declared parameter ``values``; a bad value is a ParameterError
    naming the parameter (one line, exit code 2)."""
    try:
        params = PendulumParams(dt=1.0 / values['rate'],
                                **{name: values[name] for name in MODEL_FIELDS})
        failures = PendulumFailures(**{name: values[name] for name in FAILURE_FIELDS})
        return Pendulum(params, failures=failures, seed=values['seed'],
                        angle=values['initial_angle'])
    except FieldValueError as err:
        name = 'rate' if err.field == 'dt' else err.field
        raise ParameterError(err.reason, name=name) from err


class PendulumDriverNode(Node):
    """Thin wrapper of :class:`fda_plant.pendulum.Pendulum`."""

    def __init__(self) -> None:
        super().__init__('pendulum_driver')   # parameter services on: failures are set live
        p = declare(self, PARAMS)
        if not p['command_topic']:
            raise ParameterError('must name a topic', name='command_topic')
        self.joint = p['joint']
        self.pendulum = make_pendulum(p)
        self.held = HeldCommand()   # held torque command (N*m)
        self._msg = JointState(name=[self.joint])
        self.state_pub = publisher(self, JointState, JOINT_STATES, DRIVER_QOS)
        self.command_sub = subscription(self, Float64MultiArray, p['command_topic'],
                                        self.on_command, DRIVER_QOS)
        self._timer = self.create_timer(self.pendulum.params.dt, self.on_tick)
        self.add_post_set_parameters_callback(self.on_parameters_set)
        health_reporter(self, self._health)
        self.get_logger().info(f'{self.joint} at {p["rate"]:g} Hz, commands on '
                               f'{self.command_sub.topic_name}, {self.pendulum.failures}')

    def on_command(self, msg: Float64MultiArray) -> None:
        self.held.take(msg.data)

    def on_tick(self) -> None:
        if self.held.received:       # the pendulum and its failure clock start with a command
            self.pendulum.step(self.held.value)
        position, velocity = self.pendulum.measure()
        msg = self._msg
        stamp(self, msg.header)
        msg.position = [position]
        msg.velocity = [velocity]
        msg.effort = [self.pendulum.effort]
        self.state_pub.publish(msg)

    def on_parameters_set(self, parameters) -> None:
        """Apply failure parameters accepted at run time (their bounds were checked on set)."""
        changes = {p.name: p.value for p in parameters if p.name in FAILURE_FIELDS}
        if changes:
            self.pendulum.update_failures(**changes)
            self.get_logger().info(f'at {self.pendulum.time:.2f} s: {self.pendulum.failures}')

    def _health(self) -> tuple:
        pend = self.pendulum
        gain, damping_added, coulomb_added = pend.effects
        held = self.held
        level = DiagnosticStatus.WARN if held.ignored else DiagnosticStatus.OK
        message = (f'{math.degrees(pend.theta):.1f} deg at {pend.effort:.2f} N*m, torque gain '
                   f'{gain:.3f}' + (f', {held.ignored} commands ignored' if held.ignored else ''))
        return level, message, {'step': pend.k, 'angle': f'{pend.theta:.4f}',
                                'velocity': f'{pend.omega:.4f}', 'effort': f'{pend.effort:.4f}',
                                'torque_gain': f'{gain:.4f}',
                                'damping_added': f'{damping_added:.4f}',
                                'coulomb_added': f'{coulomb_added:.4f}',
                                'commands': held.received, 'ignored_commands': held.ignored,
                                'clamped_samples': pend.clamped}


def main(args=None) -> None:
    sys.exit(run_node(PendulumDriverNode, args))


if __name__ == '__main__':
    main()
