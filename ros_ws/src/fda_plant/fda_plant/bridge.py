"""Motor bridge: the plant's hardware mode, between the FDA graph and a motor driver (chapter V).

The FDA graph speaks in plant samples y(k) (the speed, in rpm) and commands u(k) (the armature
voltage, in V); a ros2_control-style driver speaks in ``sensor_msgs/JointState`` (velocity in
rad/s) and a forward command (V). :class:`MotorBridge` maps one to the other and guards the
hardware: every command is clamped to [``v_min``, ``v_max``] and slew-rate limited, a non-finite
command is replaced by the safe command, and sensor data older than ``stale_periods`` periods
raises a stale alarm during which only the safe command goes out. No rclpy here: the node
(:mod:`fda_plant.bridge_node`) is a thin wrapper.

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

from fda_core.codes import MODE_COMMANDED, MODE_HELD, MODE_NO_COMMAND, MODE_SAFE

from .motor import RPM

UNITS = ('rpm', 'rad_s')
SAFE = ('zero', 'hold')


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
    missing_joint: int = 0        # joint-state messages without the configured joint
    nonfinite_velocity: int = 0   # ... with a NaN/inf or missing velocity for it
    commands: int = 0             # commands from the graph
    nonfinite_commands: int = 0   # ... replaced by the safe command (NaN/inf)
    clamped: int = 0              # ... clamped to [v_min, v_max]
    rate_limited: int = 0         # ... cut by the slew-rate limit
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


class MotorBridge:
    """Map joint states to plant samples and plant commands to driver commands, safely.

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
        self.counters = BridgeCounters()
        self.step = -1                 # k of the latest sample; -1 before the first
        self.value: float | None = None   # latest plant output (config.units)
        self.last_sent = self._clamp(0.0)[0]   # last voltage sent to the driver (V)
        self.command_step = -1         # step of the command behind last_sent; -1 if none/safe
        self.stale = False
        self.stale_since: float | None = None     # time the current/last alarm began (s)
        self.recovered_at: float | None = None    # time data last came back (s)
        self._last_data = float(start_s)
        self._answered = False         # the command for the latest step has arrived
        self._commanded = False        # any command has arrived (deadline misses count after)
        self._last_command: float | None = None   # time of the latest command (s)
        self.command_lost = False      # commands stopped (see command_timeout_periods)
        self._safe = False             # last_sent is the safe command (or the shutdown one)
        self._first: float | None = None   # the first command (V), held for the next sample

    # -- sensor side ---------------------------------------------------------------------------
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
        c = self.counters
        names = list(names)
        if self.config.joint not in names:
            c.missing_joint += 1
            c.reasons['missing_joint'] = f'{self.config.joint!r} not in {names}'
            return None
        i = names.index(self.config.joint)
        w = velocities[i] if i < len(velocities) else math.nan
        if not math.isfinite(w):
            c.nonfinite_velocity += 1
            c.reasons['nonfinite_velocity'] = f'velocity of {self.config.joint!r} is {w!r}'
            return None
        if self.step >= 0 and stamp_s - self._last_data > 1.5 * self.config.period:
            c.late_samples += 1
        if self.step >= 0 and self._commanded and not self._answered:
            c.deadline_misses += 1
        if self.stale:
            self.stale = False
            self.recovered_at = stamp_s
            c.recoveries += 1
        self._last_data = stamp_s
        self._answered = False
        if self.step == 0 and not self._commanded:
            c.resent_first += 1       # the graph has not answered y(0) yet: y(0) again
        else:
            self.step += 1
        c.samples += 1
        c.safe_samples += self.command_mode == MODE_SAFE
        self.value = w / RPM if self.config.units == 'rpm' else float(w)
        return self.value

    def release_first(self, now_s: float) -> float | None:
        """The first command's voltage (V), to send right after the sample just taken (a y(0)
        again) has gone out, at ``now_s`` (s); ``None`` if no first command is held."""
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
        self._last_data = float(stamp_s)
        if self.stale:             # the sensor has come (the driver started after the bridge)
            self.stale = False
            self.recovered_at = float(stamp_s)
            self.counters.recoveries += 1

    def check_stale(self, now_s: float) -> bool:
        """Whether the sensor data is stale at ``now_s`` (s): no valid sample for more than
        ``stale_periods`` periods. The first detection of an alarm is counted in
        ``stale_events``; it ends with the next valid sample."""
        if not self.stale and now_s - self._last_data > self.config.stale_after:
            self.stale = True
            self.stale_since = now_s
            self.counters.stale_events += 1
        return self.stale

    def stale_command(self, now_s: float) -> float | None:
        """The safe command (V) to send at ``now_s`` (s) while the data is stale
        (:meth:`check_stale`), or None: the data is fresh, or no sample has come yet. Before
        the first sample the bridge has sent nothing there is to make safe (the alarm still
        stands), and a command then would start the driver ahead of the graph."""
        if not self.check_stale(now_s) or self.counters.samples == 0:
            return None
        return self.safe()

    def lost_command(self, now_s: float) -> float | None:
        """The safe command (V) to send at ``now_s`` (s) when the commands have stopped for
        more than ``command_timeout_periods`` periods (counted once in ``command_losses``
        per loss), or None: no command yet, or they are coming. The next command ends it."""
        if self._last_command is None:
            return None
        if now_s - self._last_command <= self.config.command_timeout_periods * self.config.period:
            return None
        if not self.command_lost:
            self.command_lost = True
            self.counters.command_losses += 1
        return self.safe()

    # -- command side --------------------------------------------------------------------------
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
        self.counters.commands += 1
        if step == 0 and self.step == 0 and not self._commanded:
            self._first = u_volts    # (a re-sent answer replaces it)
            return None
        return self._apply(u_volts, now_s, step)

    def _apply(self, u_volts: float, now_s: float, step: int | None) -> float:
        c = self.counters
        self._commanded = True
        self._last_command = now_s
        if self.command_lost:
            self.command_lost = False
            c.command_recoveries += 1
        if step is not None:
            if step == self.command_step:
                c.duplicate_commands += 1
                return self.last_sent
            if step == self.step:
                self._answered = True
            elif step < self.step:
                c.late_commands += 1
        if self.check_stale(now_s):
            return self.safe()
        if not math.isfinite(u_volts):
            c.nonfinite_commands += 1
            c.reasons['nonfinite_commands'] = f'command {u_volts!r} V'
            return self.safe()
        v, clamped = self._clamp(float(u_volts))
        c.clamped += clamped
        limit = self.config.max_step
        if abs(v - self.last_sent) > limit:
            v = self.last_sent + math.copysign(limit, v - self.last_sent)
            c.rate_limited += 1
        self.last_sent = v
        self.command_step = -1 if step is None else step
        self._safe = False
        return v

    @property
    def command_mode(self) -> int:
        """How the input over the latest sample was chosen, as the simulated plant reports it
        (``PlantOutput.command_mode``): NO_COMMAND before the first command, SAFE while the
        safe command is out, COMMANDED when the previous step's command came in time, else
        HELD (the last voltage sent went on acting)."""
        if not self._commanded:
            return MODE_NO_COMMAND
        if self._safe:
            return MODE_SAFE
        return MODE_COMMANDED if self.command_step == self.step - 1 else MODE_HELD

    def shutdown_command(self) -> float:
        """What goes out when the bridge stops (V): 0 V clamped to the limits, whatever
        ``safe_command`` says ('hold' would leave the motor running with nobody watching)."""
        self.last_sent = self._clamp(0.0)[0]
        self.command_step = -1
        self._safe = True
        return self.last_sent

    def safe(self) -> float:
        """The safe command to send (V): 0 V (clamped to the limits) or the last voltage sent,
        as ``config.safe_command`` says; counted in ``safe_commands``."""
        self.counters.safe_commands += 1
        if self.config.safe_command == 'zero':
            self.last_sent = self._clamp(0.0)[0]
        self.command_step = -1
        self._safe = True
        return self.last_sent

    def _clamp(self, v: float) -> tuple:
        lo, hi = self.config.v_min, self.config.v_max
        clamped = min(max(v, lo), hi)
        return clamped, int(clamped != v)
