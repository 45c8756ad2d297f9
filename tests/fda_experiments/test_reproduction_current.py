"""docs/reproduction.md was generated from the current code, scenarios and models (no runs).

The report records the digest of its inputs (fda_experiments.reproduction_inputs); a change to any
of them since the report was written makes it stale, and this test says so."""
import pathlib
import re

from fda_experiments.reproduce import EXPERIMENTS
from fda_experiments.reproduction_inputs import (RECORD, input_files, inputs_digest,
                                                 recorded_digest, source_files)

ROOT = pathlib.Path(__file__).resolve().parents[2]
REPORT = ROOT / 'docs' / 'reproduction.md'
STALE = 'docs/reproduction.md is stale: run scripts/reproduce.sh'


def test_committed_report_was_generated_from_the_current_inputs():
    text = REPORT.read_text()
    recorded = recorded_digest(text)
    current, n_files = inputs_digest(ROOT)
    assert recorded is not None, f'{STALE} (it records no digest of its inputs)'
    assert recorded == current, (f'{STALE} (its inputs changed: digest {recorded[:12]} '
                                 f'recorded, {current[:12]} now over {n_files} files)')
    rows = re.findall(r'^\| \*\*(.+?)\*\*', text, flags=re.MULTILINE)
    assert sorted(rows) == sorted(e.id for e in EXPERIMENTS), (
        f'{STALE} (a partial run, or rows added or removed since)')


def test_the_digest_covers_the_regulator_the_scenarios_and_the_models():
    names = {p.relative_to(ROOT).as_posix() for p in input_files(ROOT)}
    sources = {p.relative_to(ROOT).as_posix() for p in source_files(ROOT)}
    src = 'ros_ws/src'
    for module in ('fda_regulator/fda_regulator/lmbr.py',
                   'fda_regulator/fda_regulator/regulator.py',
                   'fda_diagnosis/fda_diagnosis/diagnosis.py', 'fda_plant/fda_plant/plant.py',
                   'fda_bringup/fda_bringup/simulate.py',
                   'fda_experiments/fda_experiments/reproduce.py'):
        assert f'{src}/{module}' in sources, module
    # never run by the report
    assert f'{src}/fda_experiments/fda_experiments/bench.py' not in sources
    assert 'scenarios/s4_1_1_1_abrupt.yaml' in names
    assert f'{src}/fda_experiments/fda_experiments/claims/chapter4.yaml' in names
    assert f'{src}/fda_experiments/fda_experiments/reproduction_claims.py' in sources
    assert 'scenarios/banks/case1_6_3.yaml' in names
    assert f'{src}/fda_core/fda_core/networks/case3_nominal_model.json' in names


def test_the_digest_changes_with_any_input(tmp_path):
    for path in input_files(ROOT):
        target = tmp_path / path.relative_to(ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(path.read_bytes())
    before, n_files = inputs_digest(tmp_path)
    assert (before, n_files) == inputs_digest(ROOT)  # paths are repository-relative
    lmbr = tmp_path / 'ros_ws/src/fda_regulator/fda_regulator/lmbr.py'
    lmbr.write_text(lmbr.read_text() + '\n# changed\n')
    assert inputs_digest(tmp_path)[0] != before
    report = f'- Inputs: inputs sha256 `{before}` of {n_files} files'
    assert RECORD.search(report) and recorded_digest(report) == before
