"""Node parameters: one declared block with descriptors, read-only scenario fields, and the
checks of ROS params files (one error naming the file and the field)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import yaml

from fda_core.config import load_params_yaml
from fda_core.errors import FdaError, ParameterError
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import ParameterException
from rclpy.node import Node


@dataclass(frozen=True)
class Param:
    """One declared parameter: name, default, description, optional numeric range/choices."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: Sequence[str] = ()
    read_only: bool = True


def declare(node: Node, params: Sequence[Param]) -> dict:
    """Declare every parameter in one block with a descriptor; return their values.

    Updates after start-up are rejected with a reason when read-only (the core was built from
    them), out of range, or not one of the choices.
    """
    by_name = {p.name: p for p in params}
    for p in params:
        descriptor = ParameterDescriptor(description=p.description, read_only=False)
        if p.choices:
            descriptor.additional_constraints = 'one of: ' + ', '.join(p.choices)
        if p.low is not None and isinstance(p.default, float):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(p.low), to_value=float(p.high), step=0.0)]
        elif p.low is not None and isinstance(p.default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(p.low),
                                                     to_value=int(p.high), step=0)]
        try:
            node.declare_parameter(p.name, p.default, descriptor)
        except ParameterException as err:  # wrong type, out of range: one line, exit code 2
            raise ParameterError(' '.join(str(err).split()), name=p.name) from err
    values = {p.name: node.get_parameter(p.name).value for p in params}
    for name, value in values.items():
        reason = _check(by_name[name], value)
        if reason:
            raise ParameterError(reason, name=name)
    node.fda_parameters = tuple(by_name)  # what the node takes (run_node checks the files)

    def on_set(updates) -> SetParametersResult:
        for update in updates:
            p = by_name.get(update.name)
            if p is None:
                continue
            if p.read_only:
                return SetParametersResult(successful=False,
                                           reason=f'{p.name} is fixed once the node has started')
            reason = _check(p, update.value)
            if reason:
                return SetParametersResult(successful=False, reason=f'{p.name}: {reason}')
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return values


SCENARIO = Param('scenario', '', 'path of the scenario YAML file of the run')


def scenario_path(values: dict) -> str:
    """The scenario file named by a node's ``scenario`` parameter (see :data:`SCENARIO`)."""
    if not values['scenario']:
        raise ParameterError('required (path of a scenario file)', name='scenario')
    return values['scenario']


def scenario_fields(blocks: Mapping[str, Any], *, prefix: str = '') -> dict[str, tuple]:
    """Parameter name -> (dotted scenario field, ROS value) of the resolved scenario blocks
    ``blocks`` (field name -> value, as in the resolved scenario.yaml).

    Mappings nest with dots (``estimator.layers``); a list of mappings counts its items
    (``failures.0.T``). ROS parameters hold no null, no empty and no mixed list: a null is
    the empty string, and such a list its YAML text (``[]``, ``[[0.0, 0.1], [0.0]]``)."""
    out: dict[str, tuple] = {}
    for key, value in blocks.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(scenario_fields(value, prefix=name + '.'))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for i, item in enumerate(value):
                out.update(scenario_fields(item, prefix=f'{name}.{i}.'))
        else:
            out[name] = (name, _ros_value(value))
    return out


def _ros_value(value: Any) -> Any:
    """``value`` as a ROS parameter value (see :func:`scenario_fields`)."""
    if value is None:
        return ''
    if not isinstance(value, list):
        return value
    for kind in (bool, str):
        if value and all(isinstance(v, kind) for v in value):
            return list(value)
    if value and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return ([int(v) for v in value] if all(isinstance(v, int) for v in value)
                else [float(v) for v in value])
    return yaml.safe_dump(value, default_flow_style=True, width=1 << 30).strip()


def declare_scenario_fields(node: Node, blocks: Mapping[str, Any], *, scenario: str,
                            block: str = '') -> dict:
    """Declare the scenario fields a node runs on as read-only parameters, so that
    ``ros2 param list/get`` and /parameter_events show what is in force; the scenario file
    stays their single source: a params file that gives one another value is refused.

    ``blocks``: the resolved fields (see :func:`scenario_fields`); ``block``: their dotted
    place in the scenario (e.g. ``detector``), named in the descriptions and errors.
    Returns parameter name -> value."""
    taken = tuple(getattr(node, 'fda_parameters', ()))
    fields = scenario_fields(blocks)
    place = f'{block}.' if block else ''
    for name, (dotted, value) in fields.items():
        if name in taken:
            raise ParameterError(f'a node parameter of that name exists; the scenario field '
                                 f'{place}{dotted} cannot be declared', name=name)
        descriptor = ParameterDescriptor(
            description=f'scenario field {place}{dotted} of {scenario} (read-only: set it in '
                        'the scenario file)', read_only=True)
        try:
            node.declare_parameter(name, value, descriptor)
        except ParameterException as err:
            raise ParameterError(' '.join(str(err).split()), name=name) from err
        given = node.get_parameter(name).value
        if _differs(given, value):
            raise ParameterError(f'is the scenario field {place}{dotted} ({value!r} in '
                                 f'{scenario}); set it there, not in a params file',
                                 name=name)
    node.fda_parameters = taken + tuple(fields)
    return {name: value for name, (_, value) in fields.items()}


def declare_node_setup(node: Node, params: Sequence[Param], load: Callable[[str], Any], *,
                       block: str, also: Sequence[str] = ()) -> tuple[dict, Any]:
    """A scenario node's start: declare ``params`` (one of them :data:`SCENARIO`), load its
    package's setup with ``load(path)`` and declare the scenario fields it runs on read-only:
    those of ``block`` (named ``<field>``) and of the blocks ``also`` (named
    ``<block>.<field>``).

    Returns (parameter values, setup)."""
    values = declare(node, params)
    setup = load(scenario_path(values))
    raw, path = setup.raw, setup.run.path
    declare_scenario_fields(node, raw[block], scenario=path, block=block)
    if also:
        declare_scenario_fields(node, {key: raw[key] for key in also}, scenario=path)
    return values, setup


def _differs(given: Any, value: Any) -> bool:
    if isinstance(value, list):
        return list(given) != value
    return given != value


def _check(p: Param, value: Any) -> str:
    if p.choices and value not in p.choices:
        return f'{value!r} is not one of {", ".join(p.choices)}'
    if p.low is not None and not (p.low <= value <= p.high):
        return f'{value!r} is outside [{p.low}, {p.high}]'
    return ''


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths of a node's command line (those after ``--ros-args``)."""
    argv = list(argv)
    return [argv[i + 1] for i, a in enumerate(argv[:-1])
            if a == '--params-file' and '--ros-args' in argv[:i]]


def read_params_file(path: str) -> dict:
    """The content of ROS params file ``path``, checked the way rcl reads it (node names
    mapping to ``ros__parameters`` mappings, possibly under namespaces), so that a broken file
    is one error naming the file and the field before rcl is started.

    Raises
    ------
    FdaError
        Unreadable, not UTF-8, not YAML, or not such a mapping.
    """
    content = load_params_yaml(path, if_empty='empty params file')

    def walk(node, where: str) -> None:
        if not isinstance(node, dict) or not node:
            raise FdaError(f'{path}: {where or "(top level)"}: expected a mapping of node names '
                           'to {ros__parameters: {...}}')
        for key, value in node.items():
            field_name = f'{where}.{key}' if where else str(key)
            if key == 'ros__parameters':
                if not isinstance(value, dict):
                    raise FdaError(f'{path}: {field_name}: expected a mapping of parameter '
                                   f'names to values, got {type(value).__name__}')
            else:
                walk(value, field_name)
    walk(content, '')
    return content


def _sections(path: str) -> dict:
    """Node name -> ``ros__parameters`` of params file ``path``; empty if unreadable (rcl has
    read the file already and said so)."""
    try:
        data = read_params_file(path)
    except FdaError:
        return {}
    return {str(name): section['ros__parameters'] for name, section in data.items()
            if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict)}


def check_params_files(argv: Sequence[str], node: Node) -> None:
    """Refuse a parameter that a params file gives this node by name (``plant:`` or
    ``/plant:``; wildcard sections are shared by every node) and the node does not take: a
    misspelled parameter would otherwise be silently ignored."""
    name = node.get_name()
    known = set(getattr(node, 'fda_parameters', ())) | {'use_sim_time'}
    for path in params_files(argv):
        for section, values in _sections(path).items():
            if section.lstrip('/') != name:
                continue
            for key in values:
                if str(key) not in known and not str(key).startswith('qos_overrides'):
                    raise FdaError(f'{path}: {section}.ros__parameters.{key}: unknown '
                                   f'parameter; {name} takes: {", ".join(sorted(known))}')


def params_file_of(argv: Sequence[str], err: FdaError) -> str:
    """'FILE: ' of the params file that sets the parameter ``err`` is about, else ''."""
    if not isinstance(err, ParameterError):
        return ''
    for path in reversed(params_files(argv)):  # the last file given wins in rcl
        if any(err.name in values for values in _sections(path).values()):
            return f'{path}: '
    return ''
