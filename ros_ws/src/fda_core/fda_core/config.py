"""The one reader of the project's YAML files (scenarios, banks, params files, training and
claims specs) and typed access to their fields, with errors that name the file and the dotted
field; and the run fields every node reads (name, steps, seed, mode, period).

YAML is read with a safe loader that refuses duplicate keys and reads 1e-5 as a number; a file
never executes code (expressions are compiled by :mod:`fda_core.expr`).
"""
from __future__ import annotations

import copy
import dataclasses
import math
import pathlib
import re
from dataclasses import dataclass
from typing import Any, Mapping

import yaml

from .errors import ExpressionError, FdaError, ScenarioError
from .expr import Expression, compile_expression


class StrictLoader(yaml.SafeLoader):
    """The safe loader, refusing duplicate keys, and reading 1e-5 as a number (YAML 1.1 reads
    exponents without a dot, such as 1e-5, as strings)."""


def _no_duplicates(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f'duplicate key {key!r}', key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _no_duplicates)
StrictLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
    list('-+0123456789'))


def read_text(path: pathlib.Path, what: str = '') -> str:
    """The UTF-8 text of file ``path`` (``what``: ' the bank file', for the message); errors
    name the file."""
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ScenarioError(f'cannot read{what}: {err.strerror}', path=str(path)) from err
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as err:
        reason = 'not a UTF-8 text file'
        raise ScenarioError(f'cannot read{what}: {reason} (byte {err.start})' if what
                            else reason, path=str(path)) from err


def parse_yaml(text: str, path: str):
    """YAML ``text`` by :class:`StrictLoader`: a non-empty document, or a ScenarioError."""
    try:
        raw = yaml.load(text, Loader=StrictLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark else ''
        problem = ' '.join(str(getattr(err, 'problem', None) or err).split())
        raise ScenarioError(f'not valid YAML{where}: {problem}', path=path) from err
    except (ValueError, RecursionError) as err:  # e.g. an integer of 5,000 digits
        raise ScenarioError(f'not a usable YAML file: {err}', path=path) from err
    if raw is None:
        raise ScenarioError('empty file', path=path)
    return raw


def load_yaml(path: str | pathlib.Path, *, what: str = ''):
    """The YAML document of file ``path`` (see :func:`read_text`, :func:`parse_yaml`)."""
    path = pathlib.Path(path)
    return parse_yaml(read_text(path, what), str(path))


def load_params_yaml(path: str | pathlib.Path, *, if_empty: str):
    """The YAML document of params file ``path``; an empty file is one FdaError,
    ``<path>: <if_empty>`` (what such a file should hold), not a ScenarioError."""
    try:
        return load_yaml(path, what=' the params file')
    except ScenarioError as err:
        if err.reason == 'empty file':
            raise FdaError(f'{path}: {if_empty}') from err
        raise


class Fields:
    """Typed access to a mapping that reports the file and the dotted field name on error."""

    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, field_name: str, message: str) -> ScenarioError:
        return ScenarioError(message, path=self.path, field=field_name)

    def mapping(self, value: Any, name: str, allowed: Mapping[str, Any]) -> dict:
        """``value`` (None: empty) merged over a copy of ``allowed``, its defaults; a key not
        in ``allowed`` is an error."""
        if value is None:
            value = {}
        if not isinstance(value, dict):
            raise self.error(name, f'expected a mapping, got {type(value).__name__}')
        unknown = sorted(set(map(str, value)) - set(allowed))
        if unknown:
            raise self.error(f'{name}.{unknown[0]}' if name else unknown[0],
                             f'unknown key; allowed: {", ".join(sorted(allowed))}')
        merged = copy.deepcopy(dict(allowed))
        merged.update(value)
        return merged

    def part(self, value: Any, name: str) -> dict:
        """The block ``value`` (None: empty) of which a caller reads only some keys; the block's
        owner checks the rest."""
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise self.error(name, f'expected a mapping, got {type(value).__name__}')
        return value

    def items(self, value: Any, name: str, what: str) -> list:
        """``value`` as a list (``what`` describes its items, for the message)."""
        if not isinstance(value, list):
            raise self.error(name, f'expected a list of {what}')
        return value

    def integer(self, value: Any, name: str, *, low: int | None = None,
                high: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f'expected an integer, got {value!r}')
        if low is not None and value < low:
            raise self.error(name, f'must be >= {low}, got {value}')
        if high is not None and value > high:
            raise self.error(name, f'must be <= {high}, got {value}')
        return value

    def number(self, value: Any, name: str, *, positive: bool = False,
               nonnegative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f'expected a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f'must be finite, got {value}')
        if positive and value <= 0:
            raise self.error(name, f'must be > 0, got {value}')
        if nonnegative and value < 0:
            raise self.error(name, f'must be >= 0, got {value}')
        return value

    def expect(self, value: Any, name: str, ok: bool, expected: str) -> Any:
        """``value`` if ``ok``, else the error ``expected <expected>, got <value>``."""
        if not ok:
            raise self.error(name, f'expected {expected}, got {value!r}')
        return value

    def boolean(self, value: Any, name: str) -> bool:
        return self.expect(value, name, isinstance(value, bool), 'true or false')

    def choice(self, value: Any, name: str, choices: tuple) -> str:
        return self.expect(value, name, value in choices, f'one of {", ".join(choices)}')

    def string(self, value: Any, name: str) -> str:
        return self.expect(value, name, isinstance(value, str), 'a string')

    def numbers(self, value: Any, name: str, *, length: int | None = None) -> list:
        if not isinstance(value, list):
            raise self.error(name, f'expected a list of numbers, got {value!r}')
        if length is not None and len(value) != length:
            raise self.error(name, f'expected {length} numbers, got {len(value)}')
        return [self.number(v, f'{name}[{i}]') for i, v in enumerate(value)]

    def expression(self, value: Any, name: str, *, allow_signals: bool = True) -> Expression:
        try:
            return compile_expression(value, allow_signals=allow_signals)
        except ExpressionError as err:
            raise self.error(name, str(err)) from err

    def channels(self, expression: Expression, name: str, *, n_outputs: int,
                 n_inputs: int, what: str = '') -> None:
        """Refuse ``expression`` when it uses an output or input the plant lacks (``what``:
        ' outputs'/' inputs' after the width in the message, or nothing)."""
        for kind, width in (('y', n_outputs), ('u', n_inputs)):
            if expression.channels[kind] >= width:
                noun = (' outputs' if kind == 'y' else ' inputs') if what else ''
                raise self.error(name, f'uses {kind}{expression.channels[kind] + 1} but the '
                                 f'plant has {width}{noun}')


MODES = ('lockstep', 'realtime')
MAX_STEPS = 10_000_000
NAME_PATTERN = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$')
RUN_DEFAULTS: dict[str, Any] = {'name': None, 'section': '', 'description': '', 'steps': 2000,
                                'seed': 0, 'mode': 'lockstep', 'period': None}


@dataclass(frozen=True)
class RunSpec:
    """The top-level fields of a scenario: what every node of the run reads."""

    name: str              # names the run folder
    path: str              # the scenario file
    steps: int             # N: samples 0 .. N
    seed: int
    mode: str              # 'lockstep' or 'realtime'
    period: float | None   # real-time sampling period (s); None: the plant's dt

    @classmethod
    def from_mapping(cls, raw: dict, f: Fields) -> 'RunSpec':
        """The run fields of the scenario mapping ``raw`` (its other keys are left alone);
        resolves the name into ``raw``. See :meth:`with_dt` for the period."""
        for key, default in RUN_DEFAULTS.items():
            raw.setdefault(key, default)
        if raw['name'] is None:  # from the file name, made safe for a folder name
            name = re.sub(r'[^A-Za-z0-9_.-]', '_', pathlib.Path(f.path).stem).strip('._')
            name = name or 'run'
        else:
            name = raw['name']
        f.string(name, 'name')
        if not NAME_PATTERN.match(name):
            # The name becomes a folder name under runs/: no separators, no '..'.
            raise f.error('name', f'use letters, digits, _ . - only (it names the run '
                          f'folder), got {name!r}')
        f.string(raw['section'], 'section')
        f.string(raw['description'], 'description')
        raw['name'] = name
        return cls(name=name, path=f.path,
                   steps=f.integer(raw['steps'], 'steps', low=1, high=MAX_STEPS),
                   seed=f.integer(raw['seed'], 'seed', low=0, high=2 ** 32 - 1),
                   mode=f.choice(raw['mode'], 'mode', MODES),
                   period=None if raw['period'] is None else raw['period'])

    def with_dt(self, dt: float, raw: dict, f: Fields) -> 'RunSpec':
        """This run with its period resolved: the plant's sampling period ``dt`` (s) unless the
        file gives one; written back into ``raw``."""
        period = dt if self.period is None else f.number(self.period, 'period', positive=True)
        raw['period'] = period
        return dataclasses.replace(self, period=period)


def scenario_mapping(path: str | pathlib.Path) -> tuple[dict, Fields]:
    """The top-level mapping of scenario file ``path`` and its field reader."""
    path = pathlib.Path(path)
    raw = load_yaml(path)
    f = Fields(str(path))
    if not isinstance(raw, dict):
        raise f.error('', f'expected a mapping, got {type(raw).__name__}')
    return raw, f
