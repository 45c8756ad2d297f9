"""The reproduction report's claims as data: what the text says, and the criterion each row of
the report is judged by.

``claims/chapter4.yaml``, ``chapter5.yaml`` and ``chapter6.yaml`` (installed with the package)
hold one row per check of ``scripts/reproduce.sh``, in the report's order; each file's header
comment lists a row's fields. A row's ``criterion`` is ``{check: {parameters}}``: the name of a
check in the registry the caller passes (``fda_experiments.reproduce.CHECKS``, name -> function
``check(ctx, experiment, **parameters) -> Verdict``) and its keyword parameters. The loader
binds the parameters to the check's signature and annotated types, so a bad file fails when it
is read, with one :class:`ClaimsError` naming the file and the dotted field, never halfway
through a run.
"""
from __future__ import annotations

import dataclasses
import inspect
import pathlib
import types
import typing
from typing import Any, Callable, Mapping, Sequence

from fda_core.config import Fields, load_yaml
from fda_core.errors import ScenarioError

CLAIMS_DIR = pathlib.Path(__file__).resolve().parent / 'claims'
CHAPTERS = ('chapter4.yaml', 'chapter5.yaml', 'chapter6.yaml')   # the report's order
FORMAT, VERSION = 'fda-reproduction-claims', 1
FILE_KEYS = ('format', 'version', 'notes', 'rows')
TEXT_FIELDS = ('id', 'title', 'section', 'figures', 'scenario', 'claim')   # required strings
ROW_KEYS = TEXT_FIELDS + ('law', 'criterion', 'quick', 'quick_steps', 'plot_from', 'show',
                          'note_from', 'note')


class ClaimsError(ScenarioError):
    """A claims file is malformed; names the file and the dotted field."""


@dataclasses.dataclass(frozen=True)
class Criterion:
    """What a row is judged by: a registered check and its keyword parameters.

    Attributes
    ----------
    name : str
        The check's name in the registry.
    params : dict
        Its keyword parameters, typed as its signature annotates them (YAML lists as tuples).
    """

    name: str
    params: dict


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One row of the report: a scenario under a law, the text's claim and its criterion.

    Attributes
    ----------
    id : str
        Unique name; the row's figures go to ``<out>/<id>/``.
    title : str
        What is checked, in a few words.
    section : str
        Section of the text.
    figures : str
        The text's figures of the experiment.
    scenario : str
        Scenario name (``scenarios/<name>.yaml``).
    law : str or None
        ``regulator.law`` override; None keeps the scenario's.
    claim : str
        The text's claim: its words in curly quotes, our reading outside them.
    criterion : Criterion
        The check that measures the runs and judges them, with its parameters.
    quick : bool
        Part of the ``--quick`` subset.
    quick_steps : int or None
        Run length under ``--quick`` (shorter where the claim allows).
    plot_from : str or None
        Id of the row whose figures show this row's run (the same run): no figures of its own.
    show : tuple of str
        With ``plot_from``: the figures (file stems) to link; empty links them all.
    note : str
        Why a known deviation is one, or what a failure means; printed under the table when
        the row does not pass.
    """

    id: str
    title: str
    section: str
    figures: str
    scenario: str
    law: str | None
    claim: str
    criterion: Criterion
    quick: bool = False
    quick_steps: int | None = None
    plot_from: str | None = None
    show: tuple = ()
    note: str = ''


def claims_files() -> list[pathlib.Path]:
    """The claims files of the report, in its order."""
    return [CLAIMS_DIR / name for name in CHAPTERS]


def load_claims(checks: Mapping[str, Callable], paths: Sequence[pathlib.Path] | None = None
                ) -> tuple[Experiment, ...]:
    """Read the claims files into the report's rows.

    Parameters
    ----------
    checks : mapping
        The registry: check name -> ``check(ctx, experiment, **parameters)``.
    paths : sequence of pathlib.Path, optional
        The files, in report order (default: :func:`claims_files`).

    Returns
    -------
    tuple of Experiment
        Every row of every file, ids unique over all of them.

    Raises
    ------
    ClaimsError
        On the first malformed entry, naming its file and dotted field.
    """
    rows, where = [], {}
    for path in claims_files() if paths is None else paths:
        fields = _Fields(path)
        for i, row in enumerate(_read_file(fields, checks)):
            if row.id in where:
                raise fields.error(f'rows[{i}].id', f'duplicate id {row.id!r} (also in '
                                   f'{where[row.id]})')
            where[row.id] = f'{pathlib.Path(path).name} rows[{i}]'
            rows.append((fields, i, row))
    for fields, i, row in rows:
        if row.plot_from is not None and row.plot_from not in where:
            raise fields.error(f'rows[{i}].plot_from', f'no row has id {row.plot_from!r}')
    return tuple(row for _, _, row in rows)


class _Fields(Fields):
    """Typed reads of one claims file; every error names the file and the dotted field."""

    def __init__(self, path: pathlib.Path) -> None:
        super().__init__(str(path))

    def error(self, field: str, message: str) -> ClaimsError:
        return ClaimsError(message, path=self.path, field=field)

    def mapping(self, value: Any, field: str, allowed: Sequence[str]) -> dict:
        if not isinstance(value, dict):
            raise self.error(field, f'expected a mapping, got {_shown(value)}')
        unknown = [key for key in value if key not in allowed]
        if unknown:
            raise self.error(f'{field}.{unknown[0]}' if field else str(unknown[0]),
                             f'unknown key (expected one of {", ".join(allowed)})')
        return value

    def text(self, value: Any, field: str) -> str:
        if not isinstance(value, str) or not value.strip():
            hint = ' (quote it)' if type(value) in (int, float) else ''
            raise self.error(field, f'expected a non-empty string, got {_shown(value)}{hint}')
        return value


def _shown(value: Any) -> str:
    """A value as an error message names it (YAML's spelling of null and the booleans)."""
    if value is None or isinstance(value, bool):
        return {None: 'null', True: 'true', False: 'false'}[value]
    return f'{type(value).__name__} {value!r}' if isinstance(value, (list, dict)) else repr(value)


def _read_file(fields: _Fields, checks: Mapping[str, Callable]) -> list[Experiment]:
    """The rows of one claims file."""
    try:
        raw = load_yaml(fields.path)
    except ScenarioError as err:   # unreadable, not UTF-8, not YAML, empty
        raise fields.error('', err.reason) from err
    raw = fields.mapping(raw, '', FILE_KEYS)
    if raw.get('format') != FORMAT:
        raise fields.error('format', f'expected {FORMAT}, got {_shown(raw.get("format"))}')
    if raw.get('version') != VERSION:
        raise fields.error('version', f'expected {VERSION}, got {_shown(raw.get("version"))}')
    notes = raw.get('notes', {})
    if not isinstance(notes, dict):
        raise fields.error('notes', f'expected a mapping of shared notes, got {_shown(notes)}')
    for name, note in notes.items():
        fields.text(note, f'notes.{name}')
    rows = raw.get('rows')
    if not isinstance(rows, list) or not rows:
        raise fields.error('rows', f'expected a non-empty list, got {_shown(rows)}')
    return [_row(fields, f'rows[{i}]', row, notes, checks) for i, row in enumerate(rows)]


def _row(fields: _Fields, where: str, row: Any, notes: Mapping[str, str],
         checks: Mapping[str, Callable]) -> Experiment:
    """One row: its texts, its criterion, and the options of --quick, figures and notes."""
    row = fields.mapping(row, where, ROW_KEYS)
    for key in TEXT_FIELDS:
        if key not in row:
            raise fields.error(f'{where}.{key}', 'missing')
        fields.text(row[key], f'{where}.{key}')
    if 'criterion' not in row:
        raise fields.error(f'{where}.criterion', 'missing')
    law = row.get('law')
    if law is not None:
        fields.text(law, f'{where}.law')
    return Experiment(
        id=row['id'], title=row['title'], section=row['section'], figures=row['figures'],
        scenario=row['scenario'], law=law, claim=row['claim'],
        criterion=_criterion(fields, f'{where}.criterion', row['criterion'], checks),
        **_quick(fields, where, row), **_figures(fields, where, row),
        note=_note(fields, where, row, notes))


def _quick(fields: _Fields, where: str, row: dict) -> dict:
    """``quick`` (a boolean) and ``quick_steps`` (a run length, only with ``quick: true``)."""
    quick = row.get('quick', False)
    if not isinstance(quick, bool):
        raise fields.error(f'{where}.quick', f'expected true or false, got {_shown(quick)}')
    steps = row.get('quick_steps')
    if steps is not None:
        if not quick:
            raise fields.error(f'{where}.quick_steps', 'given without quick: true')
        if type(steps) is not int or steps < 1:
            raise fields.error(f'{where}.quick_steps',
                               f'expected a positive integer, got {_shown(steps)}')
    return {'quick': quick, 'quick_steps': steps}


def _figures(fields: _Fields, where: str, row: dict) -> dict:
    """``plot_from`` (another row's id) and ``show`` (figure stems, only with ``plot_from``)."""
    plot_from = row.get('plot_from')
    if plot_from is not None:
        fields.text(plot_from, f'{where}.plot_from')
    show = row.get('show', [])
    if show and plot_from is None:
        raise fields.error(f'{where}.show', 'given without plot_from')
    if not isinstance(show, list):
        raise fields.error(f'{where}.show', f'expected a list of figure names, got '
                           f'{_shown(show)}')
    for i, stem in enumerate(show):
        fields.text(stem, f'{where}.show[{i}]')
    return {'plot_from': plot_from, 'show': tuple(show)}


def _note(fields: _Fields, where: str, row: dict, notes: Mapping[str, str]) -> str:
    """The row's note: the shared note ``note_from`` names, then its own ``note``."""
    shared = row.get('note_from')
    if shared is not None and shared not in notes:
        raise fields.error(f'{where}.note_from', f'no shared note {shared!r} under notes '
                           f'(has: {", ".join(notes) or "none"})')
    own = row.get('note', '')
    if own:
        fields.text(own, f'{where}.note')
    return ' '.join(part for part in (notes.get(shared, ''), own) if part)


def _criterion(fields: _Fields, where: str, value: Any,
               checks: Mapping[str, Callable]) -> Criterion:
    """``{check: {parameters}}``: a registered check, its parameters bound to its signature."""
    if not isinstance(value, dict) or len(value) != 1:
        raise fields.error(where, f'expected {{check: {{parameters}}}} with one check, got '
                           f'{_shown(value)}')
    (name, params), = value.items()
    if name not in checks:
        raise fields.error(where, f'unknown check {name!r} (known: {", ".join(sorted(checks))})')
    where = f'{where}.{name}'
    params = {} if params is None else params
    if not isinstance(params, dict):
        raise fields.error(where, f'expected a mapping of parameters, got {_shown(params)}')
    accepted = {p.name: p for p in inspect.signature(checks[name]).parameters.values()
                if p.kind is inspect.Parameter.KEYWORD_ONLY}
    hints = typing.get_type_hints(checks[name])
    unknown = [key for key in params if key not in accepted]
    if unknown:
        raise fields.error(f'{where}.{unknown[0]}', f'unknown parameter of {name} (takes: '
                           f'{", ".join(accepted) or "none"})')
    missing = [key for key, p in accepted.items()
               if p.default is inspect.Parameter.empty and key not in params]
    if missing:
        raise fields.error(where, f'missing parameter {", ".join(missing)}')
    return Criterion(name, {key: _typed(fields, f'{where}.{key}', v, hints.get(key))
                            for key, v in params.items()})


def _typed(fields: _Fields, where: str, value: Any, hint: Any) -> Any:
    """``value`` checked against the annotation ``hint`` (bool, int, float, str, ``X | None``
    and tuples of them); ints stand for floats, lists for tuples."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (hint,) = [a for a in args if a is not type(None)]
        return _typed(fields, where, value, hint)
    if origin is tuple:
        if not isinstance(value, list):
            raise fields.error(where, f'expected a list, got {_shown(value)}')
        items = [args[0]] * len(value) if args[1:] == (Ellipsis,) else list(args)
        if len(items) != len(value):
            raise fields.error(where, f'expected {len(items)} items, got {len(value)}')
        return tuple(_typed(fields, f'{where}[{i}]', v, h)
                     for i, (v, h) in enumerate(zip(value, items)))
    expected = {bool: 'true or false', int: 'an integer', float: 'a number', str: 'a string'}
    ok = {bool: lambda v: isinstance(v, bool),
          int: lambda v: type(v) is int,
          float: lambda v: type(v) in (int, float),
          str: lambda v: isinstance(v, str)}
    if hint not in ok:
        raise TypeError(f'{where}: a check parameter annotated {hint!r}: the claims loader '
                        'reads bool, int, float, str, X | None and tuples of them')
    if not ok[hint](value):
        raise fields.error(where, f'expected {expected[hint]}, got {_shown(value)}')
    return float(value) if hint is float else value
