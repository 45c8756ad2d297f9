"""The reproduction report's claims files: they load, name registered checks, and a bad one
fails with one error naming the file and the field; the checks fail where they should (runs
made by hand, expected values by hand calculation)."""
import dataclasses
import math
import pathlib
import types

import numpy as np
import pytest
from fda_experiments.reproduce import CHECKS, EXPERIMENTS, FAIL, PASS, judge
from fda_experiments.reproduction_claims import (ClaimsError, Criterion, claims_files,
                                                 load_claims)

GOOD_ROW = """\
format: fda-reproduction-claims
version: 1
notes:
  shared: A shared note.
rows:
  - id: 'x-1'
    title: a row
    section: '4.1.1.1'
    figures: Fig. 4.1
    scenario: s4_1_1_1_abrupt
    law: corrective
    claim: “the text's words”
    criterion: {beats_nominal: {factor: 0.25, better_than: first}}
    quick: true
    quick_steps: 800
  - id: 'x-2'
    title: another row
    section: '5.3'
    figures: none
    scenario: s5_3_constant_500rpm
    claim: our reading
    criterion: {motor_nominal: {stops: true, periods: [[2500, 3850]]}}
    plot_from: 'x-1'
    show: [response]
    note_from: shared
    note: Its own words.
"""


def write(tmp_path: pathlib.Path, text: str) -> pathlib.Path:
    path = tmp_path / 'claims.yaml'
    path.write_text(text, encoding='utf-8')
    return path


def test_every_claims_file_loads_into_the_report_rows():
    files = claims_files()
    assert [p.name for p in files] == ['chapter4.yaml', 'chapter5.yaml', 'chapter6.yaml']
    rows = load_claims(CHECKS)
    assert rows == EXPERIMENTS
    assert len({row.id for row in rows}) == len(rows) == 77
    for path in files:
        chapter = path.stem.removeprefix('chapter')
        for row in load_claims(CHECKS, [path]):
            assert row.section.startswith(f'{chapter}.'), (path.name, row.id)


def test_every_criterion_names_a_registered_check_and_every_check_is_used():
    used = {row.criterion.name for row in EXPERIMENTS}
    assert used <= set(CHECKS)
    assert set(CHECKS) - used == set(), 'a registered check no row uses'


def test_a_good_file_is_read_with_its_types(tmp_path):
    first, second = load_claims(CHECKS, [write(tmp_path, GOOD_ROW)])
    assert first.criterion == Criterion('beats_nominal', {'factor': 0.25,
                                                          'better_than': 'first'})
    assert (first.quick, first.quick_steps, first.law) == (True, 800, 'corrective')
    assert second.criterion.params == {'stops': True, 'periods': ((2500, 3850),)}
    assert (second.law, second.plot_from, second.show) == (None, 'x-1', ('response',))
    assert second.note == 'A shared note. Its own words.'


BAD = [
    # (what is changed, into what, the field the error names)
    ('factor: 0.25', "factor: 'a quarter'", 'rows[0].criterion.beats_nominal.factor'),
    ('factor: 0.25', 'factor: true', 'rows[0].criterion.beats_nominal.factor'),
    ('factor: 0.25', 'factr: 0.25', 'rows[0].criterion.beats_nominal.factr'),
    ('{factor: 0.25, better_than: first}', '{better_than: first}',
     'rows[0].criterion.beats_nominal'),
    ('{beats_nominal:', '{beats_nominally:', 'rows[0].criterion'),
    ('periods: [[2500, 3850]]', 'periods: [[2500, 3850, 4000]]',
     'rows[1].criterion.motor_nominal.periods[0]'),
    ("section: '5.3'", 'section: 5.3', 'rows[1].section'),
    ("    title: another row\n", '', 'rows[1].title'),
    ('    quick: true\n', '', 'rows[0].quick_steps'),
    ("plot_from: 'x-1'", "plot_from: 'x-3'", 'rows[1].plot_from'),
    ('note_from: shared', 'note_from: unshared', 'rows[1].note_from'),
    ('note_from: shared', 'note_form: shared', 'rows[1].note_form'),
    ("id: 'x-2'", "id: 'x-1'", 'rows[1].id'),
    ('version: 1', 'version: 2', 'version'),
]


@pytest.mark.parametrize('old,new,field', BAD)
def test_a_bad_file_gets_one_error_naming_the_file_and_the_field(tmp_path, old, new, field):
    assert old in GOOD_ROW
    path = write(tmp_path, GOOD_ROW.replace(old, new, 1))
    with pytest.raises(ClaimsError) as caught:
        load_claims(CHECKS, [path])
    assert (caught.value.path, caught.value.field) == (str(path), field)
    assert str(caught.value).startswith(f'{path}: {field}: ')


def test_a_duplicate_key_or_bad_yaml_names_the_file(tmp_path):
    path = write(tmp_path, GOOD_ROW.replace('    law: corrective\n',
                                            '    law: corrective\n    law: first\n'))
    with pytest.raises(ClaimsError, match='duplicate key') as caught:
        load_claims(CHECKS, [path])
    assert caught.value.path == str(path)


# -- the checks on runs made by hand -----------------------------------------------------------

class HandRuns:
    """A context whose every run is the same hand-made one (scenario, arrays), for any law."""

    def __init__(self, y, *, onset: int = 2, output_limit: float = 10.0) -> None:
        y = np.asarray(y, dtype=float).reshape(-1, 1)
        self.seeds = range(1)
        self.scenario = types.SimpleNamespace(
            failures=[types.SimpleNamespace(onset=onset)],
            plant=types.SimpleNamespace(output_limit=output_limit))
        self.out = {'y': y, 'y_desired': np.zeros_like(y)}

    def run(self, name, *, law=None, seed=None, overrides=None):
        return self.scenario, self.out


def judged(name: str, ctx: HandRuns, **params):
    row = dataclasses.replace(EXPERIMENTS[0], criterion=Criterion(name, params))
    return judge(ctx, row)


def test_an_rms_bound_fails_on_a_run_above_it():
    # errors 0.1, -0.1, 0.1 after the onset at step 2: RMS sqrt((3 x 0.01) / 3) = 0.1
    ctx = HandRuns([0.0, 0.0, 0.0, 0.1, -0.1, 0.1])
    above = judged('bounded_over_seeds', ctx, max_rms=0.05)
    assert above.status == FAIL
    assert 'RMS error after the first fault 0.1 (needs < 0.05)' in above.measured
    assert judged('bounded_over_seeds', ctx, max_rms=0.2).status == PASS


def test_an_unbounded_run_fails_bounded_and_is_dated_by_diverges():
    # |y| reaches the limit 10 at step 3 (12 >= 10), not before
    ctx = HandRuns([0.0, 1.0, 5.0, 12.0, math.inf])
    assert judged('bounded_over_seeds', ctx).status == FAIL
    assert 'bounded on 0 of 1 seeds' in judged('bounded_over_seeds', ctx).measured
    inside = judged('diverges', ctx, low=2, high=4)
    assert (inside.status, inside.measured) == (PASS, '|y| >= 10 from step 3 (band 2\u20134)')
    assert judged('diverges', ctx, low=220, high=240).status == FAIL


def test_beating_nominal_control_needs_the_factor():
    # every law gives the same run here, so the regulator's RMS is 1 x nominal control's
    ctx = HandRuns([0.0, 0.0, 0.0, 0.3, 0.4])
    assert judged('beats_nominal', ctx, factor=0.5).status == FAIL
    assert judged('beats_nominal', ctx, factor=1.0).status == PASS
