"""End-to-end runs of scripts/run.sh, as a user types them."""
import json
import os
import pathlib
import re
import signal
import subprocess
import time

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def run_sh(*args, timeout=300, check=True):
    proc = subprocess.run(['bash', str(ROOT / 'scripts' / 'run.sh'), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(f'run.sh {args} exited {proc.returncode}:\n{proc.stderr[-3000:]}')
    return proc


def test_4_1_2_1_nominal_goes_unbounded_after_about_230_processes(tmp_path):
    out = tmp_path / 'run'
    proc = run_sh('--scenario', 's4_1_2_1_consecutive_abrupt', '--processes', '--out', str(out))
    summary = json.loads((out / 'summary.json').read_text())
    assert 'bounded' in proc.stdout  # the printed table
    assert summary['bounded'] is False
    assert 220 <= summary['first_out_of_bounds_step'] <= 240  # text: "after time step 230"
    assert summary['first_alarm_step'] == 21  # first failure at T1 = 20
    # Lock-step: the plant applies its safe command only after command_loss_periods (10)
    # re-send timeouts (1 s each) without the command of a step, a 10 s silence of the
    # regulator; in a run whose commands all come there is none (README "Plant-side safety")
    assert summary['safe_steps'] == 0
    assert (out / 'bag' / 'metadata.yaml').is_file()
    assert {p.name for p in (out / 'logs').iterdir()} == {
        'plant.log', 'detector.log', 'regulator.log', 'recorder.log'}


def test_no_failure_tracks_exactly(tmp_path):
    out = tmp_path / 'run'
    run_sh('--scenario', 's4_1_0_no_failure', '--out', str(out), '--no-plots')
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['rms_error'] < 1e-6 and summary['bounded'] is True
    assert summary['first_alarm_step'] is None


def test_lockstep_is_bit_for_bit_the_same_in_and_across_processes(tmp_path):
    from fda_bringup.summary import run_arrays
    scenario = tmp_path / 'det.yaml'
    scenario.write_text('name: det\nsteps: 400\nseed: 11\nnoise: {std: 0.003}\n'
                        'regulator: {law: corrective, estimator: {steps_per_sample: 3}}\n'
                        'failures: [{T: 50, expression: "0.5*sin(y(k)*y(k-1))"}]\n')
    runs = {}
    for how in ('--in-process', '--processes'):
        out = tmp_path / how.strip('-')
        run_sh('--scenario', str(scenario), how, '--out', str(out), '--no-plots')
        runs[how] = run_arrays(out / 'bag')
    a, b = runs['--in-process'], runs['--processes']
    assert a['y'].shape == (401, 1)
    np.testing.assert_array_equal(a['y'], b['y'])
    np.testing.assert_array_equal(a['u'], b['u'])
    np.testing.assert_array_equal(a['metric'], b['metric'])
    np.testing.assert_array_equal(a['estimator_output'], b['estimator_output'])
    for arrays in (a, b):   # lock-step: u(k) acts on the fault status of k itself
        np.testing.assert_array_equal(arrays['status_step'], np.arange(400))
    # and the offline core gives the very same numbers
    from fda_bringup.scenario import load_scenario
    from fda_bringup.simulate import simulate
    offline = simulate(load_scenario(scenario))
    np.testing.assert_array_equal(offline['y'], a['y'])
    np.testing.assert_array_equal(offline['u'], a['u'])
    assert np.isfinite(offline['estimator_output'][-1, 0])
    # and the seed matters
    out = tmp_path / 'other-seed'
    run_sh('--scenario', str(scenario), '--seed', '12', '--out', str(out), '--no-plots')
    assert not np.array_equal(run_arrays(out / 'bag')['y'], a['y'])


def _plant_outputs(bag: pathlib.Path) -> int:
    from fda_bringup.bag import read_raw
    from fda_ros.topics import PLANT_OUTPUT
    if not list(bag.glob('*.mcap')):
        return 0
    try:
        messages = read_raw(bag)[0]
    except Exception:  # noqa: BLE001 - nothing complete in the file yet
        return 0
    return sum(topic.endswith(PLANT_OUTPUT) for topic, _, _ in messages)


def test_ctrl_c_stops_every_node_and_leaves_a_finalized_bag(tmp_path):
    out = tmp_path / 'run'
    scenario = tmp_path / 'long.yaml'
    scenario.write_text('name: long\nsteps: 100000\nmode: realtime\nfailures: []\n')
    proc = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'run.sh'), '--scenario',
                             str(scenario), '--processes', '--out', str(out), '--no-plots'],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        # let it record for a while: until the bag being written holds 100 plant outputs
        # (a fixed 3 s once the file appeared was not always enough for four nodes to start
        # on a loaded 2-core machine)
        deadline = time.monotonic() + 120
        while _plant_outputs(out / 'bag') < 100 and time.monotonic() < deadline:
            time.sleep(0.5)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    assert 'interrupted' in stderr
    assert (out / 'bag' / 'metadata.yaml').is_file()
    summary = json.loads((out / 'summary.json').read_text())
    assert 50 < summary['steps'] < 100000
    leftover = subprocess.run(['pgrep', '-f', str(out)], capture_output=True, text=True)
    assert leftover.stdout.strip() == '', 'nodes still running after Ctrl-C'


@pytest.mark.parametrize('content, field', [
    ("failures: [{T: 5, expression: \"__import__('os').system('touch /tmp/pwned')\"}]\n",
     'failures[0].expression'),
    ('steps: 0\n', 'steps'),
])
def test_bad_scenario_exit_2_one_line_no_traceback(tmp_path, content, field):
    scenario = tmp_path / 'bad.yaml'
    scenario.write_text(content)
    proc = run_sh('--scenario', str(scenario), '--out', str(tmp_path / 'r'), check=False)
    assert proc.returncode == 2
    errors = [line for line in proc.stderr.splitlines() if not line.startswith('[setup]')]
    assert len(errors) == 1 and errors[0].startswith(f'error: {scenario}: {field}: ')
    assert 'Traceback' not in proc.stderr


def test_default_run_is_6_2_1_1_with_every_node_its_own_process(tmp_path):
    out = tmp_path / 'run'
    run_sh('--processes', '--out', str(out))
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['scenario'] == 's6_2_1_1_anticipated_then_combined'
    assert [t[1] for t in summary['status_timeline']] == [
        'NOMINAL', 'UNANTICIPATED', 'ANTICIPATED', 'UNANTICIPATED']
    assert summary['safe_steps'] == 0   # lock-step, every command came (as in the 4.1.2.1 run)
    assert (out / 'logs' / 'diagnosis.log').exists()
    assert (out / 'plots' / 'status.png').exists()


def test_hardware_mode_bridge_driver_and_regulator_as_processes(tmp_path):
    # Chapter V's test bed: the bridge, the simulated driver and the regulator (with the
    # detector and the recorder) as separate processes in real time at 100 Hz, the load from
    # step 100 on so the short run sees the alarm and the accommodation
    from fda_bringup.bag import read_bag
    from fda_bringup.summary import run_arrays
    from fda_msgs.msg import PlantOutput
    out = tmp_path / 'run'
    scenario = tmp_path / 'exp2.yaml'
    text = (ROOT / 'scenarios' / 's5_2_constant_1200rpm.yaml').read_text()
    scenario.write_text(text.replace('T: 500', 'T: 100').replace('(k - 500)', '(k - 100)'))
    # a driver of another name, as a user's real one would be: --ros-params reaches both ends
    ros_params = tmp_path / 'rig.yaml'
    ros_params.write_text('motor_driver: {ros__parameters: {joint: spindle}}\n'
                          'motor_bridge: {ros__parameters: {joint: spindle}}\n')
    proc = run_sh('--scenario', str(scenario), '--hardware', '--processes', '--law', 'first',
                  '--steps', '400', '--ros-params', str(ros_params), '--out', str(out),
                  '--no-plots')
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['steps'] == 400 and summary['mode'] == 'realtime'
    assert summary['first_alarm_step'] is not None and summary['first_alarm_step'] > 100
    assert summary['estimator_start_step'] is not None
    assert summary['stopped_steps'] == 0
    assert summary['foreign_commands'] == 0
    logs = {p.name for p in (out / 'logs').iterdir()}
    assert logs >= {'motor_bridge.log', 'motor_driver.log', 'regulator.log'}
    # the bridge stopped the motor when it was stopped itself (Ctrl-C at the end of the run)
    assert 'stopped: 0 V sent to the driver' in (out / 'logs' / 'motor_bridge.log').read_text()
    # --cpu-affinity auto: the sample-to-command path on the highest CPU, the rest elsewhere
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) > 1:
        assert f'command path on CPU {cpus[-1]}' in proc.stdout
        for name in ('motor_bridge', 'motor_driver', 'regulator'):
            assert f'pinned to CPU {cpus[-1]}\n' in (out / 'logs' / f'{name}.log').read_text()
        assert f'pinned to CPU {",".join(map(str, cpus[:-1]))}\n' in (
            out / 'logs' / 'recorder.log').read_text()
    topics = read_bag(out / 'bag')
    for topic in ('plant/output', 'regulator/command', 'diagnosis/fault_status',
                  'joint_states', 'voltage_controller/commands'):
        assert len(topics.get(topic, [])) > 300, topic
    # Accommodated in real time: over the last 100 steps the speed is within a few rpm of
    # y_d, where nominal control (5.6) is 279 rpm off (lock-step, this file). Judged at the
    # end: (5.6)'s a = 1 lets an error shrink only 1 % per step, so a scheduler stall of the
    # driver longer than 30 periods (the bridge then sends 0 V, as it must) leaves a transient
    # for hundreds of steps. Seen here under a CPU hog: 5-6 rpm RMS over the last 100 steps and
    # 17-24 over the 300 after the load (lock-step: 5.6 and 20.8); with such a stall 30 and 127.
    arrays = run_arrays(out / 'bag')
    error = (arrays['y_desired'] - arrays['y'])[300:401, 0]
    assert np.isfinite(error).all()
    assert np.sqrt(np.mean(error ** 2)) < 60
    assert summary['rms_error_after_first_fault'] < 180    # nominal: 220
    # the bridge reports how each input was chosen, as the simulated plant does
    modes = [m.command_mode for _, m in topics['plant/output'] if m.step > 0]
    assert modes.count(PlantOutput.COMMANDED) > 300
    # The safe command: the bridge applies it only after stale sensor data (no sample for
    # stale_periods = 5 periods), a command loss (none for command_timeout_periods = 30) or a
    # non-finite command (README "Plant-side safety" and chapter V "Bridge"). A stale episode
    # ends with the next sample and a loss with the next command, and the bridge logs either
    # end with the step it resumed at. So: the summary's count is the bag's count of SAFE
    # samples, and it is 0 unless the bridge logged such an episode after the start (a
    # scheduler stall of the driver can cause one, see above; a regulator's NaN never may).
    first_copy = {}
    for _, m in topics['plant/output']:
        first_copy.setdefault(m.step, m)
    safe = [k for k, m in first_copy.items() if 0 < k <= 400 and m.command_mode ==
            PlantOutput.SAFE]
    if summary['recording_gaps'].get('plant/output', 0) == 0:
        assert summary['safe_steps'] == len(safe)
    else:
        assert summary['safe_steps'] >= len(safe)
    bridge_log = (out / 'logs' / 'motor_bridge.log').read_text()
    resumed = [int(a or b) for a, b in re.findall(
        r'resuming at step (\d+)|commands back at step (\d+)', bridge_log)]
    assert summary['safe_steps'] == 0 or any(j > 0 for j in resumed), (
        summary['safe_steps'], safe, bridge_log[-2000:])
    volts = np.array([m.data[0] for _, m in topics['voltage_controller/commands']])
    assert np.all(np.isfinite(volts)) and np.all(np.abs(volts) <= 120.0)
    speeds = [m.velocity[0] for _, m in topics['joint_states']]
    assert max(speeds) * 60 / (2 * np.pi) > 1000     # it got up to speed (rpm)
    assert {tuple(m.name) for _, m in topics['joint_states']} == {('spindle',)}


def test_hardware_mode_refuses_a_plant_without_a_bridge(tmp_path):
    proc = run_sh('--scenario', 's4_1_1_1_abrupt', '--hardware', '--out', str(tmp_path / 'r'),
                  check=False)
    assert proc.returncode == 2
    assert 'hardware.bridge' in proc.stderr and 'Traceback' not in proc.stderr


def test_inject_puts_a_relay_on_the_command_path_across_processes(tmp_path):
    # issue 18's acceptance, shortened: 3 % of the commands lost, the rest delayed 0-2 periods
    out = tmp_path / 'run'
    proc = run_sh('--scenario', 's4_1_1_1_abrupt', '--law', 'corrective', '--processes',
                  '--steps', '400', '--inject', 'regulator/command:drop=0.03,max_delay=2',
                  '--out', str(out), '--no-plots')
    # not a terminal: plain progress lines, the last with every step
    assert re.search(r'^\[run s4_1_1_1_abrupt\] 400/400 steps \(100 %\), \d+ s done$',
                     proc.stderr, re.M)
    summary = json.loads((out / 'summary.json').read_text())
    (injected,) = summary['inject']
    assert injected['topic'] == 'regulator/command' and injected['drop'] == 0.03
    counts = injected['counts']
    # every step's command got through at least once. A machine stall longer than the plant's
    # re-send timeout (60 ms here) while a command waits in the relay has the regulator answer
    # the re-sent sample too, and that copy is forwarded as well (the plant ignores it as
    # stale): forwarded is then above 400 (seen once: 439, with 17 dropped)
    assert counts['dropped'] > 0 and counts['forwarded'] >= 400
    assert counts['forwarded'] + counts['dropped'] <= counts['received']
    assert summary['bounded'] is True and summary['steps'] == 400
    assert (out / 'logs' / 'relay_regulator_command.log').is_file()


def test_inject_in_real_time_across_processes_counts_each_lost_command_as_a_miss(tmp_path):
    out = tmp_path / 'run'
    run_sh('--scenario', 's4_1_1_1_abrupt', '--law', 'corrective', '--processes', '--mode',
           'realtime', '--steps', '400', '--inject', 'regulator/command:drop=0.05,seed=2',
           '--out', str(out), '--no-plots')
    summary = json.loads((out / 'summary.json').read_text())
    counts = summary['inject'][0]['counts']
    assert summary['steps'] == 400 and counts['dropped'] > 5
    assert summary['deadline_misses'] >= counts['dropped']   # no re-sends in real time


def test_a_bad_inject_option_is_one_line_and_exit_2(tmp_path):
    proc = run_sh('--scenario', 's4_1_1_1_abrupt', '--inject', 'regulator/command:drop=2',
                  '--out', str(tmp_path / 'run'), check=False)
    assert proc.returncode == 2
    errors = [line for line in proc.stderr.splitlines() if not line.startswith('[setup]')]
    assert errors == ['error: --inject regulator/command:drop=2: inject.drop: a probability: '
                      'must be <= 1, got 2.0']
    assert not (tmp_path / 'run').exists()


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.mark.parametrize('how', ['--in-process', '--processes'])
def test_foxglove_serves_every_fda_topic_of_a_running_graph(tmp_path, how):
    # issue 18, point 2: a client of the Foxglove protocol, connected while a real-time run
    # goes on, sees every fda topic advertised and decodes plant/output with k increasing
    pytest.importorskip('websockets')
    from fda_msgs.msg import PlantOutput
    from fda_ros.topics import TYPES
    from foxglove_client import Client
    from rclpy.serialization import deserialize_message
    port = _free_port()
    out = tmp_path / 'run'
    proc = subprocess.Popen(
        ['bash', str(ROOT / 'scripts' / 'run.sh'), '--scenario', 's4_1_1_1_abrupt', how,
         '--mode', 'realtime', '--steps', '500', '--foxglove', str(port), '--out', str(out),
         '--no-plots'], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        client = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            client = Client(f'ws://127.0.0.1:{port}', '/plant/output', count=50)
            client.start()
            client.join(30)
            if client.error is None and len(client.frames) >= 50:
                break
            time.sleep(0.2)       # the server was not up yet: connect again
        output = proc.communicate(timeout=120)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output[-3000:]
    assert f'live view: ws://127.0.0.1:{port}' in output
    assert client is not None and client.error is None and len(client.frames) >= 50, output
    advertised = {c['topic']: c for c in client.channels}
    for topic, msgtype in TYPES.items():
        assert advertised['/' + topic]['schemaName'] == msgtype
        assert advertised['/' + topic]['encoding'] == 'cdr'
    k = [deserialize_message(payload, PlantOutput).step for _, _, payload in client.frames]
    # in order; y(0) may come more than once (re-sent until the first command is in)
    assert k == sorted(k) and len(set(k)) >= 40 and k[-1] > k[0]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['steps'] == 500
