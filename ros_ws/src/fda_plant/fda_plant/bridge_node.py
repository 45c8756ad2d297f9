"""Bridge node: the plant node's hardware face, between the FDA graph and a ros2_control driver.

One node for every bridged plant, a thin wrapper of :class:`fda_plant.bridge.ChannelBridge`.
It subscribes the driver's state (``sensor_msgs/JointState``, or a
``std_msgs/Float64MultiArray`` for array channels) and publishes every valid sample as
``plant/output`` (fda_msgs/PlantOutput: y = the output channels in their units, u_applied =
the last command sent in the input channels' units, step k per sample, deadline misses as in
the simulated plant's real-time mode); it subscribes ``regulator/command``
(fda_msgs/ControlCommand) and sends u, each element clamped and slew-rate limited, to the
driver's forward command controller as a ``std_msgs/Float64MultiArray``. A timer at the period
checks the sensor data: after ``stale_periods`` periods without a sample it sends the safe
command every period and reports ERROR on /diagnostics until data returns; once commands have
come, ``command_timeout_periods`` periods without one send the safe command too, and the node
sends every u_j = 0 when it stops. As the simulated plant, it applies commands only from the
node ``command_publisher`` (publisher gid against the graph; others rejected and counted).

What it bridges (:func:`fda_plant.bridge.bridge_setup`):

- ``config`` empty: the DC motor of chapter V from the parameters ``joint``, ``units``,
  ``v_min``, ``v_max``, ``rate_limit``, ``period``, ``stale_periods``, ``safe_command`` and
  ``command_timeout_periods`` (y = [speed], u = [voltage]), on ``joint_states_topic`` and
  ``command_topic``;
- ``config`` a bridge params file (``config/bridges/pendulum.yaml``; the format in
  :func:`fda_plant.bridge_channels.read_bridge_file`): its channels and timing, which those
  motor parameters may then not set, and its topics ``bridge.state_topic`` and
  ``bridge.command_topic``, which fall back on ``joint_states_topic`` and ``command_topic``
  when the file does not name them (given in both places, they must agree).

Two executables start it: ``motor_bridge`` (:func:`motor_main`, node ``motor_bridge``, as
``scripts/run.sh --hardware`` and ``scripts/identify.sh`` do) and ``bridge`` (:func:`main`,
node ``bridge``).
"""
from __future__ import annotations

import functools
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
from fda_msgs.msg import ControlCommand, PlantOutput
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .bridge import SAFE, UNITS, BridgeConfig, bridge_setup
from fda_ros.endpoints import publisher, stamp, subscription
from fda_ros.health import health_reporter
from fda_ros.node_main import run_node
from fda_ros.parameters import Param, declare
from fda_ros.qos import DRIVER_QOS, RELIABLE
from .safety import CommandSources, PendingCommands
from fda_ros.topics import COMMAND, COMMANDS, JOINT_STATES, PLANT_OUTPUT
from fda_ros.verified import VerifiedSubscription, node_of_gid, qualified_node_name

_DEFAULTS = BridgeConfig()
_INT64_MAX = 2 ** 63 - 1
_WITHOUT_CONFIG = ' (without config; a bridge file sets it)'
PARAMS = (
    Param('config', '', 'path of a bridge params file (YAML, a bridge block: outputs, inputs, '
          'period, ..., topics); empty: the DC motor of the parameters below'),
    Param('joint', _DEFAULTS.joint, 'name of the motor joint in the joint states'
          + _WITHOUT_CONFIG),
    Param('joint_states_topic', JOINT_STATES,
          'driver topic of sensor_msgs/JointState (std_msgs/Float64MultiArray for a bridge '
          'file of array channels); a bridge file\'s bridge.state_topic comes first'),
    Param('command_topic', COMMANDS,
          'driver topic of std_msgs/Float64MultiArray, the command (the motor: data[0] the '
          'armature voltage, V); a bridge file\'s bridge.command_topic comes first'),
    Param('units', _DEFAULTS.units, 'units of the plant output y: rpm or rad/s'
          + _WITHOUT_CONFIG, choices=UNITS),
    Param('v_min', _DEFAULTS.v_min, 'lower limit of the voltage sent (V)' + _WITHOUT_CONFIG,
          low=-1000.0, high=1000.0),
    Param('v_max', _DEFAULTS.v_max, 'upper limit of the voltage sent (V)' + _WITHOUT_CONFIG,
          low=-1000.0, high=1000.0),
    Param('rate_limit', _DEFAULTS.rate_limit,
          'slew-rate limit of the voltage sent (V/s); 0: none' + _WITHOUT_CONFIG, low=0.0,
          high=1e6),
    Param('period', _DEFAULTS.period, 'sampling period of the driver (s)' + _WITHOUT_CONFIG,
          low=1e-4, high=10.0),
    Param('stale_periods', _DEFAULTS.stale_periods,
          'periods without a sensor sample before the stale alarm (count)' + _WITHOUT_CONFIG,
          low=1, high=10000),
    Param('start_delay', 0.5,
          'after the driver subscribes to the command, wait this long before the first step '
          '(s): discovery matches the two ends at different times, and a command sent before '
          'the driver has matched the bridge is only recovered seconds later', low=0.0,
          high=60.0),
    Param('expected_command_subscribers', 1,
          'subscribers of the command topic to wait for before the first step: the driver, '
          'and a recorder of that topic (count)', low=1, high=1000),
    Param('expected_state_subscribers', 1,
          'subscribers of the state topic to wait for before the first step: this bridge, '
          'and a recorder of that topic, which the driver publishes volatile so that what it '
          'sends before they match is lost to the recording (count)', low=1, high=1000),
    Param('safe_command', _DEFAULTS.safe_command,
          'sent while stale or for a non-finite command: zero (0 V) or hold (last voltage)'
          + _WITHOUT_CONFIG, choices=SAFE),
    Param('command_timeout_periods', _DEFAULTS.command_timeout_periods,
          'once commands have come, periods without one before the safe command goes out '
          '(the end of a run, a regulator gone) (count)' + _WITHOUT_CONFIG, low=1,
          high=100000),
    Param('command_publisher', 'regulator',
          'node whose commands are sent to the driver (relative to the bridge\'s namespace, or '
          'absolute); commands of any other publisher are rejected and counted; empty: no check'),
    Param('verify_timeout', 2.0,
          'how long a command may wait for discovery to name its publisher before it is '
          'dropped as unverified (s)', low=0.0, high=3600.0),
)
DEFAULTS = {p.name: p.default for p in PARAMS}


def amounts(values, channels, spec: str = 'g') -> str:
    """``values`` with their channels' units, for messages: ``'12.5 rpm'``, or
    ``'12.5 deg, 3 deg/s'`` for several channels (``spec``: the number format)."""
    return ', '.join(f'{v:{spec}} {ch.units}'.rstrip() for v, ch in zip(values, channels))


class BridgeNode(Node):
    """Thin wrapper of :class:`fda_plant.bridge.ChannelBridge` (see the module).

    Parameters
    ----------
    name : str
        Node name: ``'motor_bridge'`` (the motor's executable, and the default) or
        ``'bridge'``.

    Attributes
    ----------
    core : ChannelBridge
        The state machine the node drives.
    bridge : MotorBridge or ChannelBridge
        Its face for inspection: the MotorBridge around ``core`` for the motor configuration
        (scalar speed and voltage, the motor's config), else ``core`` itself.
    """

    def __init__(self, *, name: str = 'motor_bridge') -> None:
        super().__init__(name, start_parameter_services=False)
        p = declare(self, PARAMS)
        setup = bridge_setup(p, defaults=DEFAULTS)
        self.setup = setup
        self.bridge, self.core = setup.build(start_s=time.monotonic())
        config = setup.config
        self._out = PlantOutput(dt=config.period, final=False)
        self._cmd = Float64MultiArray()
        self.output_pub = publisher(self, PlantOutput, PLANT_OUTPUT)
        self.driver_pub = publisher(self, Float64MultiArray, setup.command_topic, DRIVER_QOS)
        if config.source == 'joint':
            self.state_sub = subscription(self, JointState, setup.state_topic,
                                          self.on_joint_state, DRIVER_QOS)
        else:
            self.state_sub = subscription(self, Float64MultiArray, setup.state_topic,
                                          self.on_array, DRIVER_QOS)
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
        self.get_logger().info(self._summary())

    def _summary(self) -> str:
        """The start-up line: what is read where, what is sent where, within what."""
        setup, config = self.setup, self.setup.config
        reads = ', '.join(f'{ch.joint} {ch.field}' if ch.source == 'joint' else f'[{ch.index}]'
                          for ch in config.outputs)
        sends = '; '.join(
            f'{ch.label} in [{ch.limits[0]:g}, {ch.limits[1]:g}] {ch.units}, '
            f'{ch.slew_rate:g} {ch.units}/s' for ch in config.inputs)
        units = ', '.join(ch.units for ch in config.outputs)
        origin = f' ({setup.path})' if setup.path else ''
        return (f'{reads} on {self._state_topic} -> {PLANT_OUTPUT} ({units}); {COMMAND} -> '
                f'{self.driver_pub.topic_name}: {sends}; stale after {config.stale_periods} x '
                f'{config.period:g} s, safe command {config.safe_command}{origin}')

    def _waiting(self) -> bool:
        """Whether the sample just come is held off: the driver does not listen yet."""
        if self._driver_listens:
            return False
        # The graph answers y(0) within milliseconds; until the driver's subscription to the
        # command has matched, those commands would be lost while the graph counts them
        # applied (the plant would rest through the first steps). Sampling waits.
        now = time.monotonic()
        self.core.hold_off(now)
        commands, states = self._expected
        if (self.driver_pub.get_subscription_count() < commands
                or self.count_subscribers(self._state_topic) < states):
            return True
        if self._listening_since is None:
            self._listening_since = now
        if now - self._listening_since < self._start_delay:
            return True
        self._driver_listens = True
        return False

    def on_joint_state(self, msg: JointState) -> None:
        if self._waiting():
            return
        was_stale = self.core.stale
        y = self.core.on_joint_state(msg.name, stamp_s=time.monotonic(), position=msg.position,
                                     velocity=msg.velocity, effort=msg.effort)
        self._publish_sample(y, msg.header.stamp, was_stale)   # when the driver sampled it

    def on_array(self, msg: Float64MultiArray) -> None:
        if self._waiting():
            return
        was_stale = self.core.stale
        y = self.core.on_array(msg.data, stamp_s=time.monotonic())
        stamp(self, self._out.header)     # an array has no stamp: when it came
        self._publish_sample(y, self._out.header.stamp, was_stale)

    def _publish_sample(self, y, sampled, was_stale: bool) -> None:
        """Publish the sample ``y`` (None: ignored) stamped ``sampled``; then the held first
        command, if any, goes to the driver."""
        core = self.core
        if y is None:
            reasons = core.counters.reasons
            self.get_logger().warn(f'sample ignored: {", ".join(reasons.values())}',
                                   throttle_duration_sec=5.0)
            return
        if was_stale:
            self.get_logger().info(
                f'sensor data back after {core.recovered_at - core.stale_since:.3f} s '
                f'stale; resuming at step {core.step}')
            self._publish_health()
        c = core.counters
        out = self._out
        out.header.stamp = sampled
        out.step = core.step
        out.y = y.tolist()
        out.u_applied = core.applied.tolist()
        out.command_step = core.command_step
        out.command_mode = core.command_mode
        out.safe_steps = c.safe_samples
        out.deadline_misses = c.deadline_misses
        out.late_ticks = c.late_samples
        out.foreign_commands = self.sources.rejected
        out.unverified_commands = self.sources.unknown
        self.output_pub.publish(out)
        raw = core.release_first(time.monotonic())
        if raw is not None:
            self._send(raw)    # the first command, at the start of a driver period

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
        """A command of the configured regulator: to the driver, clamped and slew-limited
        (one element per input channel, else the safe command)."""
        if self.core.command_lost:
            self.get_logger().info(f'commands back at step {msg.step}; resuming')
        # a uint64 step past int64 is no step of a run (and would not fit the int64
        # command_step of PlantOutput): the command counts, without a step
        step = msg.step if msg.step <= _INT64_MAX else None
        raw = self.core.command(msg.u, now_s=time.monotonic(), step=step)
        if raw is not None:
            self._send(raw)

    def on_timer(self) -> None:
        if len(self.pending):
            for msg in self.pending.resolve(time.monotonic()):
                self.apply_command(msg)
        core, config = self.core, self.core.config
        was_stale = core.stale
        raw = core.stale_command(time.monotonic())
        if raw is not None:
            self._send(raw)
        if core.stale and not was_stale:
            action = (f'sending the safe command ({config.safe_command}, {self._applied()})'
                      if raw is not None else 'no sample yet, nothing sent')
            self.get_logger().error(
                f'sensor data stale: no valid sample on {self._state_topic} for '
                f'{config.stale_periods} periods; {action}')
            self._publish_health()
        if raw is None:
            was_lost = core.command_lost
            raw = core.lost_command(time.monotonic())
            if raw is not None:
                self._send(raw)
                if not was_lost:
                    self.get_logger().warn(
                        f'no command for {config.command_timeout_periods} periods; sending '
                        f'the safe command ({config.safe_command}, {self._applied()})')
                    self._publish_health()

    def close(self) -> None:
        """Stop the plant when the bridge stops: a driver holds its last command for ever."""
        raw = self.core.shutdown_command()
        try:
            for _ in range(3):   # reliable, but the driver may be going down too
                self._send(raw)
        except Exception:  # noqa: BLE001 - the context may be gone (in-process shutdown)
            return
        self.get_logger().info(f'stopped: {self._applied()} sent to the driver')

    def _send(self, raw) -> None:
        """Send the command array ``raw`` (numpy, the driver's units) to the driver."""
        self._cmd.data = raw.tolist()
        self.driver_pub.publish(self._cmd)

    def _applied(self, spec: str = 'g') -> str:
        """The last command sent, with its units (``'0 V'``)."""
        return amounts(self.core.applied, self.core.config.inputs, spec)

    def _health(self) -> tuple:
        b = self.core
        c, config = b.counters, b.config
        y = b.y
        sample = 'no sample' if y is None else amounts(y, config.outputs, '.1f')
        if b.stale:
            level = DiagnosticStatus.ERROR
            message = f'sensor data stale, safe command {self._applied()}'
        else:
            ignored = 'joint states' if config.source == 'joint' else 'arrays'
            counts = (('deadline misses', c.deadline_misses),
                      (f'ignored {ignored}', c.missing_joint + c.short_array
                       + c.nonfinite_values),
                      ('non-finite commands', c.nonfinite_commands),
                      ('malformed commands', c.malformed_commands),
                      ('stale alarms', c.stale_events))
            problems = [f'{n} {name}' for name, n in counts if n]
            level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
            message = f'step {b.step}, {sample} at {self._applied(".1f")}' + ''.join(
                f', {p}' for p in problems)
        if self.sources.rejected or self.sources.unknown:
            level = max(level, DiagnosticStatus.WARN)
            message += (f', {self.sources.rejected} commands from other publishers rejected, '
                        f'{self.sources.unknown} of unverified publishers dropped')
        values = {k: v for k, v in vars(c).items() if k != 'reasons'}
        values['foreign_commands'] = self.sources.rejected
        values['unverified_commands'] = self.sources.unknown
        values.update(step=b.step, stale=b.stale)
        for i, (channel, value) in enumerate(zip(config.outputs, () if y is None else y)):
            values[channel.name or f'y[{i}]'] = f'{value:.6g}'
        for channel, value in zip(config.inputs, b.applied):
            values[channel.label] = f'{value:.3f}'     # the motor's: 'voltage'
        return level, message, values

    def destroy_node(self) -> None:
        self.command_sub.destroy()
        super().destroy_node()


def main(args=None) -> None:
    """The ``bridge`` executable: the node named ``bridge``."""
    sys.exit(run_node(functools.partial(BridgeNode, name='bridge'), args, last_words=True))


def motor_main(args=None) -> None:
    """The ``motor_bridge`` executable: the node named ``motor_bridge``."""
    sys.exit(run_node(BridgeNode, args, last_words=True))


if __name__ == '__main__':
    main()
