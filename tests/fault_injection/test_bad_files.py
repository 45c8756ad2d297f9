"""Malformed scenario, params, bank and NN model files through the user's entry points.

Every bad file must give exactly one error line naming the file and the field, exit code 2, no
traceback, and leave what was recorded before untouched. The table is run in-process through
the CLI ``main(argv)`` functions (fast); a few cases go through the real shell scripts and node
executables as subprocesses, end to end.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import pathlib
import signal
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
MODEL = ROOT / 'ros_ws' / 'src' / 'fda_core' / 'fda_core' / 'networks' / \
    'case3_nominal_model.json'
BANK = ROOT / 'scenarios' / 'banks' / 'case1_6_3.yaml'

# Nine levels of nine: 9**9 (387 million) items if anything expanded the aliases.
_BOMB = ''.join(f'&{c} [{", ".join([f"*{p}" if p else "1"] * 9)}], '
                for p, c in zip(['', 'a', 'b', 'c', 'd', 'e', 'f', 'g', 'h'], 'abcdefghi'))
BOMB = f'reference: {{a: [{_BOMB}*i]}}\n'.encode()
GARBAGE = bytes(range(256)) * 8


def _model(**changes) -> bytes:
    data = json.loads(MODEL.read_text())
    for key, value in changes.items():
        if value is _DROP:
            data.pop(key)
        else:
            data[key] = value
    return json.dumps(data).encode()


_DROP = object()

# (case, kind, file content, what the error line must name besides the file)
SCENARIO_CASES = [
    ('wrong type: steps a string', b'steps: ten\n', 'steps'),
    ('wrong type: steps a boolean', b'steps: true\n', 'steps'),
    ('wrong type: plant a number', b'plant: 3\n', 'plant'),
    ('wrong type: window a string', b'detector: {window: "5"}\n', 'detector.window'),
    ('missing field: failure onset T', b'failures: [{expression: "1"}]\n', 'failures[0].T'),
    ('missing field: failure expression', b'failures: [{T: 3}]\n', 'failures[0].expression'),
    ('unknown key at top level', b'stepz: 10\n', 'stepz'),
    ('unknown key nested', b'detector: {windw: 3}\n', 'detector.windw'),
    ('negative detector window', b'detector: {window: -5}\n', 'detector.window'),
    ('negative estimator window', b'regulator: {estimator: {window: -1}}\n',
     'regulator.estimator.window'),
    ('negative steps', b'steps: -1\n', 'steps'),
    ('TDE filter pole at 1', b'regulator: {law: tde, tde: {filter: 1}}\n',
     'regulator.tde.filter'),
    ('ADRC bandwidth beyond Nyquist', b'regulator: {law: adrc, adrc: {bandwidth: 1000}}\n',
     'regulator.adrc.bandwidth'),
    ('ADRC order 5', b'regulator: {law: adrc, adrc: {order: 5}}\n', 'regulator.adrc.order'),
    ('nf_tde noise variance < 0', b'regulator: {law: nf_tde, nf_tde: {noise_variance: -1}}\n',
     'regulator.nf_tde.noise_variance'),
    ('threshold = 0', b'detector: {threshold: 0}\n', 'detector.threshold'),
    ('threshold < 0 (diagnosis)', b'diagnosis: {threshold: -1.0e-3}\n', 'diagnosis.threshold'),
    ('threshold NaN', b'detector: {threshold: .nan}\n', 'detector.threshold'),
    ('CUSUM drift < 0', b'detector: {type: residual_cusum, drift: -1.0e-3}\n',
     'detector.drift'),
    ('CUSUM drift a string', b'detector: {type: tracking_cusum, drift: "0.1"}\n',
     'detector.drift'),
    ('CUSUM without a residual under the diagnosis',
     b'detector: {type: tracking_cusum}\ndiagnosis: {enabled: true, use_bank: false}\n',
     'detector.type'),
    ('expression __import__', b'failures: [{T: 1, expression: "__import__(\'os\')"}]\n',
     'failures[0].expression'),
    ('expression attribute y.__class__', b'failures: [{T: 1, expression: "y.__class__"}]\n',
     'failures[0].expression'),
    ('expression attribute call', b'failures: [{T: 1, expression: "sin.__call__(1)"}]\n',
     'failures[0].expression'),
    ('expression unknown name', b'failures: [{T: 1, expression: "foo*2"}]\n',
     'failures[0].expression'),
    ('expression lambda', b'failures: [{T: 1, expression: "(lambda: 1)()"}]\n',
     'failures[0].expression'),
    ('expression 10**10**10', b'failures: [{T: 1, expression: "10**10**10"}]\n',
     'failures[0].expression'),
    ('expression 1/0', b'failures: [{T: 1, expression: "y(k) + 1/0"}]\n',
     'failures[0].expression'),
    ('reference log(-1)', b'reference: {r: "log(-1)"}\n', 'reference.r'),
    ('reference overflows at some k', b'reference: {r: "exp(k)"}\nsteps: 1000\n',
     'reference.r'),
    ('huge number 1e400', b'detector: {threshold: 1e400}\n', 'detector.threshold'),
    ('huge integer literal', b'steps: ' + b'9' * 5000 + b'\n', 'not a usable YAML'),
    ('huge integer in expression', b'failures: [{T: 1, expression: "1' + b'0' * 400 + b'"}]\n',
     'failures[0].expression'),
    ('infinite actuator limit', b'plant: {u_limits: [-.inf, .inf]}\n', 'plant.u_limits[0]'),
    ('binary garbage', GARBAGE, 'not a UTF-8 text file'),
    ('control characters', b'steps: 5\n\x00\x01\x02\n', 'not valid YAML'),
    ('empty file', b'', 'empty file'),
    ('whitespace only', b'  \n\n', 'empty file'),
    ('non-UTF-8', b'name: caf\xe9\n', 'not a UTF-8 text file'),
    ('YAML anchors bomb', BOMB, 'reference.a[0]'),
    ('YAML python tag', b'steps: !!python/object/apply:os.system ["true"]\n', 'not valid YAML'),
    ('top level a list', b'- 1\n- 2\n', 'expected a mapping'),
    ('duplicate key', b'steps: 10\nsteps: 20\n', 'duplicate key'),
    ('sensor fault of unknown kind',
     b'sensor_faults: [{step: 3, duration: 2, kind: zero}]\n', 'sensor_faults[0].kind'),
    ('missing bank file', b'detector: {type: residual_mse}\n'
     b'diagnosis: {enabled: true, bank: /nonexistent/bank.yaml}\n', 'diagnosis.bank'),
    ('missing NN model', b'plant: {model: expression, equations: ["y(k) + u(k)**2"]}\n'
     b'regulator: {nominal: nn, nominal_model: /nonexistent/m.json, '
     b'nominal_controller: case3_nominal_controller}\n', 'regulator.nominal_model'),
]

PARAMS_CASES = [
    ('params: threshold < 0', b'detector.threshold: -1\n', 'detector.threshold'),
    ('params: wrong type', b'detector.window: five\n', 'detector.window'),
    ('params: unknown field', b'detector.foo: 1\n', 'detector.foo'),
    ('params: a list value', b'detector.window: [1, 2]\n', 'detector.window'),
    ('params: huge number', b'detector.threshold: 1e400\n', 'detector.threshold'),
    ('params: CUSUM drift NaN', b'detector.type: residual_cusum\ndetector.drift: .nan\n',
     'detector.drift'),
    ('params: unknown name in expression', b"reference.r: __import__('os')\n", 'reference.r'),
    ('params: binary garbage', GARBAGE, 'cannot read the params file'),
    ('params: empty file', b'', 'empty file'),
]

_BANK_OK = BANK.read_text()
BANK_CASES = [
    ('bank: empty list', b'bank: []\n', 'bank'),
    ('bank: unknown key', _BANK_OK.replace('action: compensate', 'action: compensate\n'
                                           '    weight: 2', 1).encode(), 'bank[0].weight'),
    ('bank: missing signature', b'bank: [{name: a, action: compensate}]\n', 'bank[0].signature'),
    ('bank: threshold 0', b'bank: [{name: a, signature: "y(k)", threshold: 0}]\n',
     'bank[0].threshold'),
    ('bank: signature __import__', b'bank: [{name: a, signature: "__import__(\'os\')"}]\n',
     'bank[0].signature'),
    ('bank: unknown action', b'bank: [{name: a, signature: "y(k)", action: pray}]\n',
     'bank[0].action'),
    ('bank: duplicate names', b'bank: [{name: a, signature: "y(k)"}, '
     b'{name: a, signature: "y(k-1)"}]\n', 'bank[1].name'),
    ('bank: binary garbage', GARBAGE, 'not a UTF-8 text file'),
    ('bank: empty file', b'', 'empty file'),
]

FIRST_WEIGHT = b'-2.492823816124714e-05'
MODEL_CASES = [
    ('model: missing field', _model(weights=_DROP), 'weights'),
    ('model: unknown field', _model(extra=1), 'extra'),
    ('model: layers wrong type', _model(layers='3-30-1'), 'layers'),
    ('model: wrong kind', _model(kind='nominal_controller'), 'kind'),
    ('model: NaN weight', MODEL.read_bytes().replace(FIRST_WEIGHT, b'NaN', 1),
     'weights[0][0][0]'),
    ('model: huge weight 1e400', MODEL.read_bytes().replace(FIRST_WEIGHT, b'1e400', 1),
     'weights[0][0][0]'),
    ('model: input range empty', _model(input_min=[1.5, 1.5, 1.5]), 'input_min[0]'),
    ('model: truncated JSON', MODEL.read_bytes()[:500], 'not JSON'),
    ('model: binary garbage', GARBAGE, 'not UTF-8'),
    ('model: empty file', b'', 'empty file'),
]

CASE3 = '''name: bad_model
steps: 5
plant:
  model: expression
  params: {dt: 0.01}
  equations: ['0.3*y(k) + 0.6*y(k-1) + u(k)**2 - 20*u(k)']
  u_limits: [-1.5, 1.5]
regulator:
  law: search
  nominal: nn
  nominal_model: MODEL
  nominal_controller: case3_nominal_controller
  estimator: {layers: [3, 2, 2, 1], inputs: ['y(k)', 'y(k-1)', 'y(k-2)']}
'''


def _recorded_run(tmp_path) -> tuple[pathlib.Path, dict]:
    """A run folder as an earlier run left it; its files and their digests."""
    out = tmp_path / 'earlier_run'
    (out / 'bag').mkdir(parents=True)
    (out / 'bag' / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    (out / 'bag' / 'bag_0.mcap').write_bytes(b'\x89MCAP0\r\n' + bytes(64))
    (out / 'summary.json').write_text('{"steps": 5}\n')
    return out, _digests(out)


def _digests(folder: pathlib.Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


def _call(main, argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return code, err.getvalue()


def _judge(fault_ledger, case: str, code, stderr: str, path, field: str, *,
           untouched: bool = True) -> None:
    errors = [line for line in stderr.splitlines() if line.startswith('error:')]
    line = errors[0] if errors else stderr.strip()[-120:]
    ok = (code == 2 and len(errors) == 1 and str(path) in errors[0] and field in errors[0]
          and 'Traceback' not in stderr and untouched)
    fault_ledger.record(f'bad file: {case}', survived=ok, detail=line[:150])
    assert code == 2, stderr
    assert len(errors) == 1, stderr
    assert str(path) in errors[0] and field in errors[0], errors[0]
    assert 'Traceback' not in stderr
    assert untouched, 'a bad file changed an earlier run folder'


def _run_main(argv) -> tuple[int, str]:
    from fda_bringup.run import main
    previous = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        return _call(main, argv)
    finally:  # run.main installs its own handlers for the real command line
        signal.signal(signal.SIGINT, previous[0])
        signal.signal(signal.SIGTERM, previous[1])


@pytest.mark.parametrize('case, content, field', SCENARIO_CASES,
                         ids=[c[0] for c in SCENARIO_CASES])
def test_bad_scenario_file(tmp_path, fault_ledger, case, content, field):
    path = tmp_path / 'bad.yaml'
    path.write_bytes(content)
    out, before = _recorded_run(tmp_path)
    code, stderr = _run_main(['--scenario', str(path), '--out', str(out), '--no-plots'])
    _judge(fault_ledger, case, code, stderr, path, field, untouched=_digests(out) == before)


@pytest.mark.parametrize('case, content, field', PARAMS_CASES,
                         ids=[c[0] for c in PARAMS_CASES])
def test_bad_params_file(tmp_path, fault_ledger, case, content, field):
    scenario = tmp_path / 'good.yaml'
    scenario.write_text('steps: 5\n')
    path = tmp_path / 'params.yaml'
    path.write_bytes(content)
    out, before = _recorded_run(tmp_path)
    code, stderr = _run_main(['--scenario', str(scenario), '--params', str(path),
                              '--out', str(out), '--no-plots'])
    _judge(fault_ledger, case, code, stderr, path, field, untouched=_digests(out) == before)


@pytest.mark.parametrize('case, content, field', BANK_CASES, ids=[c[0] for c in BANK_CASES])
def test_bad_bank_file(tmp_path, fault_ledger, case, content, field):
    path = tmp_path / 'bank.yaml'
    path.write_bytes(content)
    scenario = tmp_path / 'mm.yaml'
    scenario.write_text('steps: 5\ndetector: {type: residual_mse}\n'
                        'diagnosis: {enabled: true, bank: bank.yaml}\n')
    out, before = _recorded_run(tmp_path)
    code, stderr = _run_main(['--scenario', str(scenario), '--out', str(out), '--no-plots'])
    _judge(fault_ledger, case, code, stderr, path, field, untouched=_digests(out) == before)


@pytest.mark.parametrize('case, content, field', MODEL_CASES, ids=[c[0] for c in MODEL_CASES])
def test_bad_model_file(tmp_path, fault_ledger, case, content, field):
    path = tmp_path / 'model.json'
    path.write_bytes(content)
    scenario = tmp_path / 'case3.yaml'
    scenario.write_text(CASE3.replace('MODEL', str(path)))
    out, before = _recorded_run(tmp_path)
    code, stderr = _run_main(['--scenario', str(scenario), '--out', str(out), '--no-plots'])
    _judge(fault_ledger, case, code, stderr, path, field, untouched=_digests(out) == before)
    assert 'regulator.nominal_model' in stderr  # and the scenario field that names it


def _node_params(tmp_path, body: str) -> pathlib.Path:
    path = tmp_path / 'node_params.yaml'
    path.write_text(body.replace('SCENARIO', str(tmp_path / 'good.yaml')))
    (tmp_path / 'good.yaml').write_text('steps: 5\n')
    return path


NODE_CASES = [
    ('node params: not YAML', 'plant: [1, 2\n', 'not valid YAML'),
    ('node params: not a mapping', 'plant:\n  ros__parameters: 3\n', 'plant.ros__parameters'),
    ('node params: wrong type',
     'plant:\n  ros__parameters:\n    scenario: SCENARIO\n    expected_subscribers: lots\n',
     'parameter expected_subscribers'),
    ('node params: out of range',
     'plant:\n  ros__parameters:\n    scenario: SCENARIO\n    linger: -1.0\n', 'parameter linger'),
    ('node params: huge number',
     'plant:\n  ros__parameters:\n    scenario: SCENARIO\n    period: 1e400\n',
     'parameter period'),
    ('node params: unknown parameter',
     'plant:\n  ros__parameters:\n    scenario: SCENARIO\n    lingr: 1.0\n',
     'plant.ros__parameters.lingr'),
    ('node params: empty file', '', 'empty params file'),
]


@pytest.mark.parametrize('case, body, field', NODE_CASES, ids=[c[0] for c in NODE_CASES])
def test_bad_node_params_file(tmp_path, fault_ledger, case, body, field):
    # the node's main() in-process, as `plant --ros-args --params-file FILE` calls it
    from fda_plant.plant_node import PlantNode
    from fda_ros.node_main import run_node
    path = _node_params(tmp_path, body)
    previous = signal.getsignal(signal.SIGINT)
    try:
        code, stderr = _call(lambda argv: run_node(PlantNode, argv),
                             ['plant', '--ros-args', '--params-file', str(path)])
    finally:  # run_node ignores SIGINT while it cleans up
        signal.signal(signal.SIGINT, previous)
    _judge(fault_ledger, case, code, stderr, path, field)


# -- end to end: the shell scripts and node executables as a user starts them ---------------

def _exe(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_prefix
    return str(pathlib.Path(get_package_prefix(package)) / 'lib' / package / name)


def _run(cmd) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_run_sh_bad_scenario_end_to_end(tmp_path, fault_ledger):
    path = tmp_path / 'bad.yaml'
    path.write_text("failures: [{T: 1, expression: \"__import__('os').system('true')\"}]\n")
    out, before = _recorded_run(tmp_path)
    proc = _run(['bash', 'scripts/run.sh', '--scenario', str(path), '--out', str(out)])
    _judge(fault_ledger, 'run.sh: __import__ in a scenario', proc.returncode, proc.stderr, path,
           'failures[0].expression', untouched=_digests(out) == before)


def test_run_sh_bad_params_end_to_end(tmp_path, fault_ledger):
    (tmp_path / 'good.yaml').write_text('steps: 5\n')
    path = tmp_path / 'params.yaml'
    path.write_text('detector.window: -3\n')
    proc = _run(['bash', 'scripts/run.sh', '--scenario', str(tmp_path / 'good.yaml'),
                 '--params', str(path), '--out', str(tmp_path / 'r')])
    _judge(fault_ledger, 'run.sh --params: negative window', proc.returncode, proc.stderr, path,
           'detector.window', untouched=not (tmp_path / 'r').exists())


@pytest.mark.parametrize('package, exe, body, field', [
    ('fda_plant', 'plant', None, 'not a UTF-8 text file'),
    ('fda_regulator', 'regulator',
     'regulator:\n  ros__parameters:\n    scenario: SCENARIO\n    wait_for_status: false\n',
     'regulator.ros__parameters.wait_for_status'),
    ('fda_diagnosis', 'detector', 'detector:\n  ros__parameters:\n    scenario: BAD\n',
     'detector.threshold'),
], ids=['plant binary params', 'regulator unknown param', 'detector bad scenario'])
def test_node_executable_end_to_end(tmp_path, fault_ledger, package, exe, body, field):
    bad = tmp_path / 'bad_scenario.yaml'
    bad.write_text('detector: {threshold: -1}\n')
    if body is None:
        path = tmp_path / 'node_params.yaml'
        path.write_bytes(GARBAGE)
    else:
        path = _node_params(tmp_path, body.replace('BAD', str(bad)))
    proc = _run([_exe(package, exe), '--ros-args', '--params-file', str(path)])
    named = bad if 'BAD' in (body or '') else path
    _judge(fault_ledger, f'{exe} executable: {field}', proc.returncode, proc.stderr, named,
           field)


@pytest.fixture(scope='module')
def recorded(tmp_path_factory) -> pathlib.Path:
    """A short real run folder for the tools that read recordings."""
    out = tmp_path_factory.mktemp('recorded') / 'run'
    scenario = out.parent / 'short.yaml'
    scenario.write_text('name: short\nsteps: 30\ndetector: {type: residual_mse}\n'
                        'diagnosis: {enabled: true, use_bank: false}\n')
    code, stderr = _run_main(['--scenario', str(scenario), '--out', str(out), '--no-plots'])
    assert code == 0, stderr
    return out


def test_replay_sh_bad_scenario_end_to_end(tmp_path, fault_ledger, recorded):
    path = tmp_path / 'bad.yaml'
    path.write_bytes(b'detector: {window: 0}\n')
    before = _digests(recorded)
    proc = _run(['bash', 'scripts/replay.sh', str(recorded), '--lockstep', '--live',
                 '--scenario', str(path), '--timeout', '30'])
    _judge(fault_ledger, 'replay.sh --scenario: window 0', proc.returncode, proc.stderr, path,
           'detector.window', untouched=_digests(recorded) == before)


def test_tune_sh_bad_scenario_in_run_folder_end_to_end(tmp_path, fault_ledger, recorded):
    import shutil
    run = tmp_path / 'run'
    shutil.copytree(recorded, run)
    path = run / 'scenario.yaml'
    path.write_bytes(b'diagnosis: {window: -2}\n')
    before = _digests(run)
    proc = _run(['bash', 'scripts/tune.sh', str(run), '--grid', 'detector.threshold=1e-5,1e-4',
                 '--out', str(tmp_path / 'tune'), '--quiet', '--jobs', '1'])
    _judge(fault_ledger, 'tune.sh: bad scenario.yaml of a run', proc.returncode, proc.stderr,
           path, 'diagnosis.window', untouched=_digests(run) == before)
