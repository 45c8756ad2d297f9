"""Bridges: the plant's hardware mode, between the FDA graph and a ros2_control-style driver.

The FDA graph speaks in plant samples y(k) and commands u(k); a ros2_control plant speaks in
``sensor_msgs/JointState`` (or a ``std_msgs/Float64MultiArray``) and the forward command of a
``Float64MultiArray``. :class:`ChannelBridge` maps one to the other through the channels of a
:class:`fda_plant.bridge_channels.ChannelBridgeConfig` (where each y_i is read and in which
units, where each u_j goes) and guards the hardware: every u_j is clamped to its limits and
slew-rate limited, a command with a non-finite or missing element is replaced by the safe
command on every channel, and sensor data older than ``stale_periods`` periods raises a stale
alarm during which only the safe command goes out. A sample is one message carrying every
output channel (see :mod:`fda_plant.bridge_channels`). No rclpy here: the nodes are thin
wrappers.

:class:`MotorBridge` is the DC motor of chapter V (:class:`BridgeConfig`: the speed, in rpm
or rad/s, from one joint's velocity in rad/s; the armature voltage, in V, as element 0 of the
command): one configuration of :class:`ChannelBridge`, with a scalar face
(:mod:`fda_plant.bridge_node` wraps it).

Step accounting follows the real-time mode of the simulated plant
(:class:`fda_plant.loop.PlantLoop`): every valid sensor sample is a step k; a sample that comes
before the command answering the previous step is a deadline miss. Until the first command
arrives, every sample is sent again as step 0 (with its fresh value), as the plant re-sends y(0)
while the graph connects, so start-up latency is neither a tracking error nor a deadline miss.
The first command (the answer to y(0)) is held until the next sample, which goes out as y(0)
once more, and is sent to the driver right after it: it then starts at the beginning of a
driver period, as every later command does, and the sample after is y(1). Sent at once it
would come at any phase of the period, and when it reached the driver just after a tick, that
tick's sample (taken at rest) would count as y(1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from fda_core.codes import MODE_COMMANDED, MODE_HELD, MODE_NO_COMMAND, MODE_SAFE
from fda_core.errors import FdaError, ParameterError, ScenarioError

from .bridge_channels import (SAFE_COMMANDS, ChannelBridgeConfig, InputChannel, OutputChannel,
                              read_bridge_file)

UNITS = ('rpm', 'rad_s')
SAFE = SAFE_COMMANDS
# the fields of a BridgeConfig, which are also the bridge node's parameters of the same name
MOTOR_FIELDS = ('joint', 'units', 'v_min', 'v_max', 'rate_limit', 'period', 'stale_periods',
                'safe_command', 'command_timeout_periods')


@dataclass(frozen=True)
class BridgeConfig:
    """Configuration of a :class:`MotorBridge`.

    Parameters
    ----------
    joint : str
        Name of the motor joint in the joint states.
    units : str
        Units of the plant output: ``'rpm'`` or ``'rad_s'`` (the joint velocity is in rad/s).
    v_min, v_max : float
        Limits of the armature voltage sent to the driver (V); ``v_min < v_max``.
    rate_limit : float
        Slew-rate limit (V/s): a command moves at most ``rate_limit * period`` V from the last
        one sent; 0 disables the limit.
    period : float
        Sampling period of the driver (s).
    stale_periods : int
        Sensor data is stale after this many periods without a valid sample.
    safe_command : str
        What goes out while stale or instead of a non-finite command: ``'zero'`` (0 V, clamped
        to the limits) or ``'hold'`` (the last voltage sent).
    command_timeout_periods : int
        Once commands have come, this many periods without one is a command loss: the safe
        command goes out every period until commands return (the end of a run, a regulator
        that died: a driver would otherwise hold the last voltage for ever).
    """

    joint: str = 'motor_joint'
    units: str = 'rpm'
    v_min: float = -90.0
    v_max: float = 90.0
    rate_limit: float = 1000.0
    period: float = 0.01
    stale_periods: int = 5
    safe_command: str = 'zero'
    command_timeout_periods: int = 30   # 0.3 s at 100 Hz: well above a loaded host's pauses
    _channels: ChannelBridgeConfig = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        if not self.joint:
            raise ValueError('joint must not be empty')
        if self.units not in UNITS:
            raise ValueError(f'units must be one of {", ".join(UNITS)}, got {self.units!r}')
        if self.safe_command not in SAFE:
            raise ValueError(f'safe_command must be one of {", ".join(SAFE)}, '
                             f'got {self.safe_command!r}')
        if not (math.isfinite(self.v_min) and math.isfinite(self.v_max)
                and self.v_min < self.v_max):
            raise ValueError(f'need finite v_min < v_max, got {self.v_min!r}, {self.v_max!r}')
        if not (math.isfinite(self.rate_limit) and self.rate_limit >= 0):
            raise ValueError(f'rate_limit must be >= 0, got {self.rate_limit!r}')
        if not (math.isfinite(self.period) and self.period > 0):
            raise ValueError(f'period must be > 0, got {self.period!r}')
        if self.stale_periods < 1:
            raise ValueError(f'stale_periods must be >= 1, got {self.stale_periods!r}')
        if self.command_timeout_periods < 1:
            raise ValueError(f'command_timeout_periods must be >= 1, got '
                             f'{self.command_timeout_periods!r}')
        object.__setattr__(self, '_channels', ChannelBridgeConfig(
            outputs=(OutputChannel(joint=self.joint, field='velocity', units=self.units),),
            inputs=(InputChannel(limits=(self.v_min, self.v_max), slew_rate=self.rate_limit,
                                 units='V', name='voltage'),),
            period=self.period, stale_periods=self.stale_periods,
            safe_command=self.safe_command,
            command_timeout_periods=self.command_timeout_periods))

    @property
    def channels(self) -> ChannelBridgeConfig:
        """The generic bridge's configuration of this motor: one output, the joint's
        velocity in ``units``; one input, the voltage, element 0 of the command array, in
        [``v_min``, ``v_max``] at most ``rate_limit`` V/s."""
        return self._channels

    @property
    def max_step(self) -> float:
        """Largest voltage change per command (V); ``inf`` without a rate limit."""
        return self.rate_limit * self.period if self.rate_limit > 0 else math.inf

    @property
    def stale_after(self) -> float:
        """Age of the last valid sensor sample that makes the data stale (s)."""
        return self.stale_periods * self.period


@dataclass
class BridgeCounters:
    """What the bridge counted (all counts)."""

    samples: int = 0              # valid sensor samples (steps)
    missing_joint: int = 0        # joint-state messages without a configured joint
    short_array: int = 0          # array messages without a configured element
    nonfinite_values: int = 0     # ... with a NaN/inf or missing value for a channel
    commands: int = 0             # commands from the graph
    nonfinite_commands: int = 0   # ... replaced by the safe command (a NaN/inf element)
    malformed_commands: int = 0   # ... replaced by the safe command (not one element per u_j)
    clamped: int = 0              # ... clamped to a channel's limits
    rate_limited: int = 0         # ... cut by a channel's slew-rate limit
    duplicate_commands: int = 0   # ... re-sent for a step already applied (ignored)
    late_commands: int = 0        # ... for a step older than the latest sample (applied)
    safe_commands: int = 0        # safe commands sent (stale data, non-finite command)
    deadline_misses: int = 0      # samples that came before the previous step's command
    late_samples: int = 0         # samples more than 1.5 periods after the previous one
    resent_first: int = 0         # samples sent again as step 0 before the first command
    safe_samples: int = 0         # samples over which the safe command was the one applied
    stale_events: int = 0         # times the sensor data went stale
    recoveries: int = 0           # times it came back
    command_losses: int = 0       # times the commands stopped for command_timeout_periods
    command_recoveries: int = 0   # times they came back
    reasons: dict = field(default_factory=dict)   # last rejection reason per counter

    @property
    def nonfinite_velocity(self) -> int:
        """The motor bridge's name of ``nonfinite_values`` (its one channel is a velocity)."""
        return self.nonfinite_values


class ChannelBridge:
    """Map a plant's sensor messages to samples y and the graph's commands u to the plant's
    command array, safely, for n_y outputs and n_u inputs.

    Times (``stamp_s``, ``now_s``) are seconds on one monotonic clock, the node's. Vectors are
    in channel order: y_i of ``config.outputs[i]`` (its units), u_j of ``config.inputs[j]``;
    the command array returned for the driver has u_j's raw value at ``inputs[j].index``.

    Parameters
    ----------
    config : ChannelBridgeConfig
        Channels, period, staleness and safe command.
    start_s : float
        Time the bridge started (s): before the first sample the data goes stale
        ``stale_periods`` periods after it.
    """

    def __init__(self, config: ChannelBridgeConfig, *, start_s: float = 0.0) -> None:
        self.config = config
        self.counters = BridgeCounters()
        self.step = -1                 # k of the latest sample; -1 before the first
        self._y: tuple | None = None   # latest plant outputs (channel units)
        self._zero = tuple(channel.clamp(0.0)[0] for channel in config.inputs)
        self._applied = self._zero     # last command sent (channel units)
        self.command_step = -1         # step of the command behind it; -1 if none/safe
        self.stale = False
        self.stale_since: float | None = None     # time the current/last alarm began (s)
        self.recovered_at: float | None = None    # time data last came back (s)
        self.last_data = float(start_s)           # time of the latest valid sample (s)
        self._answered = False         # the command for the latest step has arrived
        self._commanded = False        # any command has arrived (deadline misses count after)
        self._last_command: float | None = None   # time of the latest command (s)
        self.command_lost = False      # commands stopped (see command_timeout_periods)
        self._safe = False             # the last command is the safe (or the shutdown) one
        self._first: tuple | None = None   # the first command, held for the next sample

    @property
    def y(self) -> np.ndarray | None:
        """The latest plant outputs, shape (n_y,), in the channels' units; None before the
        first sample."""
        return None if self._y is None else np.array(self._y)

    @property
    def applied(self) -> np.ndarray:
        """The last command sent, shape (n_u,), in the channels' units (the plant's
        ``u_applied``; 0 clamped to the limits before any)."""
        return np.array(self._applied)

    # -- sensor side ---------------------------------------------------------------------------
    def on_joint_state(self, names: Sequence[str], *, stamp_s: float,
                       position: Sequence[float] = (), velocity: Sequence[float] = (),
                       effort: Sequence[float] = ()) -> np.ndarray | None:
        """A ``JointState`` message arrived at ``stamp_s`` (s), for a bridge of joint channels.

        Parameters
        ----------
        names : sequence of str
            Joint names of the message.
        stamp_s : float
            Time of the sample (s), on the clock of :meth:`check_stale`.
        position, velocity, effort : sequence of float
            The message's fields, parallel to ``names`` (SI units; may be empty).

        Returns
        -------
        numpy.ndarray or None
            y, shape (n_y,), which starts a new step; ``None`` if a configured joint is absent
            (``missing_joint``) or its field missing or non-finite (``nonfinite_values``; the
            reason in ``counters.reasons``): such a message does not refresh the staleness
            clock.
        """
        self._expect('joint')
        fields = {'position': position, 'velocity': velocity, 'effort': effort}
        names = list(names)
        values = []
        for channel in self.config.outputs:
            if channel.joint not in names:
                self.counters.missing_joint += 1
                self.counters.reasons['missing_joint'] = f'{channel.joint!r} not in {names}'
                return None
            i = names.index(channel.joint)
            column = fields[channel.field]
            raw = column[i] if i < len(column) else math.nan
            values.append(self._converted(channel, raw, f'{channel.field} of {channel.joint!r}'))
            if values[-1] is None:
                return None
        return self._take(tuple(values), stamp_s)

    def on_array(self, data: Sequence[float], *, stamp_s: float) -> np.ndarray | None:
        """A ``Float64MultiArray`` arrived at ``stamp_s`` (s), for a bridge of array channels.

        Parameters
        ----------
        data : sequence of float
            The message's elements (the units of the channels' ``raw_units``).
        stamp_s : float
            Time of the sample (s).

        Returns
        -------
        numpy.ndarray or None
            y, shape (n_y,), which starts a new step; ``None`` if the array is too short for a
            channel (``short_array``) or a value is non-finite (``nonfinite_values``).
        """
        self._expect('array')
        values = []
        for channel in self.config.outputs:
            if channel.index >= len(data):
                self.counters.short_array += 1
                self.counters.reasons['short_array'] = (
                    f'{channel.label} is element {channel.index}, the array has {len(data)}')
                return None
            values.append(self._converted(channel, data[channel.index],
                                          f'element {channel.index}'))
            if values[-1] is None:
                return None
        return self._take(tuple(values), stamp_s)

    def _expect(self, source: str) -> None:
        if self.config.source != source:
            raise FdaError(f'this bridge reads {self.config.source} channels, not {source} '
                           f'messages')

    def _converted(self, channel: OutputChannel, raw: float, what: str) -> float | None:
        y = channel.convert(float(raw))
        if math.isfinite(y):
            return y
        self.counters.nonfinite_values += 1
        self.counters.reasons['nonfinite_values'] = f'{what} is {raw!r}' + (
            f' ({y!r} once scaled)' if math.isfinite(raw) else '')
        return None

    def _take(self, y: tuple, stamp_s: float) -> np.ndarray:
        """The valid sample ``y`` at ``stamp_s`` (s): the step and deadline accounting."""
        c = self.counters
        if self.step >= 0 and stamp_s - self.last_data > 1.5 * self.config.period:
            c.late_samples += 1
        if self.step >= 0 and self._commanded and not self._answered:
            c.deadline_misses += 1
        if self.stale:
            self.stale = False
            self.recovered_at = stamp_s
            c.recoveries += 1
        self.last_data = stamp_s
        self._answered = False
        if self.step == 0 and not self._commanded:
            c.resent_first += 1       # the graph has not answered y(0) yet: y(0) again
        else:
            self.step += 1
        c.samples += 1
        c.safe_samples += self.command_mode == MODE_SAFE
        self._y = y
        return np.array(y)

    def release_first(self, now_s: float) -> np.ndarray | None:
        """The command array of the first command, to send right after the sample just taken
        (a y(0) again) has gone out, at ``now_s`` (s); ``None`` if no first command is held."""
        if self._first is None:
            return None
        first, self._first = self._first, None
        return self._apply(first, now_s, 0)

    def hold_off(self, stamp_s: float) -> None:
        """A sample arrived at ``stamp_s`` (s) that the bridge does not take yet (it waits for
        the driver to listen): the sensor is alive, so the staleness clock restarts, but no
        step begins."""
        if self.counters.samples:
            return
        self.last_data = float(stamp_s)
        if self.stale:             # the sensor has come (the driver started after the bridge)
            self.stale = False
            self.recovered_at = float(stamp_s)
            self.counters.recoveries += 1

    def check_stale(self, now_s: float) -> bool:
        """Whether the sensor data is stale at ``now_s`` (s): no valid sample for more than
        ``stale_periods`` periods. The first detection of an alarm is counted in
        ``stale_events``; it ends with the next valid sample."""
        if not self.stale and now_s - self.last_data > self.config.stale_after:
            self.stale = True
            self.stale_since = now_s
            self.counters.stale_events += 1
        return self.stale

    def stale_command(self, now_s: float) -> np.ndarray | None:
        """The safe command array to send at ``now_s`` (s) while the data is stale
        (:meth:`check_stale`), or None: the data is fresh, or no sample has come yet. Before
        the first sample the bridge has sent nothing there is to make safe (the alarm still
        stands), and a command then would start the driver ahead of the graph."""
        if not self.check_stale(now_s) or self.counters.samples == 0:
            return None
        return self.safe()

    def lost_command(self, now_s: float) -> np.ndarray | None:
        """The safe command array to send at ``now_s`` (s) when the commands have stopped for
        more than ``command_timeout_periods`` periods (counted once in ``command_losses``
        per loss), or None: no command yet, or they are coming. The next command ends it."""
        if self._last_command is None:
            return None
        if now_s - self._last_command <= self.config.command_timeout:
            return None
        if not self.command_lost:
            self.command_lost = True
            self.counters.command_losses += 1
        return self.safe()

    # -- command side --------------------------------------------------------------------------
    def command(self, u: Sequence[float], *, now_s: float,
                step: int | None = None) -> np.ndarray | None:
        """The command array to send for the graph's command ``u`` at ``now_s`` (s), or
        ``None`` for the first command answering y(0): it goes out after the next sample
        (:meth:`release_first`).

        Parameters
        ----------
        u : sequence of float
            The command, shape (n_u,), in the input channels' units.
        now_s : float
            Time it arrived (s).
        step : int, optional
            The sample it answers, for the deadline accounting: a re-sent command for the step
            already applied is ignored (the last command is returned), one for an older step is
            applied and counted late.

        Returns
        -------
        numpy.ndarray or None
            The command array, shape (n_u,): each u_j clamped to its limits, then moved at most
            ``slew_rate * period`` from the last one sent, then scaled to raw; the safe command
            instead for a command of the wrong size or with a non-finite element, and for any
            command while the data is stale.
        """
        self.counters.commands += 1
        if step == 0 and self.step == 0 and not self._commanded:
            self._first = tuple(u)    # (a re-sent answer replaces it)
            return None
        return self._apply(tuple(u), now_s, step)

    def _apply(self, u: tuple, now_s: float, step: int | None) -> np.ndarray:
        c = self.counters
        self._commanded = True
        self._last_command = now_s
        if self.command_lost:
            self.command_lost = False
            c.command_recoveries += 1
        if step is not None:
            if step == self.command_step:
                c.duplicate_commands += 1
                return self._raw()
            if step == self.step:
                self._answered = True
            elif step < self.step:
                c.late_commands += 1
        if self.check_stale(now_s):
            return self.safe()
        if not self._valid(u):
            return self.safe()
        self._applied = self._limited(u)
        self.command_step = -1 if step is None else step
        self._safe = False
        return self._raw()

    def _valid(self, u: tuple) -> bool:
        """Whether ``u`` has one finite element per input channel (else counted)."""
        c, inputs = self.counters, self.config.inputs
        if len(u) != len(inputs):
            c.malformed_commands += 1
            c.reasons['malformed_commands'] = f'{len(u)} elements for {len(inputs)} inputs'
            return False
        for channel, value in zip(inputs, u):
            if not math.isfinite(value):
                c.nonfinite_commands += 1
                c.reasons['nonfinite_commands'] = (f'command {channel.label} = {value!r} '
                                                   f'{channel.units}').rstrip()
                return False
        return True

    def _limited(self, u: tuple) -> tuple:
        """``u`` clamped to each channel's limits, then slew-rate limited (channel units)."""
        out, clamped, limited = [], 0, 0
        channels = zip(self.config.inputs, u, self._applied, self.config.max_steps)
        for channel, value, last, limit in channels:
            v, was_clamped = channel.clamp(float(value))
            clamped |= was_clamped
            if abs(v - last) > limit:
                v = last + math.copysign(limit, v - last)
                limited = 1
            out.append(v)
        self.counters.clamped += clamped
        self.counters.rate_limited += limited
        return tuple(out)

    def _raw(self) -> np.ndarray:
        """The command array of the last command sent: u_j's raw value at its index."""
        raw = np.empty(self.config.n_u)
        for channel, value in zip(self.config.inputs, self._applied):
            raw[channel.index] = channel.to_raw(value)
        return raw

    @property
    def command_mode(self) -> int:
        """How the input over the latest sample was chosen, as the simulated plant reports it
        (``PlantOutput.command_mode``): NO_COMMAND before the first command, SAFE while the
        safe command is out, COMMANDED when the previous step's command came in time, else
        HELD (the last command sent went on acting)."""
        if not self._commanded:
            return MODE_NO_COMMAND
        if self._safe:
            return MODE_SAFE
        return MODE_COMMANDED if self.command_step == self.step - 1 else MODE_HELD

    def shutdown_command(self) -> np.ndarray:
        """The command array that goes out when the bridge stops: every u_j = 0 clamped to its
        limits, whatever ``safe_command`` says ('hold' would leave the plant running with
        nobody watching)."""
        self._applied = self._zero
        self.command_step = -1
        self._safe = True
        return self._raw()

    def safe(self) -> np.ndarray:
        """The safe command array to send: every u_j = 0 (clamped to its limits) or the last
        command sent, as ``config.safe_command`` says; counted in ``safe_commands``."""
        self.counters.safe_commands += 1
        if self.config.safe_command == 'zero':
            self._applied = self._zero
        self.command_step = -1
        self._safe = True
        return self._raw()


def _core(name: str, doc: str) -> property:
    """A read-only attribute of the :class:`ChannelBridge` behind a :class:`MotorBridge`."""
    return property(lambda self: getattr(self.core, name), doc=doc)


def _scalar(vector: np.ndarray | None) -> float | None:
    """The one element of a vector of the motor's one channel, as a float; None stays."""
    return None if vector is None else float(vector[0])


class MotorBridge:
    """Map joint states to plant samples and plant commands to driver commands, safely: the
    :class:`ChannelBridge` of :attr:`BridgeConfig.channels`, with a scalar face.

    Times (``stamp_s``, ``now_s``) are seconds on one monotonic clock, the node's.

    Parameters
    ----------
    config : BridgeConfig
        Joint, units, limits, period, staleness and safe command.
    start_s : float
        Time the bridge started (s): before the first sample the data goes stale
        ``stale_periods`` periods after it.
    """

    def __init__(self, config: BridgeConfig = BridgeConfig(), *, start_s: float = 0.0) -> None:
        self.config = config
        self.core = ChannelBridge(config.channels, start_s=start_s)

    counters = _core('counters', 'What the bridge counted (:class:`BridgeCounters`).')
    step = _core('step', 'k of the latest sample; -1 before the first.')
    command_step = _core('command_step', 'Step of the command behind ``last_sent``; -1 if '
                         'none or safe.')
    stale = _core('stale', 'Whether the stale alarm stands.')
    stale_since = _core('stale_since', 'Time the current or last alarm began (s).')
    recovered_at = _core('recovered_at', 'Time data last came back (s).')
    command_lost = _core('command_lost', 'Whether the commands have stopped.')
    command_mode = _core('command_mode', 'How the input over the latest sample was chosen '
                         '(:attr:`ChannelBridge.command_mode`).')
    _last_data = _core('last_data', 'Time of the latest valid sample (s) (the node test '
                       'reads it under this name).')

    @property
    def value(self) -> float | None:
        """The latest plant output (``config.units``); None before the first sample."""
        y = self.core.y
        return None if y is None else float(y[0])

    @property
    def last_sent(self) -> float:
        """The last voltage sent to the driver (V)."""
        return float(self.core.applied[0])

    def on_joint_state(self, names, velocities, stamp_s: float) -> float | None:
        """A joint-state message arrived at ``stamp_s`` (s).

        Parameters
        ----------
        names : sequence of str
            Joint names of the message.
        velocities : sequence of float
            Joint velocities (rad/s), parallel to ``names``.
        stamp_s : float
            Time of the sample (s), on the clock of :meth:`check_stale`.

        Returns
        -------
        float or None
            The configured joint's speed in ``config.units`` (rpm or rad/s), which starts a new
            step; ``None`` if the joint is absent or its velocity missing or non-finite (counted
            in ``missing_joint`` / ``nonfinite_velocity``, the reason in ``counters.reasons``;
            such a message does not refresh the staleness clock).
        """
        return _scalar(self.core.on_joint_state(names, stamp_s=stamp_s, velocity=velocities))

    def release_first(self, now_s: float) -> float | None:
        """The first command's voltage (V), to send right after the sample just taken (a y(0)
        again) has gone out, at ``now_s`` (s); ``None`` if no first command is held."""
        return _scalar(self.core.release_first(now_s))

    def hold_off(self, stamp_s: float) -> None:
        """A sample arrived at ``stamp_s`` (s) that the bridge does not take yet
        (:meth:`ChannelBridge.hold_off`)."""
        self.core.hold_off(stamp_s)

    def check_stale(self, now_s: float) -> bool:
        """Whether the sensor data is stale at ``now_s`` (s)
        (:meth:`ChannelBridge.check_stale`)."""
        return self.core.check_stale(now_s)

    def stale_command(self, now_s: float) -> float | None:
        """The safe voltage (V) to send at ``now_s`` (s) while the data is stale, or None
        (:meth:`ChannelBridge.stale_command`)."""
        return _scalar(self.core.stale_command(now_s))

    def lost_command(self, now_s: float) -> float | None:
        """The safe voltage (V) to send at ``now_s`` (s) when the commands have stopped, or
        None (:meth:`ChannelBridge.lost_command`)."""
        return _scalar(self.core.lost_command(now_s))

    def command(self, u_volts: float, now_s: float, step: int | None = None) -> float | None:
        """The voltage (V) to send for the graph's command ``u_volts`` (V) at ``now_s`` (s),
        or ``None`` for the first command answering y(0): it goes out after the next sample
        (:meth:`release_first`).

        Clamped to [``v_min``, ``v_max``], then moved at most ``rate_limit * period`` V from the
        last voltage sent. A non-finite command, or any command while the data is stale, gives
        the safe command instead. ``step`` (the sample the command answers, optional) serves
        the deadline accounting: a re-sent command for the step already applied is ignored
        (the last voltage is returned), one for an older step is applied and counted late.
        """
        return _scalar(self.core.command((u_volts,), now_s=now_s, step=step))

    def shutdown_command(self) -> float:
        """What goes out when the bridge stops (V): 0 V clamped to the limits, whatever
        ``safe_command`` says ('hold' would leave the motor running with nobody watching)."""
        return float(self.core.shutdown_command()[0])

    def safe(self) -> float:
        """The safe command to send (V): 0 V (clamped to the limits) or the last voltage sent,
        as ``config.safe_command`` says; counted in ``safe_commands``."""
        return float(self.core.safe()[0])


@dataclass(frozen=True, kw_only=True)
class BridgeSetup:
    """What a bridge node runs (:func:`bridge_setup`): the configuration and the topics.

    Parameters
    ----------
    config : ChannelBridgeConfig
        The channels and timing.
    state_topic : str
        The driver's topic the outputs read: ``sensor_msgs/JointState`` for joint channels,
        ``std_msgs/Float64MultiArray`` for array channels (``config.source``).
    command_topic : str
        The forward command controller's topic (``std_msgs/Float64MultiArray``).
    motor : BridgeConfig or None
        The motor configuration the parameters gave (no bridge file), else None.
    path : str
        The bridge file, or empty.
    """

    config: ChannelBridgeConfig
    state_topic: str
    command_topic: str
    motor: BridgeConfig | None = None
    path: str = ''

    def build(self, *, start_s: float) -> tuple:
        """``(face, core)`` started at ``start_s`` (s): a :class:`MotorBridge` and its
        :class:`ChannelBridge` for the motor configuration, else the ChannelBridge twice."""
        if self.motor is not None:
            face = MotorBridge(self.motor, start_s=start_s)
            return face, face.core
        core = ChannelBridge(self.config, start_s=start_s)
        return core, core


def bridge_setup(values: dict, *, defaults: dict) -> BridgeSetup:
    """The bridge a node's parameter ``values`` ask for (``defaults``: the parameters' own).

    Without ``config`` (empty), the motor of :class:`BridgeConfig` from the parameters of
    :data:`MOTOR_FIELDS`, on the topics ``joint_states_topic`` and ``command_topic``. With
    ``config``, the bridge file's channels and timing (:func:`read_bridge_file`); the file
    holds them alone, so a parameter of :data:`MOTOR_FIELDS` set away from its default is
    refused. The topics are the file's ``bridge.state_topic`` and ``bridge.command_topic``
    where it gives them, else the parameters; a parameter set away from its default to
    another topic than the file's is refused. An array bridge names its state topic (the
    default ``joint_states`` is a JointState topic).

    Raises
    ------
    FdaError
        One line: ``parameters: ...`` for a bad motor configuration, a ParameterError naming
        a parameter given twice, or the file's ScenarioError naming the file and the field.
    """
    path = values['config']
    if not path:
        try:
            motor = BridgeConfig(**{name: values[name] for name in MOTOR_FIELDS})
        except ValueError as err:
            raise FdaError(f'parameters: {err}') from err
        return BridgeSetup(config=motor.channels, state_topic=values['joint_states_topic'],
                           command_topic=values['command_topic'], motor=motor)
    for name in MOTOR_FIELDS:
        if values[name] != defaults[name]:
            raise ParameterError(f'{values[name]!r}, but config names a bridge file ({path}), '
                                 'which holds the channels and timing: set it there',
                                 name=name)
    file = read_bridge_file(path)
    topics = {}
    for field_name, param in (('state_topic', 'joint_states_topic'),
                              ('command_topic', 'command_topic')):
        mine, given = getattr(file, field_name), values[param]
        if mine and given != defaults[param] and given != mine:
            raise ParameterError(f'{given!r}, but {path} gives bridge.{field_name}: {mine!r}; '
                                 'name the topic in one place', name=param)
        topics[field_name] = mine or given
    if (file.config.source == 'array' and not file.state_topic
            and values['joint_states_topic'] == defaults['joint_states_topic']):
        raise ScenarioError('missing: the topic of the std_msgs/Float64MultiArray the array '
                            'channels read', path=path, field='bridge.state_topic')
    return BridgeSetup(config=file.config, path=path, **topics)
