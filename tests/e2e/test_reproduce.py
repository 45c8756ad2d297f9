"""End-to-end: scripts/reproduce.sh --quick, as CI runs it."""
import pathlib
import re
import subprocess

from fda_experiments.reproduce import EXPERIMENTS
from fda_experiments.reproduction_inputs import inputs_digest, recorded_digest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def cells(line):
    """The cells of a Markdown table row (an escaped '\\|' stays inside its cell)."""
    return [c.strip() for c in re.split(r'(?<!\\)\|', line.strip())[1:-1]]


def test_quick_reproduction_passes_and_links_existing_figures(tmp_path):
    figures = tmp_path / 'reproduction'
    proc = subprocess.run(['bash', str(ROOT / 'scripts' / 'reproduce.sh'), '--quick',
                           '--out', str(figures)], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    report = tmp_path / 'reproduction.md'
    text = report.read_text()
    rows = [cells(line) for line in text.splitlines() if line.startswith('| **')]
    quick = [e.id for e in EXPERIMENTS if e.quick]
    assert len(quick) >= 10
    by_id = {re.match(r'\*\*(.+?)\*\*', row[0]).group(1): row for row in rows}
    assert sorted(by_id) == sorted(quick)
    header = cells(next(line for line in text.splitlines() if line.startswith('| experiment')))
    result, links = header.index('result'), header.index('figures')
    for exp_id, row in by_id.items():
        assert len(row) == len(header), row
        assert row[result] == 'pass', (exp_id, row)
        targets = re.findall(r'\]\(([^)]+)\)', row[links])
        assert targets, exp_id
        for target in targets:
            assert target.endswith('.png') and (report.parent / target).is_file(), target
    assert f'{len(quick)} pass / 0 fail' in text
    assert recorded_digest(text) == inputs_digest(ROOT)[0]  # what the staleness test compares
    assert '0 fail' in proc.stdout
