"""Every mode reaches the lock-step verdicts: each chapter VI scenario and one scenario per law,
run in real time in one process and with a process per node, against the lock-step run.

The lock-step reference is the offline core (``simulate``), bit-for-bit a lock-step graph run
(tests/e2e/test_run_script.py checks that). In real time the regulator answers y(k) at once
with the newest fault status and diagnosis it has, those of step k - 1 (README, "The node
graph"): a source it selects comes one step after the lock-step run's, and the statuses,
decided by the detector and the diagnosis on the samples themselves, at the same steps. That
holds exactly in a run without deadline misses and late statuses. A missed deadline is a
counted deviation: the plant held the last input, and from that sample on its trajectory is
another one. So is a status that came late (``RegulatorState.status_step`` older than k - 1,
``summary.json: late_statuses``) and said other than the one of k - 1: u(k) acted on older
health than the documented delay, and another one. The test
then asks for the lock-step verdicts exactly up to that sample, and after it only for
verdicts the lock-step run reaches too (a marginal decision, such as the bouncing of §6.2.1.3,
may then bounce fewer times, but no status or source appears that lock-step never has). The
runs are cut after the text's last event, to keep the matrix within the suite's budget.
"""
import json

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from fda_bringup.bag import read_bag  # noqa: E402
from fda_bringup.run import main as run_main  # noqa: E402
from fda_bringup.run import resolve_scenario  # noqa: E402
from fda_bringup.scenario import load_scenario  # noqa: E402
from fda_bringup.simulate import simulate  # noqa: E402
from fda_msgs.msg import PlantOutput  # noqa: E402
from fda_ros.topics import DIAGNOSIS_STATUS, FAULT_STATUS, PLANT_OUTPUT  # noqa: E402
from fda_ros.topics import REGULATOR_STATE  # noqa: E402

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


def changes(values: dict) -> list:
    """(step, value) at the first step and wherever the value changes, over the steps present
    (a step missing from a real-time bag is skipped, not a change)."""
    out = []
    for k in sorted(values):
        if not out or values[k] != out[-1][1]:
            out.append((k, values[k]))
    return out


def same_sequence(real_time: list, lockstep: list, *, delay: int) -> bool:
    """The same values in the same order, each change ``delay`` steps after lock-step's (the
    first entry, step 0, at 0)."""
    if [v for _, v in real_time] != [v for _, v in lockstep]:
        return False
    return all(k_rt == k_ls + (delay if k_ls else 0)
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
                'bounded': bool(np.all(np.abs(out['y']) < scenario.plant.output_limit)),
                'status': {k: (int(s), m) for k, (s, m) in
                           enumerate(zip(out['status'], out['matched']))},
                'source': dict(enumerate(int(s) for s in out['source'])),
                'diagnosed': scenario.diagnosis.enabled,
                'evaluation_period': scenario.detector.every}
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
    bag = read_bag(out / 'bag')
    # from the first sample of an input other than the regulator's (a missed deadline held the
    # last one) the plant's trajectory is another one: up to it the verdicts must be the
    # lock-step ones exactly, after it they may differ where a decision is marginal, but stay
    # among the lock-step run's own
    held = next((int(m.step) for _, m in bag[PLANT_OUTPUT]
                 if m.step > 0 and m.command_mode != PlantOutput.COMMANDED), steps + 1)
    assert (held > steps) is (summary['deadline_misses'] == 0)
    # so does a decision on a status older than k - 1 (it came late) where that status says
    # other than the one of k - 1 would have: u(k) is then another
    late = [int(m.step) for _, m in bag[REGULATOR_STATE] if m.status_step < int(m.step) - 1]
    assert len(late) == summary['late_statuses']
    if ref['diagnosed']:
        health = {int(m.step): (int(m.status), m.matched_model) for _, m in bag[DIAGNOSIS_STATUS]}
        initial = (0, '')   # NOMINAL before the first diagnosis
    else:
        health = {int(m.step): bool(m.alarm) for _, m in bag[FAULT_STATUS]}
        initial = False
    acted_on = {int(m.step): int(m.status_step) for _, m in bag[REGULATOR_STATE]}
    parted = min([held] + [k for k in late
                           if health.get(acted_on[k], initial) != health.get(k - 1, initial)])
    margin = ref['evaluation_period']   # a decision due before the miss may come after it
    sources = {int(m.step): int(m.source) for _, m in bag[REGULATOR_STATE]}
    agree(sources, ref['source'], delay=REAL_TIME_DELAY, parted=parted, margin=margin)
    if ref['diagnosed']:
        agree(health, ref['status'], delay=0, parted=parted, margin=margin)


def agree(real_time: dict, lockstep: dict, *, delay: int, parted: int, margin: int) -> None:
    """The real-time run's values: the lock-step ones, ``delay`` steps later, before step
    ``parted``; from it on, only values the lock-step run takes from ``parted - margin`` on."""
    before = changes({k: v for k, v in real_time.items() if k < parted})
    # real-time step k has lock-step's value of k - delay, step 0 its own
    expected = changes({k: v for k, v in lockstep.items() if k < max(parted - delay, 1)})
    assert same_sequence(before, expected, delay=delay), (parted, before, expected)
    after = {v for k, v in real_time.items() if k >= parted}
    allowed = {v for k, v in lockstep.items() if k + delay >= parted - margin}
    assert after <= allowed, (parted, sorted(after - allowed), changes(real_time))


def test_the_comparison_fails_where_it_should():
    """agree() on hand-made runs: lock-step switches 0 -> 2 at 10 and 2 -> 1 at 20."""
    lockstep = {k: 0 if k < 10 else 2 if k < 20 else 1 for k in range(40)}
    late = {k: 0 if k < 11 else 2 if k < 21 else 1 for k in range(40)}
    agree(late, lockstep, delay=1, parted=41, margin=5)            # one step later: agrees
    with pytest.raises(AssertionError):                           # two steps later: not
        agree({k: 0 if k < 12 else 2 for k in range(40)}, lockstep, delay=1, parted=41,
              margin=5)
    # after a miss at 25: a value lock-step has there passes, one it never has does not
    agree({**late, 30: 2, 31: 2}, lockstep, delay=1, parted=25, margin=5)
    with pytest.raises(AssertionError):
        agree({**late, 30: 3}, lockstep, delay=1, parted=25, margin=5)
