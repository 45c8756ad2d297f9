"""Fuzz (hypothesis) of the file parsers and of every node's message handlers, on a bounded
budget so that it runs in CI.

Parsers (scenario, bank, params, node params, NN model, expressions): any input gives a value
or the package's own error (an FdaError naming the file), never another exception. Message
handlers (plant, detector, diagnosis, regulator, recorder, motor bridge and driver): random and
extreme field values (NaN, inf, huge, steps far off, arrays of the wrong length) never raise,
and no non-finite command ever leaves the regulator or reaches an actuator.
"""
from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
import yaml
from fda_bringup.scenario import DEFAULTS, parse_scenario
from fda_core.bank import BANK_DEFAULTS, load_bank
from fda_core.errors import FdaError
from fda_core.expr import FUNCTIONS, compile_expression
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = pathlib.Path(__file__).resolve().parents[2]
FUZZ = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
SOME = settings(FUZZ, max_examples=80)

EXPRESSIONS = ['0.5*sin(y(k)*y(k-1))', 'y(k)**2', '1/y(k)', 'log(y(k))', 'k', '10**10**10',
               "__import__('os')", 'y.__class__', 'y(k-1001)', 'u(k)', 'y2(k)', '', '1e400']
FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, -0.0, 1e308, -1e308, 5e-324, 1e-5, 0.5, -1.0, 1e6])
SCALARS = (st.none() | st.booleans() | st.integers(-2 ** 70, 2 ** 70) | FLOATS
           | st.text(max_size=12) | st.sampled_from(EXPRESSIONS))


def siso_bank(path):
    """The bank file reader as a SISO run's diagnosis calls it."""
    return load_bank(path, n_outputs=1, n_inputs=1,
                     default_threshold=BANK_DEFAULTS['threshold'])


def _field_names(mapping, prefix='') -> list:
    names = []
    for key, value in mapping.items():
        names.append(prefix + key)
        if isinstance(value, dict):
            names += _field_names(value, f'{prefix}{key}.')
    return names


FIELDS = _field_names(DEFAULTS)
KEYS = st.sampled_from(sorted({f.split('.')[-1] for f in FIELDS})) | st.text(max_size=6)
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(KEYS, inner, max_size=4), max_leaves=16)


def _dump(data) -> str:
    return yaml.safe_dump(data, sort_keys=False)


def _parse(text: str, path: str = '<fuzz>'):
    try:
        return parse_scenario(text, path=path)
    except FdaError as err:
        assert path in str(err)
        return None


@FUZZ
@given(st.dictionaries(st.sampled_from(sorted(DEFAULTS)) | st.text(max_size=6), VALUES,
                       max_size=6))
def test_random_scenarios_parse_or_fail_cleanly(data):
    _parse(_dump(data))


SHIPPED = sorted((ROOT / 'scenarios').glob('s*.yaml'))


def _set(raw: dict, dotted: str, value) -> None:
    node = raw
    for part in dotted.split('.')[:-1]:
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    node[dotted.split('.')[-1]] = value


@FUZZ
@given(st.sampled_from(SHIPPED), st.lists(st.tuples(st.sampled_from(FIELDS), VALUES),
                                          min_size=1, max_size=3))
def test_mutated_shipped_scenarios_parse_or_fail_cleanly(path, changes):
    raw = yaml.safe_load(path.read_text())
    for dotted, value in changes:
        if dotted == 'steps' and isinstance(value, int) and value > 5000:
            value = 5000   # a long run is valid, only slow: the budget is bounded
        _set(raw, dotted, value)
    scenario = _parse(_dump(raw), path=str(path))
    if scenario is not None and scenario.run.steps <= 5000:
        from fda_bringup.run import preflight  # NN model and bank files, every node's core
        try:
            preflight(scenario)
        except FdaError as err:
            assert str(path) in str(err)


BANK_ITEM = st.fixed_dictionaries({}, optional={
    'name': SCALARS, 'signature': SCALARS, 'signature_model': SCALARS, 'threshold': SCALARS,
    'action': st.sampled_from(['compensate', 'controller', 'x']) | SCALARS,
    'action_controller': SCALARS, 'extra': SCALARS})


@FUZZ
@given(st.one_of(st.dictionaries(st.sampled_from(['bank', 'description', 'x']),
                                 st.lists(BANK_ITEM, max_size=4) | VALUES, max_size=3),
                 VALUES))
def test_random_banks_load_or_fail_cleanly(tmp_path_factory, data):
    path = tmp_path_factory.mktemp('bank') / 'bank.yaml'
    path.write_text(_dump(data))
    try:
        siso_bank(path)
    except FdaError as err:
        assert str(path) in str(err)


@FUZZ
@given(st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_random_bytes_are_refused_by_every_file_reader(tmp_path_factory, content):
    from fda_bringup.scenario import load_params_file as read_params
    from fda_bringup.scenario import load_scenario
    from fda_core.nn_models import load_model
    from fda_ros.parameters import read_params_file
    path = tmp_path_factory.mktemp('bytes') / 'file.yaml'
    path.write_bytes(content)
    for reader in (load_scenario, siso_bank, read_params, read_params_file, load_model):
        try:
            reader(str(path) if reader in (read_params_file, load_model) else path)
        except FdaError as err:
            assert str(path) in str(err), (reader, err)


MODEL = ROOT / 'ros_ws' / 'src' / 'fda_core' / 'fda_core' / 'networks' / \
    'case3_nominal_model.json'


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(['format', 'version', 'name', 'kind', 'layers',
                                           'activation', 'inputs', 'outputs', 'input_min',
                                           'input_max', 'output_min', 'output_max', 'weights',
                                           'biases', 'training', 'extra']),
                          VALUES | st.just('DROP')), min_size=1, max_size=3))
def test_mutated_model_files_load_or_fail_cleanly(changes):
    import json

    from fda_core.nn_models import model_from_dict
    data = json.loads(MODEL.read_text())
    for key, value in changes:
        if value == 'DROP':
            data.pop(key, None)
        else:
            data[key] = value
    try:
        model = model_from_dict(data, source='fuzz.json')
    except FdaError as err:
        assert 'fuzz.json' in str(err)
        return
    assert np.all(np.isfinite(model.predict(np.zeros(model.n_inputs))))


ATOMS = st.sampled_from(['k', 'pi', 'e', 'y(k)', 'y(k-1)', 'y(k-3)', 'u(k)', 'u(k-1)', 'y2(k)',
                         'foo', '__import__', 'y.__class__', '0', '1', '2.5', '1e308', '1e400',
                         '10**10', '(', ')', 'lambda', '[1]', '"s"', 'k-2000'])


def _expressions():
    def combine(inner):
        binary = st.tuples(inner, st.sampled_from(['+', '-', '*', '/', '**', '%', '<', '>=']),
                           inner).map(lambda t: f'({t[0]}{t[1]}{t[2]})')
        call = st.tuples(st.sampled_from(sorted(FUNCTIONS) + ['y', 'open']),
                         st.lists(inner, max_size=3)).map(
            lambda t: f'{t[0]}({", ".join(t[1])})')
        cond = st.tuples(inner, inner, inner).map(lambda t: f'({t[0]} if {t[1]} else {t[2]})')
        return binary | call | cond | inner.map(lambda a: f'-{a}')
    return st.recursive(ATOMS, combine, max_leaves=12)


@settings(FUZZ, max_examples=500)
@given(_expressions(), st.lists(FLOATS, min_size=8, max_size=8), st.integers(0, 10 ** 7))
def test_expressions_compile_and_evaluate_or_fail_cleanly(source, samples, k):
    from fda_core.errors import ExpressionError
    try:
        expr = compile_expression(source)
    except ExpressionError:
        return

    def sample(kind, channel, lag):
        return samples[(lag + channel + (kind == 'u')) % len(samples)]
    try:
        value = expr(k, sample)
    except ExpressionError:
        return
    assert isinstance(value, float)


# -- the nodes' message handlers ---------------------------------------------------------------

MM = (ROOT / 'scenarios' / 's6_2_1_1_anticipated_then_combined.yaml').read_text()


@pytest.fixture(scope='module')
def nodes(tmp_path_factory):
    """Every node of the graph (and the motor bridge and driver) in one process, their
    publishers recording what they send; no executor: the tests call the handlers."""
    rclpy = pytest.importorskip('rclpy')
    from fda_bringup.recorder_node import RecorderNode
    from fda_diagnosis.detector_node import DetectorNode
    from fda_diagnosis.diagnosis_node import DiagnosisNode
    from fda_plant.bridge_node import BridgeNode
    from fda_plant.motor_driver_node import MotorDriverNode
    from fda_plant.plant_node import PlantNode
    from fda_regulator.regulator_node import RegulatorNode
    folder = tmp_path_factory.mktemp('fuzz_nodes')
    (folder / 'banks').mkdir()
    (folder / 'banks' / 'case1_6_3.yaml').write_text(
        (ROOT / 'scenarios' / 'banks' / 'case1_6_3.yaml').read_text())
    mm = folder / 'mm.yaml'   # chapter VI: the regulator also takes the diagnosis
    mm.write_text(MM.replace('steps: 800', 'steps: 60').replace('law: first', 'law: first')
                  + 'sensor_faults: []\n')
    one = folder / 'one.yaml'
    one.write_text('steps: 60\nregulator: {law: corrective}\n'
                   'failures: [{T: 5, expression: "0.5*sin(y(k)*y(k-1))"}]\n')
    params = folder / 'params.yaml'
    params.write_text(yaml.safe_dump({
        'plant': {'ros__parameters': {'scenario': str(one), 'expected_subscribers': 0}},
        'detector': {'ros__parameters': {'scenario': str(one)}},
        'diagnosis': {'ros__parameters': {'scenario': str(mm)}},
        'regulator': {'ros__parameters': {'scenario': str(mm)}},
        'recorder': {'ros__parameters': {'bag': str(folder / 'bag'), 'steps': 60,
                                         'topics': ['plant/output', 'diagnosis/fault_status'],
                                         'scenario': str(one)}},
    }))
    rclpy.init(args=['--ros-args', '--params-file', str(params)])
    made = {}
    try:
        for name, factory in (('plant', PlantNode), ('detector', DetectorNode),
                              ('diagnosis', DiagnosisNode), ('regulator', RegulatorNode),
                              ('recorder', RecorderNode), ('bridge', BridgeNode),
                              ('driver', MotorDriverNode)):
            made[name] = factory()
        sent = {}
        for name, attr in (('regulator', 'command_pub'), ('detector', 'status_pub'),
                           ('diagnosis', 'status_pub'), ('plant', 'output_pub'),
                           ('bridge', 'driver_pub'), ('driver', 'state_pub')):
            pub = getattr(made[name], attr)
            sent[name] = []
            pub.publish = (lambda log: lambda msg: log.append(_copy(msg)))(sent[name])
        made['sent'] = sent
        plant = made['plant']   # started, as on_poll starts it once its subscribers listen
        plant._started, plant._last_progress = True, plant.get_clock().now()
        plant.publish(plant.loop.last_sample)
        yield made
    finally:
        for name, node in made.items():
            if name != 'sent':
                getattr(node, 'close', lambda: None)()
                node.destroy_node()
        rclpy.try_shutdown()


def _copy(msg):
    from rclpy.serialization import deserialize_message, serialize_message
    return deserialize_message(serialize_message(msg), type(msg))


def _finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


# Arrays of any length and value; half of them of the one sample the plant sends (a finite
# u(k-1) for most), so that the handlers get past their shape checks into the cores.
ARRAYS = st.lists(FLOATS, min_size=1, max_size=1) | st.lists(FLOATS, max_size=3)
INPUTS = st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=1) | ARRAYS
# a step at, near (an offset in -3..3 from the node's next step) or far from where the node is
OFFSETS = st.just(0) | st.integers(-3, 3) | st.just(2 ** 64 - 1) | st.integers(4, 2 ** 64 - 1)


def _step(next_step: int, offset: int) -> int:
    return offset if offset > 3 else max(0, next_step + offset)


# Everything is drawn up front: the nodes keep state from example to example, and hypothesis
# needs the draws not to depend on it.
OUTPUTS = st.tuples(st.just('output'), OFFSETS, ARRAYS, INPUTS, st.booleans())
STATUSES = st.tuples(st.just('status'), OFFSETS, st.booleans(), st.integers(-1, 100), FLOATS,
                     ARRAYS, st.integers(0, 255), st.booleans())
DIAGNOSES = st.tuples(st.just('diagnosis'), OFFSETS, st.integers(0, 255),
                      st.sampled_from(['', 'post_failure_1', 'nope']), ARRAYS)


@settings(FUZZ, max_examples=300)
@given(st.lists(OUTPUTS | STATUSES | DIAGNOSES, min_size=1, max_size=40))
def test_regulator_handlers_never_raise_nor_send_non_finite_commands(nodes, messages):
    from fda_msgs.msg import DiagnosisStatus, FaultStatus, PlantOutput
    node, sent = nodes['regulator'], nodes['sent']['regulator']
    for which, offset, *fields in messages:
        step = _step(node.next_step, offset)
        if which == 'output':
            y, u, final = fields
            node.on_output(PlantOutput(step=step, y=y, u_applied=u, final=final))
        elif which == 'status':
            alarm, first, metric, yd, measurement, sensor = fields
            node.on_status(FaultStatus(step=step, alarm=alarm, first_alarm_step=first,
                                       metric=metric, y_desired=yd, measurement=measurement,
                                       sensor_fault=sensor))
        else:
            status, matched, scores = fields
            node.on_diagnosis(DiagnosisStatus(step=step, status=status, matched_model=matched,
                                              model_scores=scores))
    assert all(_finite(cmd.u) for cmd in sent), [c.u for c in sent if not _finite(c.u)]


@SOME
@given(st.lists(st.tuples(OFFSETS, ARRAYS, INPUTS, st.booleans(), OFFSETS, OFFSETS,
                          st.booleans(), ARRAYS, st.integers(0, 255)), min_size=1, max_size=12))
def test_detector_and_diagnosis_handlers_never_raise(nodes, messages):
    from fda_msgs.msg import FaultStatus, PlantOutput
    detector, diagnosis = nodes['detector'], nodes['diagnosis']
    for offset, y, u, final, offset2, offset3, alarm, yd, measurement in messages:
        msg = PlantOutput(step=_step(detector.next_step, offset), y=y, u_applied=u, final=final)
        detector.on_output(msg)
        msg.step = _step(diagnosis.next_step, offset2)
        diagnosis.on_output(msg)
        diagnosis.on_status(FaultStatus(step=_step(diagnosis.next_step, offset3), alarm=alarm,
                                        y_desired=yd, measurement=measurement))
    for status in nodes['sent']['detector']:
        assert status.step <= 60


@SOME
@given(st.lists(st.tuples(OFFSETS, ARRAYS), min_size=1, max_size=12))
def test_plant_applies_only_finite_commands_within_its_limits(nodes, commands):
    from fda_msgs.msg import ControlCommand
    plant = nodes['plant']
    for offset, u in commands:
        plant.on_command(ControlCommand(step=_step(plant.loop.step, offset), u=u))
    low, high = plant.loop.plant.u_limits
    for out in nodes['sent']['plant']:
        assert _finite(out.u_applied) and all(low <= u <= high for u in out.u_applied)


@SOME
@given(st.lists(st.tuples(st.lists(st.booleans(), max_size=2), ARRAYS, OFFSETS, ARRAYS,
                          ARRAYS), min_size=1, max_size=8))
def test_motor_bridge_and_driver_handlers_never_send_non_finite_voltages(nodes, messages):
    from fda_msgs.msg import ControlCommand
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    bridge, driver = nodes['bridge'], nodes['driver']
    joint = bridge.bridge.config.joint
    for names, velocity, offset, u, data in messages:
        bridge.on_joint_state(JointState(name=[joint if n else 'other' for n in names],
                                         velocity=velocity))
        bridge.on_command(ControlCommand(step=_step(bridge.bridge.step, offset), u=u))
        bridge.on_timer()
        driver.on_command(Float64MultiArray(data=data))
        driver.on_tick()
    config = bridge.bridge.config
    for cmd in nodes['sent']['bridge']:
        assert _finite(cmd.data) and all(config.v_min <= v <= config.v_max for v in cmd.data)
    for state in nodes['sent']['driver']:
        assert _finite(state.velocity)


@SOME
@given(st.lists(st.tuples(st.integers(0, 59), ARRAYS, ARRAYS, FLOATS, st.text(max_size=40)),
                min_size=1, max_size=6))
def test_recorder_handler_takes_any_message(nodes, messages):
    from fda_msgs.msg import FaultStatus, PlantOutput
    from rclpy.serialization import serialize_message
    recorder = nodes['recorder']
    on_output = recorder._callback('plant/output')
    on_status = recorder._callback('diagnosis/fault_status')
    for step, y, u, metric, name in messages:
        on_output(serialize_message(PlantOutput(step=step, y=y, u_applied=u)))
        on_status(serialize_message(FaultStatus(step=step, metric=metric, detector=name)))


def test_the_fuzz_reached_the_cores(nodes, fault_ledger):
    # the handlers above did real work, not only early returns: commands were computed, the
    # plant advanced, detector and diagnosis decided steps
    sent = nodes['sent']
    counts = {name: len(sent[name]) for name in ('regulator', 'plant', 'detector', 'diagnosis',
                                                 'bridge')}
    nan = sum(int(not _finite(c.u)) for c in sent['regulator']) + sum(
        int(not _finite(o.u_applied)) for o in sent['plant']) + sum(
        int(not _finite(c.data)) for c in sent['bridge'])
    fault_ledger.record('fuzz: random/extreme messages to every handler',
                        survived=all(counts.values()) and nan == 0, nan_to_actuator=nan,
                        detail=', '.join(f'{k} sent {v}' for k, v in counts.items()))
    assert all(counts.values()), counts
    assert nan == 0


def test_a_diagnosis_naming_no_bank_model_is_counted_and_goes_on_line(nodes, monkeypatch):
    # The bank of the fixture's chapter VI scenario holds post_failure_1 ... 4: a message that
    # names another model (only a broken or foreign publisher sends one) must neither stop
    # the regulator nor select an action; the on-line regulator, which needs none, acts.
    from fda_core.codes import STATUS_ANTICIPATED, STATUS_UNANTICIPATED
    from fda_msgs.msg import DiagnosisStatus
    node = nodes['regulator']
    offered, offer = [], node.join.offer
    monkeypatch.setattr(node.join, 'offer',
                        lambda part, k, value: offered.append((part, k, value)) or offer(
                            part, k, value))
    before, step = node.unknown_models, node.next_step
    node.on_diagnosis(DiagnosisStatus(step=step, status=STATUS_ANTICIPATED,
                                      matched_model='no_such_model', model_scores=[]))
    assert node.unknown_models == before + 1
    assert offered == [('diagnosis', step, (STATUS_UNANTICIPATED, ''))]
