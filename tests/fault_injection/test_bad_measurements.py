"""Bad measurements (NaN, +-inf, far outside the sensor's range; 1 step and 50 steps) and a
diverging estimator.

Required: the detector flags a sensor fault, not a plant failure; the regulator holds a safe
command and its estimator never sees the bad samples (weights stay finite); the loop resumes
when the measurements return; no NaN or inf ever leaves the regulator as a command. A diverged
estimator restarts on its recent window, reporting each restart; one that diverges again after
its last restart (``regulator.supervisor.max_restarts``) hands the plant back to the nominal
controller and says so.
"""
from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
from fda_bringup.scenario import parse_scenario
from fda_bringup.simulate import simulate
from fda_core.codes import (MEASUREMENT_NON_FINITE, MEASUREMENT_OK, MEASUREMENT_OUT_OF_RANGE,
                            SOURCE_NOMINAL, SOURCE_REGULATOR)
from fda_diagnosis.detectors import TrackingMseDetector
from fda_regulator.regulator import Regulator

# Case 1 (4.1) with an abrupt failure at 50 and the first law (3.30): from the alarm on the
# on-line estimator is trained every step, so bad samples after it would reach its weights.
BASE = '''name: bad_measurements
steps: 400
failures: [{T: 50, expression: '0.5*sin(y(k)*y(k-1))'}]
regulator: {law: first, estimator: {learning_rate: 0.1, steps_per_sample: 5}}
plant: {output_range: [-5.0, 5.0]}
'''
FAULTS = [  # (name, kind, value, duration)
    ('NaN', 'nan', None, 1), ('NaN', 'nan', None, 50),
    ('+inf', 'inf', None, 1), ('+inf', 'inf', None, 50),
    ('-inf', '-inf', None, 1), ('-inf', '-inf', None, 50),
    ('1e9 (out of range)', 'value', 1e9, 1), ('1e9 (out of range)', 'value', 1e9, 50),
    ('-40 (out of range)', 'value', -40.0, 50),
]
START = 150


def _scenario(kind, value, duration, start=START, extra=''):
    fault = f'{{step: {start}, duration: {duration}, kind: {kind}'
    fault += f', value: {value}}}' if value is not None else '}'
    return parse_scenario(BASE + f'sensor_faults: [{fault}]\n' + extra)


def _rms(out, lo, hi):
    e = out['y'][lo:hi, 0] - out['y_desired'][lo:hi, 0]
    return float(np.sqrt(np.mean(e * e)))


def test_detector_flags_a_sensor_fault_not_a_plant_failure():
    det = TrackingMseDetector(window=3, threshold=0.5, output_range=(-5.0, 5.0))
    for k in range(5):
        d = det.update(k, [0.1], [0.1])
        assert d.measurement == MEASUREMENT_OK and not d.alarm
    for k, y, kind in [(5, math.nan, MEASUREMENT_NON_FINITE),
                       (6, math.inf, MEASUREMENT_NON_FINITE),
                       (7, -math.inf, MEASUREMENT_NON_FINITE),
                       (8, 1e9, MEASUREMENT_OUT_OF_RANGE)]:
        d = det.update(k, [y], [0.1])
        assert d.sensor_fault and d.measurement == kind
        assert not d.alarm and d.metric == 0.0        # the last good decision, held
    d = det.update(9, [0.1], [0.1])
    assert not d.sensor_fault and d.sensor_fault_steps == 4 and d.metric == 0.0
    # the window kept only good samples: a real failure afterwards is still caught
    for k in range(10, 13):
        d = det.update(k, [2.0], [0.1])
    assert d.alarm and not d.sensor_fault


@pytest.mark.parametrize('duration', [1, 50])
def test_regulator_holds_and_never_trains_on_bad_samples(duration, fault_ledger):
    scenario = _scenario('nan', None, duration)
    regulator = Regulator(scenario.regulator_setup)
    out = simulate(parse_scenario(BASE))   # the same run without the sensor fault
    weights_before = None
    nan_out = 0
    for k in range(START + duration + 10):
        y = out['y'][k] if not START <= k < START + duration else np.array([math.nan])
        if START <= k < START + duration and weights_before is None:
            weights_before = [w.copy() for w in regulator.estimators[0].weights]
        d = regulator.decide(k, y, k > 50)
        nan_out += int(not np.all(np.isfinite(d.u)))
        if START <= k < START + duration:
            assert d.sensor_fault and d.law == 'hold'
            np.testing.assert_array_equal(d.u, regulator.history.u[1])   # the last command
    net = regulator.estimators[0]
    trained_again = any(not np.array_equal(a, b) for a, b in zip(weights_before, net.weights))
    survived = nan_out == 0 and net.finite() and trained_again
    fault_ledger.record(f'regulator core: NaN y for {duration} step(s)', survived=survived,
                        nan_to_actuator=nan_out,
                        detail=f'held {regulator.sensor_fault_steps} steps, weights finite, '
                        f'training resumed {trained_again}')
    assert nan_out == 0 and net.finite()
    assert regulator.sensor_fault_steps == duration
    assert trained_again   # after the fault, once a clean pattern exists


def test_estimator_never_sees_the_bad_samples():
    # train-step count: the estimator is trained on exactly the steps with a clean pattern
    scenario = _scenario('inf', None, 50)
    regulator = Regulator(scenario.regulator_setup)
    calls = []
    out = simulate(parse_scenario(BASE))
    for k in range(260):
        if regulator.estimators is not None and not calls:
            net = regulator.estimators[0]
            train = net.train

            def spy(x, target, train=train):
                assert np.all(np.isfinite(x)) and np.all(np.isfinite(target))
                calls.append(regulator.step)
                return train(x, target)
            net.train = spy
        y = out['y'][k] if not START <= k < START + 50 else np.array([math.inf])
        regulator.decide(k, y, k > 50)
    trained = set(calls)
    assert not trained & set(range(START, START + 50 + regulator.depth - 1))
    assert START + 50 + regulator.depth in trained


@pytest.mark.parametrize('name, kind, value, duration', FAULTS,
                         ids=[f'{f[0]} {f[3]} steps' for f in FAULTS])
def test_offline_loop_survives_bad_measurements(fault_ledger, name, kind, value, duration):
    out = simulate(_scenario(kind, value, duration))
    clean = simulate(parse_scenario(BASE))
    flagged = np.flatnonzero(out['sensor_fault'])
    nan_u = int(np.count_nonzero(~np.isfinite(out['u'])))
    # the loop resumes: tracking over the last 100 steps as good as without the fault
    rms, rms_clean = _rms(out, 300, 401), _rms(clean, 300, 401)
    survived = (nan_u == 0 and list(flagged) == list(range(START, START + duration))
                and rms < 1.5 * rms_clean + 1e-3)
    fault_ledger.record(f'y = {name} for {duration} step(s) (offline core)', survived=survived,
                        nan_to_actuator=nan_u,
                        detail=f'flagged {flagged.size}, rms after {rms:.3g} '
                        f'(without the fault {rms_clean:.3g})')
    assert nan_u == 0
    assert list(flagged) == list(range(START, START + duration))
    assert out['first_alarm_step'] == clean['first_alarm_step']  # a sensor fault is no alarm
    assert np.all(out['held'][START:START + duration])
    assert rms < 1.5 * rms_clean + 1e-3


@pytest.mark.parametrize('detector', ['tracking_mse', 'residual_mse'])
def test_sensor_fault_of_a_healthy_plant_raises_no_alarm(detector, fault_ledger):
    s = parse_scenario(f'steps: 300\nfailures: []\nplant: {{output_range: [-5, 5]}}\n'
                       f'detector: {{type: {detector}}}\n'
                       'sensor_faults: [{step: 60, duration: 1, kind: nan}, '
                       '{step: 150, duration: 50, kind: value, value: 99.0}]\n')
    out = simulate(s)
    first = out['first_alarm_step']
    # never during a sensor fault; after 50 steps of a held (open-loop) command the plant has
    # drifted off y_d, which (3.57) rightly sees as tracking error once y is measured again;
    # the residual (6.1) of a healthy plant stays quiet throughout
    ok = (first == -1 if detector == 'residual_mse' else first == -1 or first >= 200)
    fault_ledger.record(f'sensor faults of a healthy plant ({detector})',
                        survived=ok and np.all(np.isfinite(out['u'])),
                        nan_to_actuator=int(np.count_nonzero(~np.isfinite(out['u']))),
                        detail=f'first alarm {first}, flagged {int(out["sensor_fault"].sum())}')
    assert ok, first
    assert out['sensor_fault'].sum() == 51 and np.all(np.isfinite(out['u']))
    assert not np.any(out['alarm'][60:61]) and not np.any(out['alarm'][150:200])


# -- estimator divergence --------------------------------------------------------------------

# a learning rate that overflows the weights on the first training step
DIVERGING = BASE.replace('learning_rate: 0.1', 'learning_rate: 1.0e300')


@pytest.mark.filterwarnings('ignore::RuntimeWarning')  # the overflow is the point
@pytest.mark.parametrize('extra, reason', [
    ('', 'not finite'),
    ('regulator: {law: first, estimator: {learning_rate: 30.0, divergence_steps: 3}}\n'
     'plant: {u_limits: [-3.0, 3.0]}\n', 'beyond the actuator limits'),
], ids=['non-finite weights', 'u beyond the limits'])
def test_diverging_estimator_falls_back_to_the_nominal_controller(fault_ledger, extra, reason):
    text = DIVERGING if not extra else BASE.split('regulator:')[0] + extra
    text = text.replace('steps_per_sample: 5}', 'steps_per_sample: 5}, '
                        'supervisor: {max_restarts: 3}').replace(
        'divergence_steps: 3}', 'divergence_steps: 3}, supervisor: {max_restarts: 3}')
    scenario = parse_scenario(text)
    regulator = Regulator(scenario.regulator_setup)
    clean = simulate(parse_scenario(BASE))
    from fda_plant.build import make_plant
    from fda_plant.loop import PlantLoop
    loop = PlantLoop(make_plant(scenario.plant_setup), steps=scenario.run.steps, realtime=False)
    sample, decisions = loop.last_sample, []
    for k in range(scenario.run.steps):
        d = regulator.decide(k, sample.y, k >= (clean['first_alarm_step'] if not extra else 5))
        decisions.append(d)
        sample = loop.on_command(k, d.u)
    nan_u = sum(int(not np.all(np.isfinite(d.u))) for d in decisions)
    fallback = [d.step for d in decisions if d.estimator_fallback]
    survived = bool(fallback) and nan_u == 0 and reason in regulator.fallback_reason
    fault_ledger.record(f'estimator divergence ({reason})', survived=survived,
                        nan_to_actuator=nan_u, detail=regulator.fallback_reason[:80])
    assert nan_u == 0
    assert fallback and reason in regulator.fallback_reason
    # the estimator restarted on its window first, each restart reported with its reason: at
    # a rate of 1e300 the fresh fit on the window overflows too, which ends the restarts at
    # once; beyond the limits it restarts until none is left (3 here)
    restarts = [d.estimator_restarts for d in decisions]
    assert restarts == sorted(restarts) and restarts[-1] == (3 if extra else 1)
    assert reason in decisions[-1].restart_reason
    assert all(d.estimator_restarts == restarts[-1] for d in decisions if d.step >= fallback[0])
    after = [d for d in decisions if d.step > fallback[0]]
    assert after and all(d.source == SOURCE_NOMINAL and d.law == 'nominal' for d in after)
    if extra:  # it drove the plant until its u(k) stayed beyond the limits
        assert any(d.source == SOURCE_REGULATOR for d in decisions[:fallback[0]])
    assert regulator.emergency_reason   # latched, shown as ERROR on /diagnostics
    assert decisions[-1].estimator_fallback and decisions[-1].fallback_reason


# -- the real nodes, in one executor ----------------------------------------------------------

def _spin_graph(tmp_path, text: str) -> dict:
    """Detector, regulator and plant nodes spun in-process with a probe that records every
    message of the loop and /diagnostics; returns them by topic."""
    rclpy = pytest.importorskip('rclpy')
    from diagnostic_msgs.msg import DiagnosticArray
    from fda_diagnosis.detector_node import DetectorNode
    from fda_msgs.msg import ControlCommand, FaultStatus, PlantOutput, RegulatorState
    from fda_plant.plant_node import PlantNode
    from fda_regulator.regulator_node import RegulatorNode
    from fda_ros.executor import make_executor
    from fda_ros.qos import RELIABLE
    from rclpy.node import Node
    scenario = tmp_path / 'graph.yaml'
    scenario.write_text(text)
    rclpy.init(args=['--ros-args', '-p', f'scenario:={scenario}', '-p', 'linger:=0.0',
                     '-p', 'expected_subscribers:=3'])
    nodes, got = [], {}
    try:
        nodes = [DetectorNode(), RegulatorNode(), PlantNode(), Node('probe')]
        probe, plant = nodes[-1], nodes[2]
        for topic, cls in (('plant/output', PlantOutput), ('regulator/command', ControlCommand),
                           ('regulator/state', RegulatorState),
                           ('diagnosis/fault_status', FaultStatus),
                           ('diagnostics', DiagnosticArray)):
            got[topic] = []
            probe.create_subscription(cls, topic, got[topic].append, RELIABLE)
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        while not plant.finished:   # lock-step: the plant finishes once every step is done
            executor.spin_once(timeout_sec=0.1)
        for _ in range(20):         # the last messages reach the probe
            executor.spin_once(timeout_sec=0.05)
        got['regulator_core'] = nodes[1].regulator
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return got


def _by_step(msgs) -> dict:
    out = {}
    for m in msgs:
        out.setdefault(m.step, m)
    return out


def test_graph_flags_sensor_faults_holds_and_resumes(tmp_path, fault_ledger):
    faults = [(120, 1, 'nan'), (150, 50, 'inf'), (250, 1, 'value')]
    text = BASE + 'sensor_faults: [{step: 120, duration: 1, kind: nan}, ' \
        '{step: 150, duration: 50, kind: inf}, {step: 250, duration: 1, kind: value, ' \
        'value: -1.0e9}]\n'
    got = _spin_graph(tmp_path, text)
    outputs, commands = _by_step(got['plant/output']), _by_step(got['regulator/command'])
    statuses, states = _by_step(got['diagnosis/fault_status']), _by_step(got['regulator/state'])
    bad = sorted(k for start, n, _ in faults for k in range(start, start + n))
    nan_applied = sum(int(not np.all(np.isfinite(m.u_applied))) for m in outputs.values())
    nan_commands = sum(int(not np.all(np.isfinite(m.u))) for m in commands.values())
    flagged = sorted(k for k, m in statuses.items() if m.sensor_fault)
    held = sorted(k for k, m in states.items() if m.sensor_fault)
    offline = simulate(parse_scenario(text))
    y = np.array([list(outputs[k].y) for k in range(401)])
    u = np.array([list(commands[k].u) for k in range(400)])
    levels = {(s.name, s.level, s.message) for a in got['diagnostics'] for s in a.status}
    from diagnostic_msgs.msg import DiagnosticStatus
    regulator_warned = any('regulator' in n and lv == DiagnosticStatus.WARN
                           and 'sensor fault' in msg for n, lv, msg in levels)
    survived = (flagged == bad and held == bad and nan_applied == 0 and nan_commands == 0
                and regulator_warned)
    for start, n, kind in faults:
        fault_ledger.record(f'graph: y = {kind} for {n} step(s) at {start}', survived=survived,
                            nan_to_actuator=nan_applied,
                            detail=f'flagged {len([k for k in flagged if start <= k < start + n])}'
                            f'/{n}, held {len([k for k in held if start <= k < start + n])}, '
                            f'non-finite commands {nan_commands}')
    assert nan_applied == 0 and nan_commands == 0
    assert flagged == bad and held == bad
    assert statuses[150].measurement == statuses[150].MEASUREMENT_NON_FINITE
    assert statuses[250].measurement == statuses[250].MEASUREMENT_OUT_OF_RANGE
    assert statuses[199].sensor_fault_steps == 51
    assert statuses[200].first_alarm_step == offline['first_alarm_step']  # no new alarm
    for k in bad:   # the last command, held
        assert list(commands[k].u) == list(commands[k - 1].u) and commands[k].law == 'hold'
    assert regulator_warned, levels
    # the graph is the offline core step for step (NaN where the sensor gave NaN)
    np.testing.assert_array_equal(y, offline['y'])
    np.testing.assert_array_equal(u, offline['u'])
    # and the loop resumed: the estimator trains again, tracking as before
    assert _rms(offline, 300, 401) < 1.5 * _rms(simulate(parse_scenario(BASE)), 300, 401)


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
def test_graph_reports_the_estimator_fallback_as_error(tmp_path, fault_ledger):
    from diagnostic_msgs.msg import DiagnosticStatus
    got = _spin_graph(tmp_path, DIVERGING.replace('steps: 400', 'steps: 120'))
    states = _by_step(got['regulator/state'])
    commands = _by_step(got['regulator/command'])
    fallback = sorted(k for k, m in states.items() if m.estimator_fallback)
    nan_commands = sum(int(not np.all(np.isfinite(m.u))) for m in commands.values())
    errors = [s for a in got['diagnostics'] for s in a.status
              if 'regulator' in s.name and s.level == DiagnosticStatus.ERROR]
    values = dict((kv.key, kv.value) for kv in errors[-1].values) if errors else {}
    survived = bool(fallback) and bool(errors) and nan_commands == 0
    fault_ledger.record('graph: estimator divergence (learning rate 1e300)', survived=survived,
                        nan_to_actuator=nan_commands,
                        detail=(errors[-1].message[:90] if errors else 'no ERROR'))
    assert nan_commands == 0
    assert fallback and fallback == list(range(fallback[0], 120))
    assert all(commands[k].source == SOURCE_NOMINAL for k in fallback)
    assert 'not finite' in states[119].fallback_reason
    # a restart came first (its fresh fit on the window overflowed too), on the state topic
    assert states[119].estimator_restarts == 1 and 'not finite' in states[119].restart_reason
    assert errors and 'nominal controller since' in errors[-1].message
    assert values['estimator_fallback_step'] == str(fallback[0])


def test_motor_speed_sensor_fault_chapter_v(fault_ledger):
    # the dc_motor plant of chapter V under the corrective law: a dead speed sensor (NaN for
    # 50 samples after the brake load) is held over, not read as a bigger load
    import yaml
    raw = yaml.safe_load((pathlib.Path(__file__).resolve().parents[2] / 'scenarios'
                          / 's5_1_sinusoid.yaml').read_text())
    raw.update(steps=1500, mode='lockstep')
    raw['regulator']['law'] = 'corrective'
    raw['plant']['output_range'] = [-5000.0, 5000.0]
    clean = simulate(parse_scenario(yaml.safe_dump(raw)))
    raw['sensor_faults'] = [{'step': 800, 'duration': 50, 'kind': 'nan'}]
    out = simulate(parse_scenario(yaml.safe_dump(raw)))
    nan_u = int(np.count_nonzero(~np.isfinite(out['u'])))
    flagged = np.flatnonzero(out['sensor_fault'])
    # the motor's loop takes about 4 s (400 samples) to recover from half a second open loop
    rms, rms_clean = _rms(out, 1300, 1501), _rms(clean, 1300, 1501)
    ok = nan_u == 0 and list(flagged) == list(range(800, 850)) and rms < 1.5 * rms_clean + 5
    fault_ledger.record('dc motor: speed sensor NaN for 50 steps', survived=ok,
                        nan_to_actuator=nan_u,
                        detail=f'flagged {flagged.size}, rms after {rms:.3g} rpm '
                        f'(without the fault {rms_clean:.3g})')
    assert nan_u == 0 and list(flagged) == list(range(800, 850))
    assert rms < 1.5 * rms_clean + 5
