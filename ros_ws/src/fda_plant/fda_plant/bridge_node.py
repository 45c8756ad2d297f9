"""Motor bridge node: the plant node's hardware face, between the FDA graph and a motor driver.

Subscribes the driver's ``sensor_msgs/JointState`` (``joint_states_topic``) and publishes every
valid sample of the configured joint as ``plant/output`` (fda_msgs/PlantOutput: y = [speed] in
``units``, u_applied = [last voltage sent], step k per sample, deadline misses as in the
simulated plant's real-time mode); subscribes ``regulator/command`` (fda_msgs/ControlCommand)
and sends u[0], clamped and rate limited, to the driver as ``std_msgs/Float64MultiArray``
(``command_topic``, data = [V]). A timer at ``period`` checks the sensor data: after
``stale_periods`` periods without a sample it sends the safe command every period and reports
ERROR on /diagnostics until data returns. As the simulated plant, it applies commands only from
the node ``command_publisher`` (publisher gid against the graph; others rejected and counted).
Thin wrapper of :class:`fda_plant.bridge.MotorBridge`.
"""
from __future__ import annotations

import math
import sys
import time

from fda_msgs.msg import ControlCommand, PlantOutput
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .bridge import SAFE, UNITS, BridgeConfig, MotorBridge
from fda_core.errors import FdaError
from fda_ros.endpoints import publisher, subscription
from fda_ros.health import health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import Param, declare
from fda_ros.qos import DRIVER_QOS, RELIABLE
from .safety import CommandSources, PendingCommands
from fda_ros.topics import COMMAND, COMMANDS, JOINT_STATES, PLANT_OUTPUT
from fda_ros.verified import VerifiedSubscription, node_of_gid, qualified_node_name
from diagnostic_msgs.msg import DiagnosticStatus

_DEFAULTS = BridgeConfig()
_INT64_MAX = 2 ** 63 - 1
PARAMS = (
    Param('joint', _DEFAULTS.joint, 'name of the motor joint in the joint states'),
    Param('joint_states_topic', JOINT_STATES, 'driver topic of sensor_msgs/JointState'),
    Param('command_topic', COMMANDS,
          'driver topic of std_msgs/Float64MultiArray, data[0] the armature voltage (V)'),
    Param('units', _DEFAULTS.units, 'units of the plant output y: rpm or rad/s',
          choices=UNITS),
    Param('v_min', _DEFAULTS.v_min, 'lower limit of the voltage sent (V)',
          low=-1000.0, high=1000.0),
    Param('v_max', _DEFAULTS.v_max, 'upper limit of the voltage sent (V)',
          low=-1000.0, high=1000.0),
    Param('rate_limit', _DEFAULTS.rate_limit,
          'slew-rate limit of the voltage sent (V/s); 0: none', low=0.0, high=1e6),
    Param('period', _DEFAULTS.period, 'sampling period of the driver (s)',
          low=1e-4, high=10.0),
    Param('stale_periods', _DEFAULTS.stale_periods,
          'periods without a sensor sample before the stale alarm (count)', low=1, high=10000),
    Param('start_delay', 0.5,
          'after the driver subscribes to the voltage, wait this long before the first step '
          '(s): discovery matches the two ends at different times, and a command sent before '
          'the driver has matched the bridge is only recovered seconds later', low=0.0,
          high=60.0),
    Param('expected_command_subscribers', 1,
          'subscribers of the voltage topic to wait for before the first step: the driver, '
          'and a recorder of that topic (count)', low=1, high=1000),
    Param('expected_state_subscribers', 1,
          'subscribers of the joint states to wait for before the first step: this bridge, '
          'and a recorder of that topic, which the driver publishes volatile so that what it '
          'sends before they match is lost to the recording (count)', low=1, high=1000),
    Param('safe_command', _DEFAULTS.safe_command,
          'sent while stale or for a non-finite command: zero (0 V) or hold (last voltage)',
          choices=SAFE),
    Param('command_timeout_periods', _DEFAULTS.command_timeout_periods,
          'once commands have come, periods without one before the safe command goes out '
          '(the end of a run, a regulator gone) (count)', low=1, high=100000),
    Param('command_publisher', 'regulator',
          'node whose commands are sent to the driver (relative to the bridge\'s namespace, or '
          'absolute); commands of any other publisher are rejected and counted; empty: no check'),
    Param('verify_timeout', 2.0,
          'how long a command may wait for discovery to name its publisher before it is '
          'dropped as unverified (s)', low=0.0, high=3600.0),
)


class BridgeNode(Node):
    """Thin wrapper of :class:`fda_plant.bridge.MotorBridge`."""

    def __init__(self) -> None:
        super().__init__('motor_bridge', start_parameter_services=False)
        p = declare(self, PARAMS)
        try:
            config = BridgeConfig(joint=p['joint'], units=p['units'], v_min=p['v_min'],
                                  v_max=p['v_max'], rate_limit=p['rate_limit'],
                                  command_timeout_periods=p['command_timeout_periods'],
                                  period=p['period'], stale_periods=p['stale_periods'],
                                  safe_command=p['safe_command'])
        except ValueError as err:
            raise FdaError(f'parameters: {err}') from err
        self.bridge = MotorBridge(config, start_s=time.monotonic())
        self._out = PlantOutput(dt=config.period, final=False)
        self._cmd = Float64MultiArray()
        self.output_pub = publisher(self, PlantOutput, PLANT_OUTPUT)
        self.driver_pub = publisher(self, Float64MultiArray, p['command_topic'], DRIVER_QOS)
        self.state_sub = subscription(self, JointState, p['joint_states_topic'],
                                      self.on_joint_state, DRIVER_QOS)
        self.command_sub = VerifiedSubscription(self, ControlCommand, COMMAND, self.on_command,
                                                RELIABLE)
        self.add_waitable(self.command_sub)
        self.sources = CommandSources(qualified_node_name(self, p['command_publisher']),
                                      node_of_gid(self, self.command_sub.topic_name))
        self.pending = PendingCommands(self.sources, timeout=p['verify_timeout'])
        self._driver_listens = False
        self._state_topic = self.state_sub.topic_name
        self._expected = (p['expected_command_subscribers'], p['expected_state_subscribers'])
        self._start_delay = p['start_delay']
        self._listening_since: float | None = None
        self._timer = self.create_timer(config.period, self.on_timer)
        self._publish_health = health_reporter(self, self._health)
        self.get_logger().info(
            f'{config.joint} on {p["joint_states_topic"]} -> {PLANT_OUTPUT} ({config.units}); '
            f'{COMMAND} -> {p["command_topic"]} in [{config.v_min:g}, {config.v_max:g}] V, '
            f'{config.rate_limit:g} V/s; stale after {config.stale_periods} x '
            f'{config.period:g} s, safe command {config.safe_command}')

    def on_joint_state(self, msg: JointState) -> None:
        if not self._driver_listens:
            # The graph answers y(0) within milliseconds; until the driver's subscription to
            # the voltage has matched, those commands would be lost while the graph counts
            # them applied (the motor would rest through the first steps). Sampling waits.
            now = time.monotonic()
            self.bridge.hold_off(now)
            commands, states = self._expected
            if (self.driver_pub.get_subscription_count() < commands
                    or self.count_subscribers(self._state_topic) < states):
                return
            if self._listening_since is None:
                self._listening_since = now
            if now - self._listening_since < self._start_delay:
                return
            self._driver_listens = True
        bridge = self.bridge
        was_stale = bridge.stale
        value = bridge.on_joint_state(msg.name, msg.velocity, time.monotonic())
        if value is None:
            reasons = bridge.counters.reasons
            self.get_logger().warn(f'joint state ignored: {", ".join(reasons.values())}',
                                   throttle_duration_sec=5.0)
            return
        if was_stale:
            self.get_logger().info(
                f'sensor data back after {bridge.recovered_at - bridge.stale_since:.3f} s '
                f'stale; resuming at step {bridge.step}')
            self._publish_health()
        out = self._out
        out.header.stamp = msg.header.stamp    # when the driver sampled it
        out.step = bridge.step
        out.y = [value]
        out.u_applied = [bridge.last_sent]
        out.command_step = bridge.command_step
        out.command_mode = bridge.command_mode
        out.safe_steps = bridge.counters.safe_samples
        out.deadline_misses = bridge.counters.deadline_misses
        out.late_ticks = bridge.counters.late_samples
        out.foreign_commands = self.sources.rejected
        out.unverified_commands = self.sources.unknown
        self.output_pub.publish(out)
        volts = bridge.release_first(time.monotonic())
        if volts is not None:
            self._send(volts)    # the first command, at the start of a driver period

    def on_command(self, msg: ControlCommand, gid: bytes | None = None) -> None:
        # gid None: called directly, not from DDS (tests); every DDS message brings its gid
        verdict = self.pending.admit(msg, gid, time.monotonic())
        if verdict is None:
            return   # its publisher is still being discovered: held until the graph names it
        if not verdict:
            self.get_logger().warn(
                f'{self.sources.rejected} commands rejected: publisher not '
                f'{self.sources.allowed}', throttle_duration_sec=5.0)
            return
        self.apply_command(msg)

    def apply_command(self, msg: ControlCommand) -> None:
        """A command of the configured regulator: to the driver, clamped and slew-limited."""
        if self.bridge.command_lost:
            self.get_logger().info(f'commands back at step {msg.step}; resuming')
        u = msg.u[0] if len(msg.u) else math.nan
        # a uint64 step past int64 is no step of a run (and would not fit the int64
        # command_step of PlantOutput): the command counts, without a step
        step = msg.step if msg.step <= _INT64_MAX else None
        volts = self.bridge.command(u, time.monotonic(), step)
        if volts is not None:
            self._send(volts)

    def on_timer(self) -> None:
        if len(self.pending):
            for msg in self.pending.resolve(time.monotonic()):
                self.apply_command(msg)
        bridge = self.bridge
        was_stale = bridge.stale
        volts = bridge.stale_command(time.monotonic())
        if volts is not None:
            self._send(volts)
        if bridge.stale and not was_stale:
            action = (f'sending the safe command ({bridge.config.safe_command}, {volts:g} V)'
                      if volts is not None else 'no sample yet, nothing sent')
            self.get_logger().error(
                f'sensor data stale: no valid {bridge.config.joint} sample for '
                f'{bridge.config.stale_periods} periods; {action}')
            self._publish_health()
        if volts is None:
            was_lost = bridge.command_lost
            volts = bridge.lost_command(time.monotonic())
            if volts is not None:
                self._send(volts)
                if not was_lost:
                    self.get_logger().warn(
                        f'no command for {bridge.config.command_timeout_periods} periods; '
                        f'sending the safe command ({bridge.config.safe_command}, {volts:g} V)')
                    self._publish_health()

    def close(self) -> None:
        """Stop the motor when the bridge stops: a driver holds its last command for ever."""
        volts = self.bridge.shutdown_command()
        try:
            for _ in range(3):   # reliable, but the driver may be going down too
                self._send(volts)
        except Exception:  # noqa: BLE001 - the context may be gone (in-process shutdown)
            return
        self.get_logger().info(f'stopped: {volts:g} V sent to the driver')

    def _send(self, volts: float) -> None:
        self._cmd.data = [volts]
        self.driver_pub.publish(self._cmd)

    def _health(self) -> tuple:
        b = self.bridge
        c = b.counters
        speed = 'no sample' if b.value is None else f'{b.value:.1f} {b.config.units}'
        if b.stale:
            level = DiagnosticStatus.ERROR
            message = f'sensor data stale, safe command {b.last_sent:g} V'
        else:
            counts = (('deadline misses', c.deadline_misses),
                      ('ignored joint states', c.missing_joint + c.nonfinite_velocity),
                      ('non-finite commands', c.nonfinite_commands),
                      ('stale alarms', c.stale_events))
            problems = [f'{n} {name}' for name, n in counts if n]
            level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
            message = f'step {b.step}, {speed} at {b.last_sent:.1f} V' + ''.join(
                f', {p}' for p in problems)
        if self.sources.rejected or self.sources.unknown:
            level = max(level, DiagnosticStatus.WARN)
            message += (f', {self.sources.rejected} commands from other publishers rejected, '
                        f'{self.sources.unknown} of unverified publishers dropped')
        values = {k: v for k, v in vars(c).items() if k != 'reasons'}
        values['foreign_commands'] = self.sources.rejected
        values['unverified_commands'] = self.sources.unknown
        values.update(step=b.step, voltage=f'{b.last_sent:.3f}', stale=b.stale)
        return level, message, values

    def destroy_node(self) -> None:
        self.command_sub.destroy()
        super().destroy_node()


def main(args=None) -> None:
    sys.exit(run_node(BridgeNode, args, last_words=True))


if __name__ == '__main__':
    main()
