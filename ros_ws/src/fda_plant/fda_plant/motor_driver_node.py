"""Motor driver node: the simulated DC motor of chapter V behind ros2_control-style topics.

Stands in for the real hardware: publishes ``sensor_msgs/JointState`` on ``joint_states`` (as
joint_state_broadcaster does: name [joint], position [rad] and velocity [rad/s] from the
encoder) at ``rate`` Hz, and takes the armature voltage from ``std_msgs/Float64MultiArray`` on
``voltage_controller/commands`` (a forward_command_controller's topic), data[0] in volts, held
until the next command. The brake follows experiment ``experiment``'s load profile
(:func:`fda_plant.motor.experiment_load`), or, given a ``scenario`` file with a dc_motor plant,
that scenario's motor constants, measurement noise, seed and brake loads (the simulated plant
of :func:`fda_plant.build.make_plant`, so a hardware-mode run meets the same motor as a
simulated one). The scenario's load clock k starts with the first command (the motor rests
until then), so its onsets count from when the graph took over.
"""
from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticStatus
from fda_core.errors import FdaError
from fda_ros.endpoints import publisher, stamp, subscription
from fda_ros.health import health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import Param, declare
from fda_ros.qos import DRIVER_QOS
from fda_ros.topics import COMMANDS, JOINT_STATES
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .driver_command import HeldCommand
from .build import make_plant
from .motor import RPM, DcMotor, DcMotorParams, experiment_load
from .spec import PlantSetup

_DEFAULTS = DcMotorParams()
PARAMS = (
    Param('joint', 'motor_joint', 'name of the motor joint in joint_states'),
    Param('rate', 100.0, 'sampling and publishing rate (Hz); 100 Hz is the DSP\'s',
          low=1.0, high=1000.0),
    Param('seed', 0, 'seed of the measurement noise', low=0, high=2 ** 31 - 1),
    Param('experiment', 0, 'dynamometer load: 0 none, 1-4 the profiles of sections 5.1-5.4',
          low=0, high=4),
    Param('noise_std_rpm', _DEFAULTS.noise_std_rpm,
          'standard deviation of the speed measurement noise (rpm)', low=0.0, high=1000.0),
    Param('v_max', _DEFAULTS.rated_voltage, 'armature voltage limit, symmetric (V)',
          low=0.1, high=1000.0),
    Param('scenario', '', 'scenario file of a dc_motor plant: its motor, noise, seed and '
          'brake loads replace experiment, noise_std_rpm and seed; empty: none'),
)


class MotorDriverNode(Node):
    """Thin wrapper of :class:`fda_plant.motor.DcMotor`."""

    def __init__(self) -> None:
        super().__init__('motor_driver', start_parameter_services=False)
        p = declare(self, PARAMS)
        self.joint = p['joint']
        self.experiment = p['experiment']
        self.plant = None        # the scenario's MotorPlant, if a scenario is given
        if p['scenario']:
            self.plant = scenario_motor(p['scenario'], rate=p['rate'])
            self.motor = self.plant.motor
        else:
            params = DcMotorParams(noise_std_rpm=p['noise_std_rpm'], dt=1.0 / p['rate'])
            self.motor = DcMotor(params, seed=p['seed'], v_max=p['v_max'])
        self.held = HeldCommand()   # held armature voltage (V)
        self.brake_fraction = 0.0
        self.velocity = 0.0      # last measured speed (rad/s)
        self._msg = JointState(name=[self.joint])
        self.state_pub = publisher(self, JointState, JOINT_STATES, DRIVER_QOS)
        self.command_sub = subscription(self, Float64MultiArray, COMMANDS, self.on_command,
                                        DRIVER_QOS)
        self._timer = self.create_timer(self.motor.params.dt, self.on_tick)
        health_reporter(self, self._health)
        self.get_logger().info(f'{self.joint} at {p["rate"]:g} Hz, experiment '
                               f'{self.experiment}, v_max {self.motor.v_max:g} V')

    def on_command(self, msg: Float64MultiArray) -> None:
        self.held.take(msg.data)

    def on_tick(self) -> None:
        if self.plant is not None:
            self._scenario_tick()
            return
        motor = self.motor
        self.brake_fraction = experiment_load(self.experiment, motor.k, motor.params.dt)
        motor.step(self.held.value, self.brake_fraction * motor.params.rated_load)
        self.velocity = motor.measure()
        msg = self._msg
        stamp(self, msg.header)
        msg.position = [motor.position]
        msg.velocity = [self.velocity]
        self.state_pub.publish(msg)

    def _scenario_tick(self) -> None:
        plant = self.plant
        if self.held.received:       # the load clock runs from the first command on
            plant.step([self.held.value])
            self.brake_fraction = plant.brake_fraction
        self.velocity = plant.motor.measure()
        msg = self._msg
        stamp(self, msg.header)
        msg.position = [plant.motor.position]
        msg.velocity = [self.velocity]
        self.state_pub.publish(msg)

    def _health(self) -> tuple:
        motor = self.motor
        held = self.held
        level = DiagnosticStatus.WARN if held.ignored else DiagnosticStatus.OK
        message = (f'{self.velocity / RPM:.0f} rpm at {motor.voltage:.1f} V, brake '
                   f'{100 * self.brake_fraction:.1f} %'
                   + (f', {held.ignored} commands ignored' if held.ignored else ''))
        return level, message, {'step': motor.k, 'speed_rpm': f'{self.velocity / RPM:.1f}',
                                'voltage': f'{motor.voltage:.3f}',
                                'brake_percent': f'{100 * self.brake_fraction:.2f}',
                                'commands': held.received, 'ignored_commands': held.ignored,
                                'clamped_samples': motor.clamped}


def scenario_motor(path: str, *, rate: float):
    """The simulated motor plant of the scenario file ``path`` (a dc_motor plant), sampled at
    ``rate`` Hz. Raises FdaError naming the file when it is not one."""
    setup = PlantSetup.load(path)
    if setup.plant.model != 'dc_motor':
        raise FdaError(f'{path}: plant.model is {setup.plant.model!r}; the motor driver '
                       'simulates dc_motor plants only')
    if abs(setup.plant.dt * rate - 1.0) > 1e-9:
        raise FdaError(f'{path}: plant.params.dt {setup.plant.dt:g} s does not match the driver '
                       f'rate {rate:g} Hz')
    return make_plant(setup)


def main(args=None) -> None:
    sys.exit(run_node(MotorDriverNode, args))


if __name__ == '__main__':
    main()
