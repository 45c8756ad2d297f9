"""Every mode reaches the lock-step verdicts: each chapter VI scenario and one scenario per law,
run in real time in one process and with a process per node, against the lock-step run.

The lock-step reference is the offline core (``simulate``), bit-for-bit a lock-step graph run
(tests/e2e/test_run_script.py checks that). In real time the regulator answers y(k) at once
with the newest fault status and diagnosis it has, those of step k - 1 (README, "The node
graph"): a source it selects comes one step after the lock-step run's, and the statuses,
decided by the detector and the diagnosis on the samples themselves, at the same steps. That
holds exactly in a run without deadline misses. A missed deadline is a counted deviation: the
plant held the last input, its trajectory is no longer the lock-step one, and a decision may
move to the detector's next evaluation; the test then asks for the same decisions in the same
order, each within that evaluation period (and a one-step source that fell on a skipped step
may be missing). The runs are cut after the text's last event, to keep the matrix within the
suite's budget.
"""
import json

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from fda_bringup.bag import read_bag  # noqa: E402
from fda_bringup.run import main as run_main  # noqa: E402
from fda_bringup.run import resolve_scenario  # noqa: E402
from fda_bringup.simulate import simulate  # noqa: E402
from fda_plant.scenario import load_scenario  # noqa: E402
from fda_plant.topics import DIAGNOSIS_STATUS, REGULATOR_STATE  # noqa: E402

# (scenario, law override, steps): the steps reach past the text's last event of the scenario
CASES = (
    ('s6_2_1_1_anticipated_then_combined', None, 470),       # unanticipated at 434
    ('s6_2_1_2_anticipated_then_unanticipated', None, 400),  # unanticipated at 369
    ('s6_2_1_3_threshold_1e-4', None, 680),                  # bouncing after 550
    ('s6_2_2_1_nn_anticipated_then_unanticipated', None, 350),   # unanticipated at 319
    ('s6_2_2_2_nn_slow_incipient_then_abrupt', None, 640),   # unanticipated at 604
    ('s6_2_2_3_nn_anticipated_then_unanticipated', None, 560),   # unanticipated at 529
    ('s6_3_false_alarm_noise_bursts', None, 600),            # the third burst's false alarm
    ('s4_1_2_1_consecutive_abrupt', 'nominal', 260),         # unbounded after 230
    ('s4_1_2_1_consecutive_abrupt', 'first', 260),
    ('s4_1_1_1_abrupt', 'corrective', 260),
    ('s4_2_2_abrupt', 'search', 260),
)
MODES = ('--in-process', '--processes')
REAL_TIME_DELAY = 1   # steps: the regulator acts on the status of k - 1


def changes(values: dict, *, min_run: int = 1) -> list:
    """(step, value) at the first step and wherever the value changes, over the steps present
    (a step missing from a real-time bag is skipped, not a change); a value held on fewer
    than ``min_run`` steps in between is dropped, as if the value before it had lasted."""
    runs = []                                # [first step, value, steps present]
    for k in sorted(values):
        if runs and values[k] == runs[-1][1]:
            runs[-1][2] += 1
        else:
            runs.append([k, values[k], 1])
    kept = []
    for i, run in enumerate(runs):
        if 0 < i < len(runs) - 1 and run[2] < min_run:
            continue
        if kept and kept[-1][1] == run[1]:
            continue                         # the same value again after a dropped blip
        kept.append(run)
    return [(k, value) for k, value, _ in kept]


def same_sequence(real_time: list, lockstep: list, *, delay: int, tolerance: int = 0) -> bool:
    """The same values in the same order, each change ``delay`` steps after lock-step's, within
    ``tolerance`` steps (the first entry, step 0, at 0)."""
    if [v for _, v in real_time] != [v for _, v in lockstep]:
        return False
    return all(abs(k_rt - k_ls - (delay if k_ls else 0)) <= tolerance
               for (k_rt, _), (k_ls, _) in zip(real_time, lockstep))


@pytest.fixture(scope='module')
def lockstep():
    cache = {}

    def reference(name, law, steps):
        if (name, law) not in cache:
            overrides = {'steps': steps, **({'regulator.law': law} if law else {})}
            scenario = load_scenario(resolve_scenario(name), overrides=overrides)
            out = simulate(scenario)
            cache[name, law] = {
                'bounded': bool(np.all(np.abs(out['y']) < scenario.output_limit)),
                'status': {k: (int(s), m) for k, (s, m) in
                           enumerate(zip(out['status'], out['matched']))},
                'source': dict(enumerate(int(s) for s in out['source'])),
                'diagnosed': scenario.diagnosis.enabled,
                'evaluation_period': scenario.detector_every}
        return cache[name, law]
    return reference


@pytest.mark.parametrize('mode', MODES, ids=lambda m: m.strip('-'))
@pytest.mark.parametrize('name,law,steps', CASES,
                         ids=[f'{n[:8]}-{law or "own"}' for n, law, _ in CASES])
def test_real_time_reaches_the_lockstep_verdicts(name, law, steps, mode, lockstep, tmp_path):
    ref = lockstep(name, law, steps)
    out = tmp_path / 'run'
    argv = ['--scenario', name, '--mode', 'realtime', mode, '--steps', str(steps),
            '--no-plots', '--no-saving', '--out', str(out)] + (['--law', law] if law else [])
    assert run_main(argv) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['bounded'] is ref['bounded']
    # no legitimate command refused: not as foreign, not for an incomplete discovery
    assert summary['foreign_commands'] == 0 and summary['unverified_commands'] == 0
    exact = summary['deadline_misses'] == 0
    tolerance = 0 if exact else ref['evaluation_period']
    min_run = 1 if exact else 2
    bag = read_bag(out / 'bag')
    states = changes({int(m.step): int(m.source) for _, m in bag[REGULATOR_STATE]},
                     min_run=min_run)
    expected = changes(ref['source'], min_run=min_run)
    assert same_sequence(states, expected, delay=REAL_TIME_DELAY, tolerance=tolerance), (
        summary['deadline_misses'], states, expected)
    if ref['diagnosed']:
        diagnoses = changes({int(m.step): (int(m.status), m.matched_model)
                             for _, m in bag[DIAGNOSIS_STATUS]})
        expected = changes(ref['status'])
        assert same_sequence(diagnoses, expected, delay=0, tolerance=tolerance), (
            summary['deadline_misses'], diagnoses, expected)
