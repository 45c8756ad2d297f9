"""The real nodes spun in-process in one executor: a whole run, and node-level contracts."""
import json

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from fda_bringup.run import main as run_main  # noqa: E402
from fda_bringup.summary import run_arrays  # noqa: E402

NOISY = '''
name: integration
steps: 300
seed: 4
failures:
  - {T: 20, expression: '0.5*sin(y(k)*y(k-1))'}
  - {T: 100, profile: incipient, alpha: 0.05, expression: '0.2*y(k)*y(k-1)'}
noise: {std: 0.0002}
'''


def test_in_process_run_writes_the_run_folder(tmp_path):
    scenario = tmp_path / 'integration.yaml'
    scenario.write_text(NOISY)
    out = tmp_path / 'run'
    assert run_main(['--scenario', str(scenario), '--out', str(out), '--in-process']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    for key in ('scenario', 'steps', 'dt', 'mode', 'seed', 'faults', 'first_alarm_step',
                'alarm_steps', 'rms_error', 'rms_error_after_first_fault',
                'max_abs_error_last_half', 'bounded', 'deadline_misses', 'wall_s',
                'steps_per_s', 'bag'):
        assert key in summary, key
    assert summary['steps'] == 300 and summary['mode'] == 'lockstep'
    assert summary['faults'] == [
        {'T': 20, 'profile': 'abrupt', 'name': 'f1', 'expression': '0.5*sin(y(k)*y(k-1))'},
        {'T': 100, 'profile': 'incipient', 'name': 'f2', 'expression': '0.2*y(k)*y(k-1)'}]
    assert summary['deadline_misses'] == 0
    # By hand: nominal control tracks y_d exactly before the failure (test_no_failure_tracks_
    # exactly), so y(21) - y_d(21) = 0.5 sin(y_d(20) y_d(19)) = 0.5 sin(0.4262 * 0.3991) =
    # 0.0846 ((4.2); y_d of the 4.1.1 reference model). The window-5 MSE of (3.57) at 21 is then
    # 0.0846^2 / 5 = 1.4e-3, 143x the threshold 1e-5, while before 21 only the noise (std 2e-4,
    # an MSE near 4e-8) is in it: the alarm comes at 21.
    assert summary['first_alarm_step'] == 21
    plots = {p.name for p in (out / 'plots').iterdir()}
    assert plots == {'response.png', 'control.png', 'alarm.png'}
    arrays = run_arrays(out / 'bag')
    assert summary['recording_gaps'] == {}
    # every step on every topic, in order; only a start-up re-send of step 0 may repeat
    from fda_bringup.bag import read_bag
    from fda_ros.topics import FINAL_STEP_OFFSET
    bag = read_bag(out / 'bag')
    (_, truth), = bag.pop('ground_truth')     # the failure schedule, once
    assert list(truth.onsets) == [20, 100]
    for topic, msgs in bag.items():
        steps = [m.step for _, m in msgs]
        expected = list(range(300 + FINAL_STEP_OFFSET[topic] + 1))
        assert sorted(set(steps)) == expected, topic
        assert steps == sorted(steps), topic
        assert len(steps) - len(expected) <= 5 and set(
            s for s in steps if steps.count(s) > 1) <= {0}, topic
    assert arrays['u'].shape == (300, 1) and arrays['y_desired'].shape == (301, 1)
    # the plant applied exactly what the regulator commanded
    np.testing.assert_array_equal(arrays['u_applied'], arrays['u'])


def test_bad_scenario_is_one_clear_error(tmp_path, capsys):
    scenario = tmp_path / 'bad.yaml'
    scenario.write_text('detector: {threshold: -1}\n')
    assert run_main(['--scenario', str(scenario), '--out', str(tmp_path / 'r')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f'error: {scenario}: detector.threshold: must be > 0, got -1.0']


def test_unknown_scenario_name_lists_the_known_ones(capsys):
    assert run_main(['--scenario', 'no_such_scenario']) == 2
    assert 's4_1_2_1_consecutive_abrupt' in capsys.readouterr().err


def test_read_only_parameters_reject_updates(tmp_path):
    from fda_diagnosis.detector_node import DetectorNode
    from rclpy.parameter import Parameter
    scenario = tmp_path / 's.yaml'
    scenario.write_text('steps: 10\n')
    rclpy.init(args=['--ros-args', '-p', f'scenario:={scenario}'])
    try:
        node = DetectorNode()
        result = node.set_parameters([Parameter('scenario', value='/elsewhere.yaml')])[0]
        assert not result.successful and 'fixed once the node has started' in result.reason
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_node_without_scenario_fails_clearly():
    from fda_core.errors import FdaError
    from fda_plant.plant_node import PlantNode
    rclpy.init(args=[])
    try:
        with pytest.raises(FdaError, match='parameter scenario: required'):
            PlantNode()
    finally:
        rclpy.try_shutdown()


def test_real_time_in_process_holds_late_commands_honestly(tmp_path):
    scenario = tmp_path / 'rt.yaml'
    scenario.write_text('name: rt\nsteps: 150\nmode: realtime\nperiod: 0.005\n'
                        'failures: []\n')
    out = tmp_path / 'run'
    assert run_main(['--scenario', str(scenario), '--out', str(out), '--no-plots']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['mode'] == 'realtime' and summary['steps'] == 150
    from fda_bringup.bag import read_bag
    outputs = {}
    for _, m in read_bag(out / 'bag')['plant/output']:
        outputs.setdefault(m.step, m)
    commands = {m.step: m for _, m in read_bag(out / 'bag')['regulator/command']}
    held = [k for k, m in outputs.items() if k > 0 and m.command_step < 0]
    assert outputs[150].deadline_misses == len(held) == summary['deadline_misses']
    for k, m in outputs.items():
        if k > 0 and m.command_step >= 0:
            # an applied command is the one for the previous step, exactly
            assert m.command_step == k - 1
            assert list(m.u_applied) == list(commands[k - 1].u)
        elif k > 0:
            # a held command repeats what was applied before
            assert list(m.u_applied) == list(outputs[k - 1].u_applied)


def test_nodes_in_one_executor_raise_the_emergency_on_diagnostics(tmp_path):
    """plant, detector and regulator spun in-process with a test subscriber: nominal control of
    4.1.2.1 leaves the controllable region and the regulator says so, as ERROR."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from fda_diagnosis.detector_node import DetectorNode
    from fda_plant.plant_node import PlantNode
    from fda_regulator.regulator_node import RegulatorNode
    from fda_ros.executor import make_executor
    from fda_ros.qos import RELIABLE
    from rclpy.node import Node

    scenario = tmp_path / 's.yaml'
    scenario.write_text('steps: 400\nfailures:\n'
                        '  - {T: 20, expression: "0.5*sin(y(k)*y(k-1))"}\n'
                        '  - {T: 100, expression: "0.5*y(k)*y(k-1)"}\n'
                        'regulator: {emergency: {surface_bound: 100.0}}\n')
    rclpy.init(args=['--ros-args', '-p', f'scenario:={scenario}', '-p', 'linger:=0.0'])
    nodes = []
    try:
        nodes = [DetectorNode(), RegulatorNode(), PlantNode(), Node('probe')]
        probe = nodes[-1]
        emergencies, diagnostics = [], []
        probe.create_subscription(DiagnosticStatus, 'regulator/emergency', emergencies.append,
                                  RELIABLE)
        probe.create_subscription(DiagnosticArray, 'diagnostics', diagnostics.append, RELIABLE)
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        import time
        deadline = time.monotonic() + 60
        while not (emergencies and any(s.level == DiagnosticStatus.ERROR
                                       for a in diagnostics for s in a.status)):
            executor.spin_once(timeout_sec=0.1)
            assert time.monotonic() < deadline, 'no emergency reported'
        assert emergencies[-1].level == DiagnosticStatus.ERROR
        assert '|S| exceeded 100' in emergencies[-1].message
        step = int(dict((kv.key, kv.value) for kv in emergencies[-1].values)['emergency_step'])
        assert 100 < step < 260  # before |y| passes 10 at about 231
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


def test_mimo_case_4_in_process_matches_the_offline_core_bit_for_bit(tmp_path):
    # section 4.4.3 through the real nodes: NN nominal model and controller, shared 3-4-2
    # LM estimator, gradient search; the graph must give exactly the offline core's numbers
    import pathlib

    from fda_bringup.scenario import load_scenario
    from fda_bringup.simulate import simulate
    root = pathlib.Path(__file__).resolve().parents[2]
    out = tmp_path / 'run'
    assert run_main(['--scenario', 's4_4_3_mimo', '--steps', '160', '--out', str(out),
                     '--in-process']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['law'] == 'search' and summary['window'] == 25
    assert summary['search_steps'] > 100 and summary['search_iterations_max'] >= 1
    assert 0.5 < summary['inequality_held_fraction'] <= 1.0
    assert {'estimator.png', 'sliding_surface.png'} <= {p.name for p in (out / 'plots').iterdir()}
    arrays = run_arrays(out / 'bag')
    offline = simulate(load_scenario(root / 'scenarios' / 's4_4_3_mimo.yaml',
                                     overrides={'steps': 160}))
    np.testing.assert_array_equal(arrays['y'], offline['y'])
    np.testing.assert_array_equal(arrays['u'], offline['u'])
    np.testing.assert_array_equal(arrays['estimator_output'][:, :2],
                                  offline['estimator_output'])
    np.testing.assert_array_equal(arrays['search_iterations'], offline['search_iterations'])
    np.testing.assert_array_equal(arrays['inequality_held'], offline['inequality_held'])
    assert arrays['u'].shape == (160, 2)


def test_mm_fda_6_2_1_1_with_all_nodes_in_one_process(tmp_path):
    # chapter VI through the real nodes: detector (6.1), diagnosis node (6.2), regulator obeying
    # it, plant, recorder; the status sequence of Fig. 6.4
    out = tmp_path / 'run'
    assert run_main(['--scenario', 's6_2_1_1_anticipated_then_combined', '--out', str(out),
                     '--in-process']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    timeline = summary['status_timeline']
    assert [t[1] for t in timeline] == ['NOMINAL', 'UNANTICIPATED', 'ANTICIPATED',
                                        'UNANTICIPATED']
    # text 6.2.1.1: recognized "approximately 10 to 15 time steps" after the alarm; the status
    # turns unanticipated at the first (6.1) evaluation after the second failure at 430 whose
    # window holds y(431): by 435 (tests/fda_diagnosis/test_fda_runs.py)
    assert timeline[2][2] == 'post_failure_1' and timeline[2][0] - timeline[1][0] <= 15
    assert 430 < timeline[3][0] <= 435
    assert summary['first_recognition_step'] == {'f1': timeline[2][0], 'f2': None}
    assert summary['bounded'] is True
    assert 0.3 < summary['step_saving_vs_unanticipated'] < 0.6
    # a time (judged by the reproduction report, not by a test): 1 - with / without the bank
    # (the summary rounds the times to 1 µs and the saving to 4 digits: equal within that)
    assert summary['compute_saving_vs_unanticipated'] == pytest.approx(
        1.0 - summary['regulator_compute_s_offline'] / summary['regulator_compute_s_baseline'],
        abs=2e-4)
    assert {'status.png', 'signatures.png'} <= {p.name for p in (out / 'plots').iterdir()}
    arrays = run_arrays(out / 'bag')
    assert arrays['model_names'] == ['post_failure_1', 'post_failure_2', 'post_failure_3',
                                     'post_failure_4']
    sources = arrays['regulator_source']
    assert np.all(sources[timeline[2][0]:timeline[3][0]] == 1)   # POST_FAILURE
    # the graph gives the offline core's statuses step for step
    import pathlib

    from fda_bringup.scenario import load_scenario
    from fda_bringup.simulate import simulate
    root = pathlib.Path(__file__).resolve().parents[2]
    offline = simulate(load_scenario(root / 'scenarios' /
                                     's6_2_1_1_anticipated_then_combined.yaml'))
    np.testing.assert_array_equal(arrays['status'], offline['status'])
    np.testing.assert_array_equal(arrays['y'], offline['y'])


def test_diagnosis_node_skips_a_lost_step_instead_of_stalling():
    # real time: a lost fault status must not stop the diagnosis for the rest of the run
    import pathlib

    from fda_diagnosis.diagnosis_node import DiagnosisNode
    from fda_msgs.msg import FaultStatus, PlantOutput
    root = pathlib.Path(__file__).resolve().parents[2]
    scenario = root / 'scenarios' / 's6_2_1_1_anticipated_then_combined.yaml'
    rclpy.init(args=['--ros-args', '-p', f'scenario:={scenario}'])
    try:
        node = DiagnosisNode()
        for k in range(6):
            node.on_output(PlantOutput(step=k, y=[0.0], u_applied=[0.0]))
            if k != 2:
                node.on_status(FaultStatus(step=k, alarm=False, y_desired=[0.0]))
        assert node.next_step == 6 and node.skipped == 1
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
