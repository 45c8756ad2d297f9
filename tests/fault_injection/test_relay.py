"""Message loss and delay: the relay node between two fda topics, dropping 1 % / 10 % and
delaying the rest by 0-3 periods. Lock-step must give exactly the fault-free trajectory (the
plant re-sends, the regulator answers again, stale commands are ignored); real time must keep
its clock, hold or go safe honestly, and never apply anything outside the limits."""
import math

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip('rclpy')
from fda_msgs.msg import PlantOutput  # noqa: E402
from fi_graph import InProcess, Probe, finite_within, write_scenario  # noqa: E402

COMMAND_RAW = 'regulator/command_raw'
OUTPUT_RAW = 'plant/output_raw'


def _dropping_seed(drop: float, within: int = 100) -> int:
    """The first seed whose schedule drops a message among the first ``within``: a 1 % relay
    on a short run then surely drops one."""
    from fda_bringup.relay import RelaySchedule
    for seed in range(1000):
        schedule = RelaySchedule(drop=drop, max_delay=3, seed=seed)
        if any(schedule.fate() is None for _ in range(within)):
            return seed
    raise AssertionError('no seed drops')


def _graph(tmp_path, scenario, *, topic: str, drop: float, plant: dict, seed: int):
    """Args of an in-process graph with a relay on ``topic`` (command or output path)."""
    params = {
        'plant': {'ros__parameters': {'scenario': str(scenario), 'linger': 0.0,
                                      'expected_subscribers': 3, **plant}},
        'detector': {'ros__parameters': {'scenario': str(scenario)}},
        'regulator': {'ros__parameters': {'scenario': str(scenario)}},
        'relay': {'ros__parameters': {'drop': drop, 'max_delay': 3, 'period': 0.01,
                                      'seed': seed}},
    }
    if topic == 'command':
        params['plant']['ros__parameters']['command_publisher'] = 'relay'
        remaps = ['-r', f'regulator:regulator/command:={COMMAND_RAW}',
                  '-r', f'relay:in:={COMMAND_RAW}', '-r', 'relay:out:=regulator/command']
    else:   # plant -> regulator: the regulator hears y(k) only through the relay
        params['relay']['ros__parameters']['type'] = 'fda_msgs/msg/PlantOutput'
        remaps = ['-r', f'regulator:plant/output:={OUTPUT_RAW}',
                  '-r', 'relay:in:=plant/output', '-r', f'relay:out:={OUTPUT_RAW}']
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(params))
    return ['--params-file', str(path)] + remaps


def _run(args, steps):
    from fda_bringup.relay_node import RelayNode
    from fda_diagnosis.detector_node import DetectorNode
    from fda_plant.plant_node import PlantNode
    from fda_regulator.regulator_node import RegulatorNode
    with InProcess(args) as g:
        probe = g.add(Probe())
        relay = g.add(RelayNode())
        g.add(DetectorNode())
        g.add(RegulatorNode())
        plant = g.add(PlantNode())
        done = g.spin(lambda: probe.last_step >= steps)
        return done, probe.by_step(), relay.schedule.counts, plant


@pytest.mark.parametrize('topic,drop', [('command', 0.10), ('command', 0.01), ('output', 0.10)])
def test_lockstep_through_a_lossy_relay_gives_the_fault_free_run_exactly(
        tmp_path, topic, drop, fault_ledger):
    from fda_bringup.scenario import load_scenario
    from fda_bringup.simulate import simulate
    steps = 150
    scenario = write_scenario(tmp_path, steps=steps)
    args = _graph(tmp_path, scenario, topic=topic, drop=drop, seed=_dropping_seed(drop),
                  plant={'resend_timeout': 0.05, 'command_loss_periods': 0})
    done, out, counts, plant = _run(args, steps)
    offline = simulate(load_scenario(scenario))
    y = np.array([out[k].y for k in range(steps + 1)]) if done else None
    u = np.array([out[k].u_applied for k in range(1, steps + 1)]) if done else None
    same = done and np.array_equal(y, offline['y']) and np.array_equal(u, offline['u'])
    nan = sum(not finite_within(m.u_applied, -2.0, 2.0) for m in out.values())
    foreign = sum(m.foreign_commands for m in out.values() if m.final)
    fault_ledger.record(
        f'relay {topic} path: drop {drop:.0%}, delay 0-3 (lock-step)', survived=same,
        nan_to_actuator=nan,
        detail=f'{counts.received} in, {counts.dropped} dropped, {counts.delayed} delayed; '
        f'{plant.resends} re-sends, {plant.loop.stale_commands} stale; '
        f'bit-for-bit {"equal" if same else "DIFFERENT"}')
    assert done, f'stalled at step {max(out, default=-1)}'
    assert counts.dropped > 0 and counts.delayed > 0
    np.testing.assert_array_equal(y, offline['y'])
    np.testing.assert_array_equal(u, offline['u'])
    assert all(m.command_mode == PlantOutput.COMMANDED for k, m in out.items() if k > 0)
    assert foreign == 0 and nan == 0


def test_real_time_through_a_lossy_relay_holds_or_goes_safe_honestly(tmp_path, fault_ledger):
    steps, n = 300, 10
    scenario = write_scenario(tmp_path, steps=steps, mode='realtime', period=0.01)
    args = _graph(tmp_path, scenario, topic='command', drop=0.10,
                  plant={'command_loss_periods': n}, seed=5)
    done, out, counts, plant = _run(args, steps)
    samples = [out[k] for k in sorted(out)]
    modes = [m.command_mode for m in samples[1:]]
    held = modes.count(PlantOutput.HELD)
    safe = modes.count(PlantOutput.SAFE)
    limits = all(finite_within(m.u_applied, -2.0, 2.0) for m in samples)
    nan = sum(not all(math.isfinite(v) for v in m.u_applied) for m in samples)
    # a safe sample only after more than n consecutive misses
    run, early_safe = 0, 0
    for mode in modes:
        if mode == PlantOutput.COMMANDED:
            run = 0
        else:
            run += 1
            early_safe += mode == PlantOutput.SAFE and run <= n
    last = samples[-1]
    ok = (done and sorted(out) == list(range(steps + 1)) and limits and early_safe == 0
          and last.deadline_misses == held + safe and last.safe_steps == safe)
    fault_ledger.record('relay command path: drop 10%, delay 0-3 (real time)', survived=ok,
                        nan_to_actuator=nan,
                        detail=f'{counts.dropped} dropped, {counts.delayed} delayed; {held} '
                        f'held, {safe} safe, {modes.count(PlantOutput.COMMANDED)} commanded')
    assert done and sorted(out) == list(range(steps + 1))   # the plant kept its own clock
    assert limits and early_safe == 0
    assert last.deadline_misses == held + safe and last.safe_steps == safe
    for k, m in out.items():
        if k > 0 and m.command_mode == PlantOutput.SAFE:
            assert list(m.u_applied) == [0.0]
        if k > 0 and m.command_mode == PlantOutput.COMMANDED:
            assert m.command_step == k - 1
