"""Channels of the generic bridge: what each plant output y_i is read from and how each command
u_j is sent, the units the bridge converts, and the loader of a params file's bridge block.

A plant that speaks ros2_control's topic conventions publishes its state as
``sensor_msgs/JointState`` (a joint's position, velocity and effort in SI units: rad or m,
rad/s or m/s, N·m or N) or as a ``std_msgs/Float64MultiArray``, and takes its command as the
``Float64MultiArray`` of a forward command controller. :class:`OutputChannel` says where y_i
comes from (a joint and one of its fields, or an element of the array) and maps it into the
channel's units, y = scale·raw + offset; :class:`InputChannel` says which element of the
command array u_j becomes, raw = scale·u + offset, and the limits and slew rate that guard it.
:class:`ChannelBridgeConfig` gathers them with the timing of the bridge
(:class:`fda_plant.bridge.ChannelBridge`, the state machine, has no rclpy either).

A sample is one message: every output channel of a bridge reads the same source, either the
joints of one ``JointState`` topic (ros2_control's joint state broadcaster puts every joint in
each message) or the elements of one ``Float64MultiArray`` topic. Pairing the messages of two
topics into one sample would need a rule (by stamp, within a window) a ros2_control plant does
not need; a configuration that mixes the two is refused.

Configuration errors are :class:`ChannelError` (a ValueError and an FdaError) naming the field,
``outputs[1].units`` in a config; :func:`load_bridge_config` turns them into a
:class:`fda_core.errors.ScenarioError` naming the params file too.
"""
from __future__ import annotations

import dataclasses
import math
from types import MappingProxyType
from typing import Any, Mapping

from fda_core.config import Fields, load_params_yaml
from fda_core.errors import FdaError

from .motor import RPM

SOURCES = ('joint', 'array')
FIELDS = ('position', 'velocity', 'effort')
SAFE_COMMANDS = ('zero', 'hold')
# the blocks a bridge params file may hold, and the topic fields of its bridge block
# excitation: what scripts/identify.sh --excite sends (fda_experiments.excitation)
FILE_BLOCKS = ('bridge', 'excitation')
TOPIC_FIELDS = ('state_topic', 'command_topic')
# the SI unit of each JointState field: a revolute joint's first, a prismatic joint's second
FIELD_UNITS = MappingProxyType({'position': ('rad', 'm'), 'velocity': ('rad/s', 'm/s'),
                                'effort': ('N·m', 'N')})
# (SI unit, unit, size of one unit in the SI unit): the conversions the bridge knows
_UNIT_ROWS = (
    ('rad', 'rad', 1.0), ('rad', 'mrad', 1e-3), ('rad', 'deg', math.pi / 180.0),
    ('rad', 'rev', 2.0 * math.pi),
    ('rad/s', 'rad/s', 1.0), ('rad/s', 'rpm', RPM), ('rad/s', 'deg/s', math.pi / 180.0),
    ('rad/s', 'rev/s', 2.0 * math.pi),
    ('N·m', 'N·m', 1.0), ('N·m', 'mN·m', 1e-3), ('N·m', 'N·mm', 1e-3),
    ('m', 'm', 1.0), ('m', 'cm', 1e-2), ('m', 'mm', 1e-3), ('m', 'um', 1e-6),
    ('m/s', 'm/s', 1.0), ('m/s', 'cm/s', 1e-2), ('m/s', 'mm/s', 1e-3),
    ('m/s', 'km/h', 1.0 / 3.6),
    ('N', 'N', 1.0), ('N', 'mN', 1e-3), ('N', 'kN', 1e3),
)
UNIT_SIZES = MappingProxyType({(si, unit): size for si, unit, size in _UNIT_ROWS})
SI_UNITS = tuple(dict.fromkeys(si for si, _, _ in _UNIT_ROWS))
# ASCII spellings for a params file (ROS parameters spell rad/s 'rad_s')
UNIT_ALIASES = MappingProxyType({
    'rad_s': 'rad/s', 'deg_s': 'deg/s', 'rev_s': 'rev/s', 'm_s': 'm/s', 'cm_s': 'cm/s',
    'mm_s': 'mm/s', 'km_h': 'km/h', 'Nm': 'N·m', 'N_m': 'N·m', 'N*m': 'N·m', 'N.m': 'N·m',
    'mNm': 'mN·m', 'mN_m': 'mN·m', 'mN*m': 'mN·m', 'Nmm': 'N·mm', 'N_mm': 'N·mm',
    'N*mm': 'N·mm', 'µm': 'um'})


class ChannelError(FdaError, ValueError):
    """A bridge channel or configuration is invalid; names the field (``outputs[1].units``)."""

    def __init__(self, reason: str, *, field: str) -> None:
        self.reason = reason
        self.field = field
        super().__init__(f'{field}: {reason}')

    def within(self, prefix: str) -> 'ChannelError':
        """This error with its field inside ``prefix`` (``outputs[1]`` + ``units``)."""
        return ChannelError(self.reason, field=f'{prefix}.{self.field}')


def canonical_unit(units: str) -> str:
    """The table's spelling of ``units`` (``'rad_s'`` -> ``'rad/s'``); others unchanged."""
    return UNIT_ALIASES.get(units, units)


def unit_size(units: str, *, si: str) -> float:
    """Size of one ``units`` in the SI unit ``si`` (rpm in rad/s: 2π/60); a reading in ``si``
    is ``raw / size`` in ``units``.

    Raises
    ------
    ValueError
        The bridge cannot convert ``si`` to ``units``; the message lists what it can.
    """
    units, si = canonical_unit(units), canonical_unit(si)
    try:
        return UNIT_SIZES[si, units]
    except KeyError:
        known = [u for s, u in UNIT_SIZES if s == si]
        hint = (f'; from {si}: {", ".join(known)}' if known
                else f'; SI units: {", ".join(SI_UNITS)}')
        raise ValueError(f'cannot convert {si} to {units!r}{hint} (or give an explicit '
                         f'scale)') from None


def _finite(value: Any) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def _check(ok: bool, field: str, reason: str) -> None:
    if not ok:
        raise ChannelError(reason, field=field)


@dataclasses.dataclass(frozen=True, kw_only=True)
class OutputChannel:
    """Where a plant output y_i comes from, and its units: y = scale·raw + offset.

    Parameters
    ----------
    source : str
        ``'joint'``: a joint of a ``sensor_msgs/JointState``; ``'array'``: an element of a
        ``std_msgs/Float64MultiArray``.
    joint : str
        Name of the joint (``source='joint'``; required there, empty for an array).
    field : str
        Field of the joint read: ``'position'``, ``'velocity'`` or ``'effort'``.
    index : int
        Element of the array (``source='array'``), >= 0.
    units : str
        Units of y_i (``'rpm'``, ``'deg'``, ``'deg/s'``, ...; see :data:`UNIT_SIZES`, with the
        ASCII spellings of :data:`UNIT_ALIASES`); empty: the raw unit.
    raw_units : str
        SI unit of the raw value. Joint: one of :data:`FIELD_UNITS` for the field, empty for a
        revolute joint's (rad, rad/s, N·m); array: an SI unit, or empty (y in the array's own
        units, no conversion).
    scale : float or None
        Explicit scale (units per raw unit), nonzero; None: from the unit table, raw_units to
        units (then a unit the table lacks is an error). With a scale, ``units`` is a label.
    offset : float
        Added after scaling (units).
    name : str
        Label in messages; empty: the joint or ``[index]``.

    Raises
    ------
    ChannelError
        Naming the field (``units``, ``joint``, ...) and the channel.
    """

    source: str = 'joint'
    joint: str = ''
    field: str = 'velocity'
    index: int = 0
    units: str = ''
    raw_units: str = ''
    scale: float | None = None
    offset: float = 0.0
    name: str = ''
    _divisor: float = dataclasses.field(default=1.0, init=False, repr=False, compare=False)
    _factor: float = dataclasses.field(default=1.0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check(self.source in SOURCES, 'source',
               f'expected one of {", ".join(SOURCES)}, got {self.source!r}')
        _check(isinstance(self.name, str), 'name', f'expected a string, got {self.name!r}')
        if self.source == 'joint':
            _check(isinstance(self.joint, str) and bool(self.joint), 'joint',
                   f'a joint channel names its joint, got {self.joint!r}')
            _check(self.field in FIELDS, 'field', f'{self.label}: expected one of '
                   f'{", ".join(FIELDS)}, got {self.field!r}')
        else:
            _check(self.joint == '', 'joint', f'{self.label}: an array channel takes an '
                   f'index, not a joint ({self.joint!r})')
            _check(isinstance(self.index, int) and not isinstance(self.index, bool)
                   and self.index >= 0, 'index', f'expected an integer >= 0, got {self.index!r}')
        _check(isinstance(self.units, str), 'units', f'expected a string, got {self.units!r}')
        _check(_finite(self.offset), 'offset', f'expected a finite number, got {self.offset!r}')
        raw_units = self._raw_units()
        object.__setattr__(self, 'raw_units', raw_units)
        object.__setattr__(self, 'units', self.units or raw_units)
        self._resolve_scale()

    def _raw_units(self) -> str:
        _check(isinstance(self.raw_units, str), 'raw_units',
               f'expected a string, got {self.raw_units!r}')
        raw = canonical_unit(self.raw_units)
        if self.source == 'joint':
            allowed = FIELD_UNITS[self.field]
            raw = raw or allowed[0]
            _check(raw in allowed, 'raw_units', f'{self.label}: a joint {self.field} is in '
                   f'{" or ".join(allowed)}, got {self.raw_units!r}')
        else:
            _check(raw == '' or raw in SI_UNITS, 'raw_units', f'{self.label}: expected an SI '
                   f'unit ({", ".join(SI_UNITS)}) or none, got {self.raw_units!r}')
        return raw

    def _resolve_scale(self) -> None:
        if self.scale is not None:
            _check(_finite(self.scale) and self.scale != 0, 'scale',
                   f'{self.label}: expected a finite nonzero number, got {self.scale!r}')
            object.__setattr__(self, '_factor', float(self.scale))
        elif self.raw_units:
            try:
                object.__setattr__(self, '_divisor',
                                   unit_size(self.units, si=self.raw_units))
            except ValueError as err:
                raise ChannelError(f'{self.label}: {err}', field='units') from err

    @property
    def label(self) -> str:
        """The channel in messages: its name, its joint or ``[index]``."""
        if self.name:
            return self.name
        return repr(self.joint) if self.source == 'joint' else f'[{self.index}]'

    @property
    def gain(self) -> float:
        """The scale in effect (units per raw unit): explicit, or from the unit table."""
        return self._factor / self._divisor

    def convert(self, raw: float) -> float:
        """y_i (``units``) of the raw reading ``raw`` (``raw_units``).

        A table conversion divides by the unit's size (``w / RPM`` for rpm, as the motor
        bridge always did), and a zero offset is not added: a conversion of 1 gives ``raw``
        itself, bit for bit (the sign of a zero included)."""
        y = raw / self._divisor * self._factor
        return y + self.offset if self.offset else y


@dataclasses.dataclass(frozen=True, kw_only=True)
class InputChannel:
    """Where a plant command u_j goes, and its guards: raw = scale·u + offset.

    Parameters
    ----------
    index : int
        Element of the forward command's ``Float64MultiArray`` (>= 0).
    limits : tuple of float
        ``(min, max)`` of u_j (``units``), finite, min < max: every command is clamped there.
    slew_rate : float
        Largest rate of change of u_j (units/s), >= 0; 0: none.
    scale : float
        Raw command per unit of u_j (finite, nonzero).
    offset : float
        Added after scaling (the controller's units).
    units : str
        Units of u_j (a label: the commands are in the graph's units already).
    name : str
        Label in messages; empty: ``u[index]``.

    Raises
    ------
    ChannelError
        Naming the field (``limits``, ``slew_rate``, ...).
    """

    index: int = 0
    limits: tuple
    slew_rate: float = 0.0
    scale: float = 1.0
    offset: float = 0.0
    units: str = ''
    name: str = ''

    def __post_init__(self) -> None:
        _check(isinstance(self.index, int) and not isinstance(self.index, bool)
               and self.index >= 0, 'index', f'expected an integer >= 0, got {self.index!r}')
        limits = tuple(self.limits) if isinstance(self.limits, (list, tuple)) else ()
        _check(len(limits) == 2 and all(map(_finite, limits)), 'limits',
               f'{self.label}: expected [min, max], two finite numbers, got {self.limits!r}')
        _check(limits[0] < limits[1], 'limits', f'{self.label}: need min < max, got '
               f'[{limits[0]:g}, {limits[1]:g}]')
        object.__setattr__(self, 'limits', (float(limits[0]), float(limits[1])))
        _check(_finite(self.slew_rate) and self.slew_rate >= 0, 'slew_rate',
               f'{self.label}: expected a finite number >= 0, got {self.slew_rate!r}')
        _check(_finite(self.scale) and self.scale != 0, 'scale',
               f'{self.label}: expected a finite nonzero number, got {self.scale!r}')
        _check(_finite(self.offset), 'offset', f'expected a finite number, got {self.offset!r}')
        _check(isinstance(self.units, str), 'units', f'expected a string, got {self.units!r}')
        _check(isinstance(self.name, str), 'name', f'expected a string, got {self.name!r}')

    @property
    def label(self) -> str:
        """The channel in messages: its name or ``u[index]``."""
        return self.name or f'u[{self.index}]'

    def clamp(self, u: float) -> tuple:
        """``(u clamped to the limits, 1 if that changed it else 0)``."""
        lo, hi = self.limits
        clamped = min(max(u, lo), hi)
        return clamped, int(clamped != u)

    def max_step(self, period: float) -> float:
        """Largest change of u_j per command of a bridge sampling at ``period`` (s), in units;
        ``inf`` without a slew rate."""
        return self.slew_rate * period if self.slew_rate > 0 else math.inf

    def to_raw(self, u: float) -> float:
        """The element sent to the controller for u_j = ``u`` (units); ``u`` itself, bit for
        bit, with the default scale 1 and offset 0."""
        raw = self.scale * u
        return raw + self.offset if self.offset else raw


@dataclasses.dataclass(frozen=True, kw_only=True)
class ChannelBridgeConfig:
    """Configuration of a :class:`fda_plant.bridge.ChannelBridge`: its channels and timing.

    Parameters
    ----------
    outputs : sequence of OutputChannel
        The plant outputs y, in order (n_y >= 1), all of one source (see the module).
    inputs : sequence of InputChannel
        The plant commands u, in order (n_u >= 1); their indices are 0 .. n_u - 1 in some
        order: the command array has one element per channel.
    period : float
        Sampling period of the driver (s), > 0.
    stale_periods : int
        Sensor data is stale after this many periods without a valid sample (>= 1).
    safe_command : str
        What goes out while stale, instead of a command with a non-finite or missing element,
        and on a command loss: ``'zero'`` (every u_j = 0 clamped to its limits) or ``'hold'``
        (the last command sent).
    command_timeout_periods : int
        Once commands have come, this many periods without one is a command loss (>= 1).

    Raises
    ------
    ChannelError
        Naming the field: ``outputs[1].source``, ``inputs[0].index``, ``period``, ...
    """

    outputs: tuple
    inputs: tuple
    period: float = 0.01
    stale_periods: int = 5
    safe_command: str = 'zero'
    command_timeout_periods: int = 30   # 0.3 s at 100 Hz: well above a loaded host's pauses

    def __post_init__(self) -> None:
        object.__setattr__(self, 'outputs', tuple(self.outputs))
        object.__setattr__(self, 'inputs', tuple(self.inputs))
        self._check_channels('outputs', OutputChannel)
        self._check_channels('inputs', InputChannel)
        for i, channel in enumerate(self.outputs):
            _check(channel.source == self.source, f'outputs[{i}].source',
                   f'every output reads one source (a sample is one message): outputs[0] '
                   f'reads {self.source!r}, this one {channel.source!r}')
        self._check_indices()
        _check(_finite(self.period) and self.period > 0, 'period',
               f'expected a number > 0 (s), got {self.period!r}')
        for name in ('stale_periods', 'command_timeout_periods'):
            value = getattr(self, name)
            _check(isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                   name, f'expected an integer >= 1, got {value!r}')
        _check(self.safe_command in SAFE_COMMANDS, 'safe_command',
               f'expected one of {", ".join(SAFE_COMMANDS)}, got {self.safe_command!r}')

    def _check_channels(self, name: str, kind: type) -> None:
        channels = getattr(self, name)
        _check(bool(channels), name, f'expected at least one {kind.__name__}')
        for i, channel in enumerate(channels):
            _check(isinstance(channel, kind), f'{name}[{i}]',
                   f'expected an {kind.__name__}, got {type(channel).__name__}')

    def _check_indices(self) -> None:
        seen: dict = {}
        for j, channel in enumerate(self.inputs):
            _check(channel.index < self.n_u, f'inputs[{j}].index',
                   f'the command array has one element per input channel ({self.n_u}), '
                   f'index {channel.index} is past it')
            _check(channel.index not in seen, f'inputs[{j}].index',
                   f'index {channel.index} is inputs[{seen.get(channel.index)}]\'s too')
            seen[channel.index] = j

    @property
    def source(self) -> str:
        """What every output reads: ``'joint'`` (JointState) or ``'array'``."""
        return self.outputs[0].source

    @property
    def n_y(self) -> int:
        """Number of plant outputs."""
        return len(self.outputs)

    @property
    def n_u(self) -> int:
        """Number of plant commands (and elements of the command array)."""
        return len(self.inputs)

    @property
    def max_steps(self) -> tuple:
        """Largest change of each u_j per command (units); ``inf`` without a slew rate."""
        return tuple(channel.max_step(self.period) for channel in self.inputs)

    @property
    def stale_after(self) -> float:
        """Age of the last valid sensor sample that makes the data stale (s)."""
        return self.stale_periods * self.period

    @property
    def command_timeout(self) -> float:
        """Time without a command that is a command loss (s)."""
        return self.command_timeout_periods * self.period


def _defaults(cls: type) -> dict:
    """The init fields of dataclass ``cls`` and their defaults (None: required)."""
    return {f.name: None if f.default is dataclasses.MISSING else f.default
            for f in dataclasses.fields(cls) if f.init}


def _build(cls: type, kwargs: dict, f: Fields, name: str) -> Any:
    try:
        return cls(**kwargs)
    except ChannelError as err:
        raise f.error(f'{name}.{err.field}', err.reason) from err


def _listed(f: Fields, value: Any, name: str, what: str) -> list:
    if value is None:
        raise f.error(name, f'missing: a list of {what}')
    return f.items(value, name, what)


def _output(f: Fields, entry: Any, name: str) -> OutputChannel:
    m = f.mapping(entry, name, _defaults(OutputChannel))
    if m['source'] == 'array' and 'index' not in entry:
        raise f.error(f'{name}.index', 'missing: an array channel names its element')
    scale = None if m['scale'] is None else f.number(m['scale'], f'{name}.scale')
    return _build(OutputChannel, dict(
        source=m['source'], joint=m['joint'], field=m['field'], units=m['units'],
        raw_units=m['raw_units'], name=m['name'], scale=scale,
        index=f.integer(m['index'], f'{name}.index', low=0),
        offset=f.number(m['offset'], f'{name}.offset')), f, name)


def _input(f: Fields, entry: Any, name: str, position: int) -> InputChannel:
    m = f.mapping(entry, name, {**_defaults(InputChannel), 'index': position})
    if m['limits'] is None:
        raise f.error(f'{name}.limits', 'missing: [min, max] of the command')
    return _build(InputChannel, dict(
        index=f.integer(m['index'], f'{name}.index', low=0),
        limits=tuple(f.numbers(m['limits'], f'{name}.limits', length=2)),
        slew_rate=f.number(m['slew_rate'], f'{name}.slew_rate'),
        scale=f.number(m['scale'], f'{name}.scale'),
        offset=f.number(m['offset'], f'{name}.offset'),
        units=m['units'], name=m['name']), f, name)


def load_bridge_config(params: Mapping, *, path: str, block: str = '') -> ChannelBridgeConfig:
    """The bridge configuration of the params mapping ``params``, read from file ``path``.

    The mapping holds ``outputs`` (a list of mappings with the fields of
    :class:`OutputChannel`; ``index`` required for an array channel), ``inputs`` (the fields of
    :class:`InputChannel`; ``limits`` required, ``index`` by default the channel's position)
    and the timing of :class:`ChannelBridgeConfig`. Example (a torque-driven pendulum)::

        outputs:
          - {joint: pendulum_joint, field: position, units: deg}
          - {joint: pendulum_joint, field: velocity, units: deg_s}
        inputs:
          - {limits: [-2.0, 2.0], slew_rate: 100.0, units: N*m}
        period: 0.01

    Parameters
    ----------
    params : mapping
        The bridge block of the params file.
    path : str
        The file, for the messages.
    block : str
        Dotted name of ``params`` in the file (``'bridge'``), before every field named; empty:
        the fields are top-level.

    Raises
    ------
    ScenarioError
        Naming ``path`` and the field (``bridge.outputs[1].units``): an unknown key, a missing
        joint, index or limits, a unit the bridge cannot convert, limits the wrong way round,
        a wrong type or value.
    """
    f = Fields(str(path))
    prefix = f'{block}.' if block else ''
    m = f.mapping(params, block, _defaults(ChannelBridgeConfig))
    outputs = [_output(f, entry, f'{prefix}outputs[{i}]') for i, entry in
               enumerate(_listed(f, m['outputs'], f'{prefix}outputs', 'output channels'))]
    inputs = [_input(f, entry, f'{prefix}inputs[{j}]', j) for j, entry in
              enumerate(_listed(f, m['inputs'], f'{prefix}inputs', 'input channels'))]
    try:
        return ChannelBridgeConfig(
            outputs=outputs, inputs=inputs, safe_command=m['safe_command'],
            period=f.number(m['period'], f'{prefix}period', positive=True),
            stale_periods=f.integer(m['stale_periods'], f'{prefix}stale_periods', low=1),
            command_timeout_periods=f.integer(m['command_timeout_periods'],
                                              f'{prefix}command_timeout_periods', low=1))
    except ChannelError as err:
        raise f.error(prefix + err.field, err.reason) from err


@dataclasses.dataclass(frozen=True, kw_only=True)
class BridgeFile:
    """A bridge params file, read: its configuration and the topics it names.

    Parameters
    ----------
    path : str
        The file.
    config : ChannelBridgeConfig
        Its ``bridge`` block's channels and timing.
    state_topic : str
        ``bridge.state_topic``: the driver's topic the outputs read (``sensor_msgs/JointState``
        for joint channels, ``std_msgs/Float64MultiArray`` for array channels); empty: not
        given (the node's parameter then names it).
    command_topic : str
        ``bridge.command_topic``: the forward command controller's topic
        (``std_msgs/Float64MultiArray``); empty: not given.
    """

    path: str
    config: ChannelBridgeConfig
    state_topic: str = ''
    command_topic: str = ''


def _topic(f: Fields, value: Any, name: str) -> str:
    ok = isinstance(value, str) and bool(value) and not any(c.isspace() for c in value)
    return f.expect(value, name, ok, 'a topic name (relative, such as joint_states)')


def read_bridge_file(path: str) -> BridgeFile:
    """The bridge params file ``path``: a YAML mapping whose ``bridge`` block holds the fields
    of :func:`load_bridge_config` and, optionally, the topics (``state_topic``,
    ``command_topic``). Example: ``config/bridges/pendulum.yaml``.

    Parameters
    ----------
    path : str
        The file.

    Returns
    -------
    BridgeFile
        The configuration and the topics the file names.

    Raises
    ------
    FdaError
        One line naming the file and the field (a :class:`fda_core.errors.ScenarioError` but
        for an empty file): unreadable, not YAML, a block other than :data:`FILE_BLOCKS`, no
        ``bridge`` block, a bad topic, or any error of :func:`load_bridge_config`.
    """
    path = str(path)
    f = Fields(path)
    content = load_params_yaml(path, if_empty='empty bridge params file (expected a bridge '
                                              'block: outputs, inputs, period, ...)')
    blocks = f.mapping(content, '', dict.fromkeys(FILE_BLOCKS))
    block = blocks['bridge']
    if block is None:
        raise f.error('bridge', 'missing: the bridge block (outputs, inputs, period, ...)')
    topics = {}
    if isinstance(block, dict):
        block = dict(block)
        topics = {name: _topic(f, block.pop(name), f'bridge.{name}')
                  for name in TOPIC_FIELDS if name in block}
    config = load_bridge_config(block, path=path, block='bridge')
    return BridgeFile(path=path, config=config, **topics)
