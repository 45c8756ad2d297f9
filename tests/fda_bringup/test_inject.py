"""Message loss and delay from the command line or a scenario's inject block
(fda_bringup.inject): parsing and errors, where the relays go, and runs through the graph in
this process. Lock-step through a lossy relay must give exactly the offline run (the plant
re-sends, the regulator answers again); real time counts each dropped command as a deadline
miss. Across processes: tests/e2e/test_run_script.py."""
import json

import numpy as np
import pytest
from fda_bringup.inject import (inject_report, merge_inject, parse_inject_option, relay_params,
                                relay_remaps)
from fda_core.errors import FdaError, ScenarioError

rclpy = pytest.importorskip('rclpy')
from fda_bringup.run import main as run_main  # noqa: E402
from fda_bringup.scenario import load_scenario, parse_scenario  # noqa: E402


@pytest.mark.parametrize('text, entry', [
    ('regulator/command:drop=0.03,max_delay=2',
     {'topic': 'regulator/command', 'drop': 0.03, 'max_delay': 2}),
    ('plant/output:drop=0.1,max_delay=0,seed=7',
     {'topic': 'plant/output', 'drop': 0.1, 'max_delay': 0, 'seed': 7}),
    ('diagnosis/fault_status:max_delay=3', {'topic': 'diagnosis/fault_status', 'max_delay': 3}),
])
def test_the_option_reads_topic_and_fields(text, entry):
    assert parse_inject_option(text) == entry


@pytest.mark.parametrize('text, says', [
    ('regulator/command', 'expected TOPIC:'),
    ('regulator/command:drop', "'drop'"),
    ('regulator/command:loss=0.1', "'loss=0.1'"),
    ('regulator/command:drop=lots', 'drop: not a number'),
])
def test_a_malformed_option_is_one_error_naming_the_flag(text, says):
    with pytest.raises(FdaError, match='--inject') as err:
        parse_inject_option(text)
    assert says in str(err.value)


@pytest.mark.parametrize('block, field', [
    ('[{topic: plant/truth}]', 'inject[0].topic'),
    ('[{topic: regulator/command, drop: 1.5}]', 'inject[0].drop'),
    ('[{topic: regulator/command, max_delay: -1}]', 'inject[0].max_delay'),
    ('[{topic: regulator/command, loss: 0.1}]', 'inject[0].loss'),
    ('[{topic: plant/output}, {topic: plant/output}]', 'inject[1].topic'),
    ('{topic: plant/output}', 'inject'),
])
def test_a_bad_inject_block_names_the_file_and_the_field(block, field):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(f'name: x\ninject: {block}\n', path='my.yaml')
    assert err.value.path == 'my.yaml' and err.value.field == field


def test_an_option_replaces_the_entry_of_its_topic_and_adds_others():
    entries = [{'topic': 'plant/output', 'drop': 0.2}, {'topic': 'regulator/command'}]
    options = [{'topic': 'regulator/command', 'drop': 0.5}, {'topic': 'diagnosis/status'}]
    assert merge_inject(entries, options) == [{'topic': 'plant/output', 'drop': 0.2}] + options


def test_relays_sit_between_the_publisher_and_the_nodes_that_act_on_the_topic(tmp_path):
    s = parse_scenario('name: x\nperiod: 0.01\ninject: [{topic: regulator/command, drop: 0.1, '
                       'max_delay: 2}, {topic: plant/output, seed: 4}]\n')
    names = ['recorder', 'detector', 'regulator', 'plant']
    assert relay_remaps(s.inject, names) == [
        'relay_regulator_command:in:=regulator/command',
        'relay_regulator_command:out:=regulator/command_relayed',
        'plant:regulator/command:=regulator/command_relayed',
        'relay_plant_output:in:=plant/output', 'relay_plant_output:out:=plant/output_relayed',
        'detector:plant/output:=plant/output_relayed',
        'regulator:plant/output:=plant/output_relayed']
    params = relay_params(s.inject, names, period=0.01, mode='lockstep', counts_dir=tmp_path)
    relay = params['relay_regulator_command']['ros__parameters']
    assert relay['type'] == 'fda_msgs/msg/ControlCommand' and relay['max_delay'] == 2
    assert params['relay_plant_output']['ros__parameters']['seed'] == 4
    # the plant takes the relay's commands, re-sends after 2 x (2 + 1) periods of 10 ms, and
    # waits before step 0 for the recorder and the relay on plant/output only
    assert params['plant']['ros__parameters'] == {
        'command_publisher': 'relay_regulator_command', 'resend_timeout': pytest.approx(0.06),
        'expected_subscribers': 2}
    real_time = relay_params(s.inject[:1], names, period=0.01, mode='realtime',
                             counts_dir=tmp_path)
    assert real_time['plant']['ros__parameters'] == {
        'command_publisher': 'relay_regulator_command'}
    (tmp_path / 'relay_plant_output.json').write_text('{"dropped": 3}')
    report = inject_report(s.inject, tmp_path)
    assert report[0]['counts'] is None and report[1]['counts'] == {'dropped': 3}
    assert report[1]['relay'] == 'relay_plant_output' and report[1]['drop'] == 0.0


SCENARIO = ('name: inj\nsteps: {steps}\nseed: 3\nmode: {mode}\nperiod: 0.01\n'
            'regulator: {{law: corrective}}\n'
            'failures: [{{T: 40, expression: "0.5*sin(y(k)*y(k-1))"}}]\n{extra}')


def _run(tmp_path, name, *flags, steps=150, mode='lockstep', extra=''):
    from fda_bringup.summary import run_arrays
    scenario = tmp_path / f'{name}.yaml'
    scenario.write_text(SCENARIO.format(steps=steps, mode=mode, extra=extra))
    out = tmp_path / name
    assert run_main(['--scenario', str(scenario), '--out', str(out), '--no-plots', *flags]) == 0
    return json.loads((out / 'summary.json').read_text()), run_arrays(out / 'bag')


def test_lockstep_through_lossy_relays_is_the_offline_run_exactly(tmp_path, capsys):
    from fda_bringup.simulate import simulate
    summary, arrays = _run(tmp_path, 'cli', '--inject', 'regulator/command:drop=0.1,max_delay=2',
                           '--inject', 'plant/output:drop=0.05,max_delay=1,seed=2')
    # the start line says what is injected; progress ends with every step (stderr)
    out, err = capsys.readouterr()
    assert 'regulator/command drop 0.1 delay 0-2, plant/output drop 0.05 delay 0-1' in out
    assert '[run inj] 150/150 steps (100 %)' in err
    offline = simulate(load_scenario(tmp_path / 'cli.yaml'))
    np.testing.assert_array_equal(arrays['y'], offline['y'])
    np.testing.assert_array_equal(arrays['u'], offline['u'])
    counts = {i['topic']: i['counts'] for i in summary['inject']}
    assert counts['regulator/command']['dropped'] > 0
    assert counts['plant/output']['dropped'] > 0 and counts['plant/output']['delayed'] > 0
    for c in counts.values():   # every message is dropped, forwarded or still waiting
        assert c['received'] == c['dropped'] + c['forwarded'] + c['waiting']
    # the same relays from the scenario's own inject block: the same run and counts
    block = ('inject: [{topic: regulator/command, drop: 0.1, max_delay: 2}, '
             '{topic: plant/output, drop: 0.05, max_delay: 1, seed: 2}]\n')
    from_file, arrays_file = _run(tmp_path, 'file', extra=block)
    np.testing.assert_array_equal(arrays_file['y'], offline['y'])
    assert from_file['inject'] == summary['inject']


def test_real_time_counts_every_dropped_command_as_a_deadline_miss(tmp_path):
    summary, arrays = _run(tmp_path, 'rt', '--inject', 'regulator/command:drop=0.1,seed=1',
                           steps=200, mode='realtime')
    counts = summary['inject'][0]['counts']
    assert summary['steps'] == 200 and counts['dropped'] > 5
    # no re-sends in real time: a dropped command leaves its sample without one
    assert summary['deadline_misses'] >= counts['dropped']
    assert summary['bounded'] is True
