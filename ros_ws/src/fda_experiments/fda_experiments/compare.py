"""``scripts/compare.sh``: the project's laws side by side with the classical baselines.

Every row of ``comparison.yaml`` (an accommodated scenario of chapters IV-VI, noise-free and
under each measurement-noise variance; a random set of failures no scenario was tuned on) runs
each law on every seed through the offline core (:func:`fda_bringup.simulate.simulate`,
bit-identical to a lock-step graph run). A cell gives the bounded seeds, the RMS tracking error
after the first fault (mean over the bounded seeds and the worst seed) and the regulator's
compute per step. A law the row's scenario does not admit (the regulator spec refuses it) is
n/a. The report is ``docs/comparison.md`` with a figure per group of rows. The runs go to
``--jobs`` processes, or with ``--cluster`` to a Dask cluster (:mod:`fda_experiments.campaign`),
with the same results.
"""
from __future__ import annotations

import argparse
import hashlib
import math
import os
import pathlib
import sys
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from fda_bringup.run import resolve_scenario
from fda_bringup.scenario import load_scenario
from fda_bringup.simulate import simulate
from fda_core.config import Fields, load_yaml
from fda_core.errors import FdaError, ScenarioError, command_exit
from fda_core.models import LINEAR_IN_CONTROL
from fda_regulator.spec import LAWS

from .campaign import Campaign, add_cluster_argument
from .reproduce import provenance

SPEC = pathlib.Path(__file__).with_name('comparison.yaml')
# --quick (CI): one scenario of case 1 and one of case 4, two seeds, the first noise variance,
# two failures a random set
QUICK_SEEDS = 2
QUICK_ROWS = ('s4_1_1_1_abrupt', 's4_4_1_abrupt')
QUICK_FAILURES = 2


@dataclass(frozen=True)
class Row:
    """One row of the table: a scenario with its overrides, run by each law on each seed."""

    group: str        # the table (and figure) the row belongs to
    label: str        # what the row is called in it
    scenario: str     # a scenario name or path (fda_bringup.run.resolve_scenario)
    overrides: dict = field(default_factory=dict)   # dotted scenario fields
    seeds: tuple = ()   # rows of the same group and label pool their runs (a random set)


@dataclass(frozen=True)
class Task:
    """One run: a row's scenario under ``law`` and ``seed``."""

    row: int
    law: str
    seed: int


# -- the random failure family -----------------------------------------------------------------

TERMS = ('tanh', 'sin', 'poly')
OUTPUTS, INPUT = ('y(k)', 'y(k-1)'), 'u(k)'


def random_term(rng: np.random.Generator, *, amplitude: float, input_slope: float) -> str:
    """One term of the family: a*tanh(b*s) or a*sin(b*s) of s in y(k), y(k-1), u(k), or a
    degree-2 polynomial a*s1*s2 of the outputs; |a| in [amplitude/4, amplitude], b in [0.5, 3].

    A term of u(k) changes the input gain dy(k+1)/du(k) by at most |a b|: it is drawn with
    |a b| <= ``input_slope``, so that the failed plant keeps the sign of its input gain (no law
    tracks a plant whose failure cancels its input); a polynomial of u, of unbounded slope, is
    not drawn."""
    kind = TERMS[rng.integers(len(TERMS))]
    a = float(rng.uniform(0.25, 1.0) * rng.choice((-1.0, 1.0)))
    if kind == 'poly':
        s1, s2 = (OUTPUTS[i] for i in rng.integers(len(OUTPUTS), size=2))
        return f'{a * amplitude:.4g}*{s1}*{s2}'
    b = float(rng.uniform(0.5, 3.0))
    signal = (*OUTPUTS, INPUT)[rng.integers(len(OUTPUTS) + 1)]
    scale = min(amplitude, input_slope / b) if signal == INPUT else amplitude
    return f'{a * scale:.4g}*{kind}({b:.4g}*{signal})'


def random_failures(seed: int, count: int, *, amplitude: float = 0.5, input_slope: float,
                    onsets: tuple = (50, 200), gap: tuple = (100, 200)) -> list[list[dict]]:
    """``count`` failure lists (the ``failures`` block of a scenario) drawn from ``seed``: each
    a sum of one to three :func:`random_term`, abrupt or incipient (alpha in [0.01, 0.1]),
    onset uniform in ``onsets``; half of them followed by a second failure ``gap`` steps
    later (consecutive failures). Onsets in samples.

    ``input_slope`` bounds the change of the input gain dy(k+1)/du(k) of a failure list, all
    its terms together (each of the at most 2 x 3 terms takes a sixth of it); a set takes half
    the plant's least input gain."""
    rng = np.random.default_rng(seed)
    sets = []
    per_term = input_slope / 6.0
    for i in range(count):
        onset = int(rng.integers(*onsets))
        failures = [_random_failure(rng, f'r{i}a', onset, amplitude, per_term)]
        if rng.random() < 0.5:
            failures.append(_random_failure(rng, f'r{i}b', onset + int(rng.integers(*gap)),
                                            amplitude, per_term))
        sets.append(failures)
    return sets


def _random_failure(rng: np.random.Generator, name: str, onset: int, amplitude: float,
                    input_slope: float) -> dict:
    terms = [random_term(rng, amplitude=amplitude, input_slope=input_slope)
             for _ in range(int(rng.integers(1, 4)))]
    failure = {'name': name, 'T': onset, 'expression': ' + '.join(terms)}
    if rng.random() < 0.5:
        failure.update(profile='incipient', alpha=round(float(rng.uniform(0.01, 0.1)), 4))
    return failure


# -- the spec ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Comparison:
    """comparison.yaml: the laws, and the rows by group."""

    laws: tuple
    rows: tuple


def load_comparison(path: pathlib.Path = SPEC, *, quick: bool = False,
                    seeds: int | None = None) -> Comparison:
    """The rows and laws of ``path``; ``quick``: the CI subset (QUICK_*); ``seeds``: seeds
    0 .. seeds-1 a row instead of the spec's."""
    f = Fields(str(path))
    raw = f.mapping(load_yaml(path), '', {'seeds': 20, 'laws': None, 'noise_variances': [0.0],
                                          'rows': [], 'random_sets': []})
    count = f.integer(raw['seeds'], 'seeds', low=1) if seeds is None else seeds
    seeds = tuple(range(QUICK_SEEDS if quick else count))
    laws = tuple(f.choice(law, f'laws[{i}]', LAWS) for i, law in enumerate(raw['laws'] or []))
    if not laws:
        raise f.error('laws', 'required: a list of law names')
    variances = _variances(f, raw['noise_variances'], 'noise_variances')[:1 if quick else None]
    rows = []
    for i, item in enumerate(f.items(raw['rows'], 'rows', 'rows')):
        item = f.mapping(item, f'rows[{i}]', {'scenario': None, 'steps': None,
                                              'noise_variances': None})
        name = f.string(item['scenario'], f'rows[{i}].scenario')
        if quick and name not in QUICK_ROWS:
            continue
        own = variances if item['noise_variances'] is None else _variances(
            f, item['noise_variances'], f'rows[{i}].noise_variances')[:len(variances)]
        steps = {} if item['steps'] is None else {
            'steps': f.integer(item['steps'], f'rows[{i}].steps', low=1)}
        rows += [Row(group=_noise_group(v), label=name, scenario=name,
                     overrides={**steps, **_noise(v)}, seeds=seeds)
                 for v in dict.fromkeys([0.0, *own])]
    for i, item in enumerate(f.items(raw['random_sets'], 'random_sets', 'random sets')):
        rows += _random_rows(item, f, f'random_sets[{i}]', variances, quick=quick)
    return Comparison(laws=laws, rows=tuple(rows))


def _random_rows(item, f: Fields, where: str, variances: list, *, quick: bool) -> list[Row]:
    item = f.mapping(item, where, {'name': None, 'scenario': None, 'steps': None,
                                   'failures': None, 'seeds': None, 'amplitude': 0.5,
                                   'input_slope': None})
    name = f.string(item['name'], f'{where}.name')
    count = QUICK_FAILURES if quick else f.integer(item['failures'], f'{where}.failures', low=1)
    draws = [int(s) for s in f.numbers(item['seeds'], f'{where}.seeds')]
    if len(set(draws)) != len(draws):
        raise f.error(f'{where}.seeds', f'one seed a set, each another: got {draws}')
    amplitude = f.number(item['amplitude'], f'{where}.amplitude', positive=True)
    slope = f.number(item['input_slope'], f'{where}.input_slope', positive=True)
    drawn = {seed: random_failures(seed, count, amplitude=amplitude, input_slope=slope)
             for seed in draws}
    expressions = [{x['expression'] for fs in sets for x in fs} for sets in drawn.values()]
    if any(a & b for i, a in enumerate(expressions) for b in expressions[i + 1:]):
        raise f.error(f'{where}.seeds', 'two sets share a failure: draw them from other seeds')
    steps = {'steps': f.integer(item['steps'], f'{where}.steps', low=1)} if item['steps'] else {}
    rows = []
    for set_index, (seed, sets) in enumerate(drawn.items()):
        label = f'set {chr(ord("A") + set_index)}: {name}, {len(sets)} failures (seed {seed})'
        for v in dict.fromkeys([0.0, *variances]):
            rows += [Row(group=f'random sets, {_noise_label(v)}', label=label,
                         scenario=item['scenario'],
                         overrides={**steps, **_noise(v), 'failures': failures}, seeds=(j,))
                     for j, failures in enumerate(sets)]
    return rows


def _variances(f: Fields, value, where: str) -> list:
    variances = f.numbers(value, where)
    if any(not v >= 0 for v in variances):
        raise f.error(where, f'variances are >= 0, got {variances}')
    return variances


def _noise(variance: float) -> dict:
    return {'noise.variance': float(variance), 'noise.std': None}


def _noise_label(variance: float) -> str:
    return 'noise-free' if variance == 0 else f'noise variance {variance:g}'


def _noise_group(variance: float) -> str:
    return f'scenarios, {_noise_label(variance)}'


# -- the runs ----------------------------------------------------------------------------------

SEED_FREE_LAWS = ('nominal', 'tde', 'adrc')   # no NN: nothing of theirs draws on the seed
CASE_1_LAWS, GENERAL_LAWS = ('first', 'corrective'), ('search',)


def run_task(row: Row, law: str, seed: int) -> dict:
    """One run: ``bounded``, ``rms`` after the first fault (the whole run without a failure;
    None when unbounded), ``us`` the regulator's median compute per step after the first
    fault (µs), ``digest`` of y; ``admitted`` False (and nothing else) when the scenario does
    not admit ``law`` or the text documents it for the other cases (case 1: first and
    corrective; cases 2-4: the search)."""
    try:
        scenario = load_scenario(resolve_scenario(row.scenario), overrides={
            **row.overrides, 'seed': seed, 'regulator.law': law})
    except ScenarioError as err:
        if err.field.startswith('regulator'):
            return {'admitted': False, 'reason': err.reason}
        raise
    if not _documented(row, law, scenario):
        return {'admitted': False, 'reason': 'the text documents it for the other cases'}
    with warnings.catch_warnings(), np.errstate(all='ignore'):
        warnings.simplefilter('ignore')   # a diverging run overflows on its way out
        out = simulate(scenario)
    y, error = out['y'], out['y_desired'] - out['y']
    bounded = bool(np.all(np.abs(y) < scenario.plant.output_limit))
    first = min((f.onset for f in scenario.failures), default=0)
    rms = math.sqrt(float(np.mean(np.sum(error[first + 1:] ** 2, axis=1)))) if bounded else None
    times = out['compute_time'][first:]
    return {'admitted': True, 'bounded': bounded, 'rms': rms,
            'us': float(np.median(times) * 1e6) if times.size else None,
            'digest': hashlib.sha256(np.ascontiguousarray(y).tobytes()).hexdigest()}


def _documented(row: Row, law: str, scenario) -> bool:
    """Whether the text documents ``law`` for the row's case: first and corrective for case 1
    (an analytic nominal model linear in u), the search for cases 2-4 and wherever the
    scenario's own law is the search (§4.2 runs it on the NARMA plant); the other laws
    everywhere."""
    case_1 = (scenario.plant.model in LINEAR_IN_CONTROL
              and scenario.regulator.nominal.model == 'analytic')
    if law in CASE_1_LAWS:
        return case_1
    if law in GENERAL_LAWS and case_1:
        own = load_scenario(resolve_scenario(row.scenario), overrides=row.overrides)
        return own.regulator.law in GENERAL_LAWS
    return True


def run_all(comparison: Comparison, *, jobs: int, cluster: str | None = None,
            quiet: bool = False) -> dict:
    """Every (row, law, seed) on ``jobs`` processes, or on a Dask ``cluster``
    (:class:`fda_experiments.campaign.Campaign`): {Task: result}.

    A seed-free law (SEED_FREE_LAWS) runs seeds 0 and 1 first; where they give the same y
    bit for bit (no noise, no bursts, no uncertainty: nothing random) the other seeds would
    too, and take seed 0's result (marked ``replicated``) instead of running."""
    tasks = [Task(i, law, seed) for i, row in enumerate(comparison.rows)
             for law in comparison.laws
             for seed in (row.seeds[:2] if law in SEED_FREE_LAWS else row.seeds)]
    with Campaign(jobs=jobs, cluster=cluster, quiet=quiet) as campaign:
        results = _run_tasks(campaign, comparison, tasks, desc='compare')
        rest, copies = _seeds_to_run(comparison, results)
        for task in copies:
            results[task] = {**results[Task(task.row, task.law,
                                            comparison.rows[task.row].seeds[0])],
                             'replicated': True}
        results.update(_run_tasks(campaign, comparison, rest,
                                  desc='compare: the other seeds'))
    return results


def _seeds_to_run(comparison: Comparison, results: dict) -> tuple[list, list]:
    """The tasks of the seeds after 0 and 1 of a seed-free law: those to run (seeds 0 and 1
    gave another y) and those seed 0's result stands for (the same y, bit for bit)."""
    rest, copies = [], []
    for i, row in enumerate(comparison.rows):
        for law in SEED_FREE_LAWS:
            if law not in comparison.laws or len(row.seeds) <= 2:
                continue
            a, b = (results[Task(i, law, s)] for s in row.seeds[:2])
            same = a.get('digest') == b.get('digest')   # both None: not admitted
            for seed in row.seeds[2:]:
                (copies if same else rest).append(Task(i, law, seed))
    return rest, copies


def _run_tasks(campaign: Campaign, comparison: Comparison, tasks: list, *, desc: str) -> dict:
    """{Task: run_task's result} of ``tasks``, in task order."""
    done = dict(campaign.run(run_task, [(comparison.rows[t.row], t.law, t.seed) for t in tasks],
                             desc=desc, unit='run'))
    return {task: done[n] for n, task in enumerate(tasks)}


# -- the table ---------------------------------------------------------------------------------

@dataclass
class Cell:
    """One law on one line of the table: over its runs (seeds, or a random set's failures)."""

    runs: int = 0
    bounded: int = 0
    rms: list = field(default_factory=list)      # of the bounded runs
    us: list = field(default_factory=list)
    admitted: bool = True

    def add(self, result: dict) -> None:
        if not result['admitted']:
            self.admitted = False
            return
        self.runs += 1
        self.bounded += result['bounded']
        if result['rms'] is not None:
            self.rms.append(result['rms'])
        if result['us'] is not None:
            self.us.append(result['us'])

    @property
    def all_bounded(self) -> bool:
        return self.admitted and self.runs > 0 and self.bounded == self.runs

    @property
    def mean(self) -> float | None:
        return float(np.mean(self.rms)) if self.rms else None

    @property
    def worst(self) -> float:
        """The worst run's RMS; inf when a run was unbounded."""
        return float(max(self.rms)) if self.all_bounded else math.inf


def table(comparison: Comparison, results: dict) -> dict:
    """{group: {line label: {law: Cell}}} in the rows' order; rows of one group and label (a
    random set's failures) pool into one line."""
    groups: dict = {}
    for row in comparison.rows:
        line = groups.setdefault(row.group, {}).setdefault(row.label, {})
        for law in comparison.laws:
            line.setdefault(law, Cell())
    for task in sorted(results, key=lambda t: (t.row, t.law, t.seed)):
        row = comparison.rows[task.row]
        groups[row.group][row.label][task.law].add(results[task])
    return groups


def best_law(line: dict) -> str | None:
    """The law with the lowest mean RMS among those bounded on every run of the line."""
    candidates = [(cell.mean, law) for law, cell in line.items()
                  if cell.all_bounded and cell.mean is not None]
    return min(candidates)[1] if candidates else None


def format_cell(cell: Cell, *, best: bool) -> str:
    if not cell.admitted:
        return 'n/a'
    text = f'{cell.bounded}/{cell.runs}'
    if cell.rms:
        worst = f'{cell.worst:.3g}' if cell.all_bounded else 'unb.'
        text += f' · {cell.mean:.3g} / {worst}'
    if cell.us:
        text += f' · {np.median(cell.us):.0f} µs'
    return f'**{text}**' if best else text


# -- the report --------------------------------------------------------------------------------

def write_report(groups: dict, laws: tuple, path: pathlib.Path, *, header: list[str]) -> list:
    """docs/comparison.md (``path``) with a table and a figure (``<path stem>/<n>.png``) per
    group; returns the figure paths."""
    folder = path.with_suffix('')
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob('*.png'):
        old.unlink()
    lines = [*header, '']
    figures = []
    for n, (group, rows) in enumerate(groups.items(), start=1):
        figure = folder / f'{n:02d}.png'
        plot_group(group, rows, laws, figure)
        figures.append(figure)
        lines += [f'## {group[0].upper()}{group[1:]}', '',
                  f'![{group}]({folder.name}/{figure.name})', '',
                  '| row | ' + ' | '.join(laws) + ' |', '|---' * (len(laws) + 1) + '|']
        for label, cells in rows.items():
            best = best_law(cells)
            lines.append(f'| {label} | ' + ' | '.join(
                format_cell(cells[law], best=law == best) for law in laws) + ' |')
        lines.append('')
    path.write_text('\n'.join(lines))
    return figures


def plot_group(group: str, rows: dict, laws: tuple, path: pathlib.Path) -> None:
    """Mean RMS after the first fault per row and law (log scale); a law unbounded on some run
    is drawn as a cross at the top, one not admitted is left out."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(rows) + 2.0), 4.0))
    width = 0.8 / len(laws)
    means = [c.mean for cells in rows.values() for c in cells.values() if c.mean]
    top = max(means) * 3 if means else 1.0
    for j, law in enumerate(laws):
        x = np.arange(len(rows)) + (j - (len(laws) - 1) / 2) * width
        cells = [cells[law] for cells in rows.values()]
        heights = [c.mean if c.all_bounded and c.mean else np.nan for c in cells]
        bars = ax.bar(x, heights, width, label=law)
        crosses = [xi for xi, c in zip(x, cells) if c.admitted and c.runs and not c.all_bounded]
        ax.plot(crosses, [top] * len(crosses), 'x', color=bars.patches[0].get_facecolor()
                if bars.patches else 'k', markersize=8)
    ax.set_yscale('log')
    ax.set_xticks(np.arange(len(rows)))
    ax.set_xticklabels([label.split(',')[0] for label in rows], rotation=45, ha='right',
                       fontsize=7)
    ax.set_ylabel('RMS error after the first fault')
    ax.set_title(f'{group} (x: unbounded on some run)', fontsize=9)
    ax.legend(fontsize=7, ncol=len(laws))
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def header_lines(comparison: Comparison, *, runs: int, replicated: int, wall: float,
                 jobs: int, flags: str) -> list[str]:
    commit, stamp = provenance()
    seeds = max((len(row.seeds) for row in comparison.rows), default=0)
    return [
        '# The laws side by side with the classical baselines', '',
        f'Generated by `scripts/compare.sh{flags}` on {stamp}, commit '
        f'{commit}, {seeds} seeds a scenario row: '
        f'{runs} runs of the offline core in {wall:.0f} s on {jobs} processes, and '
        f'{replicated} more of a seed-free law (nominal, tde, adrc) on a row with nothing random, '
        'which seeds 0 and 1 gave bit for bit the same (their result stands for every seed). '
        'Rows and laws: `fda_experiments/comparison.yaml`.', '',
        'A cell: bounded runs / runs · mean / worst RMS tracking error after the first fault '
        '(over the bounded runs; "unb." when one was unbounded) · the regulator\'s median '
        'compute per step after the first fault. Bold: the lowest mean among the laws bounded '
        'on every run. n/a: the scenario does not admit the law (the regulator spec refuses '
        'it), or the text documents it for the other cases (case 1: first and corrective; '
        'cases 2-4: the search). A random set\'s line pools its failures, one run each.']


def project_root() -> pathlib.Path:
    """The checkout the report goes into ($FDA_ROOT, set by scripts/lib.sh; else here)."""
    return pathlib.Path(os.environ.get('FDA_ROOT', '.')).resolve()


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='scripts/compare.sh', description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true',
                    help=f'the CI subset: {", ".join(QUICK_ROWS)}, {QUICK_SEEDS} seeds, '
                         f'{QUICK_FAILURES} failures a random set')
    ap.add_argument('--spec', type=pathlib.Path, default=SPEC, help='rows and laws (YAML)')
    ap.add_argument('--laws', default=None, help='comma-separated laws (default: the spec\'s)')
    ap.add_argument('--seeds', type=int, default=None,
                    help='seeds 0..N-1 a scenario row instead of the spec\'s (the header says so)')
    ap.add_argument('--out', type=pathlib.Path, default=None,
                    help='report (default docs/comparison.md; --quick: runs/comparison-quick.md)')
    ap.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                    help='worker processes (default: all cores, %(default)s)')
    add_cluster_argument(ap)
    return ap.parse_args(argv)


def execute(args: argparse.Namespace) -> int:
    if args.jobs < 1:
        raise FdaError(f'--jobs: must be >= 1, got {args.jobs}')
    if args.seeds is not None and args.seeds < 1:
        raise FdaError(f'--seeds: must be >= 1, got {args.seeds}')
    comparison = load_comparison(args.spec, quick=args.quick, seeds=args.seeds)
    if args.laws:
        laws = tuple(args.laws.split(','))
        unknown = [law for law in laws if law not in LAWS]
        if unknown:
            raise FdaError(f'--laws: unknown {", ".join(unknown)} (one of {", ".join(LAWS)})')
        comparison = Comparison(laws=laws, rows=comparison.rows)
    out = args.out or (project_root() / ('runs/comparison-quick.md' if args.quick
                                         else 'docs/comparison.md'))
    out.parent.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    results = run_all(comparison, jobs=args.jobs, cluster=args.cluster)
    wall = time.monotonic() - start
    groups = table(comparison, results)
    replicated = sum(1 for r in results.values() if r.get('replicated'))
    write_report(groups, comparison.laws, out, header=header_lines(
        comparison, runs=len(results) - replicated, replicated=replicated, wall=wall,
        jobs=args.jobs, flags=''.join(
            (' --quick' if args.quick else '', f' --seeds {args.seeds}' if args.seeds else '',
             f' --laws {args.laws}' if args.laws else ''))))
    print(f'[compare] {len(results) - replicated} runs (+{replicated} replicated) in '
          f'{wall:.0f} s: wrote {out}')
    return 0


def main(argv=None) -> int:
    return command_exit(execute, parse_args(argv))


if __name__ == '__main__':
    # as fda_experiments.compare, not __main__: a cluster's workers import run_task and Row by
    # that name
    from fda_experiments.compare import main as compare_main
    sys.exit(compare_main())
