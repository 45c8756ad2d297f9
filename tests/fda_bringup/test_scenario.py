import pathlib

import pytest
from fda_bringup.scenario import dump_scenario, load_scenario, parse_scenario
from fda_core.errors import ScenarioError

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / 'scenarios').glob('*.yaml'))


@pytest.mark.parametrize('path', SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_shipped_scenario_loads(path):
    scenario = load_scenario(path)
    assert scenario.run.name == path.stem  # file named after the text's section it reproduces
    assert scenario.run.steps > 0


def test_defaults_and_overrides():
    s = parse_scenario('steps: 10\n', overrides={'seed': 3, 'regulator.law': 'nominal'})
    assert (s.run.steps, s.run.seed, s.regulator.law, s.run.mode) == (10, 3, 'nominal', 'lockstep')
    assert s.plant.dt == 0.01 and s.run.period == 0.01
    assert s.detector.window == 5 and s.detector.threshold == 1e-5


def test_the_cusum_detector_takes_a_drift_and_runs_the_diagnosis():
    s = parse_scenario('detector: {type: residual_cusum, drift: 0.005, threshold: 0.25}\n'
                       'diagnosis: {enabled: true, use_bank: false}\n')
    assert s.detector.cusum and s.detector.residual
    assert (s.detector.drift, s.detector.threshold) == (0.005, 0.25)
    assert not parse_scenario('steps: 3\n').detector.cusum
    assert parse_scenario('steps: 3\n').detector.drift == 0.0


def test_exponent_without_a_dot_is_a_number():
    assert parse_scenario('detector: {threshold: 1e-5}\n').detector.threshold == 1e-5


def test_resolved_scenario_has_every_default_filled_in():
    s = parse_scenario('plant: {model: narma}\nfailures: [{T: 3, expression: "1"}]\n')
    assert s.raw['plant']['params'] == {'dt': 0.01, 'c': 5.0, 'k1': 100.0, 'm': 1.0}
    assert s.raw['failures'][0] == {'name': 'f1', 'T': 3, 'profile': 'abrupt', 'alpha': 0.05,
                                    'origin': None, 'expression': '1', 'channel': 0,
                                    'bank_model': None, 'load': None}
    assert s.raw['period'] == 0.01 and s.raw['noise'] == {'std': 0.0, 'variance': None,
                                                          'bursts': []}


def test_noise_variance_becomes_std():
    s = parse_scenario('noise: {variance: 4.0e-4}\n')
    assert s.noise.std == pytest.approx(0.02)


def test_resolved_scenario_round_trips():
    s = parse_scenario('steps: 12\nfailures: [{T: 3, expression: "0.5*y(k)"}]\n')
    again = parse_scenario(dump_scenario(s))
    assert again.raw == s.raw
    assert again.failures[0].expression.source == '0.5*y(k)'


BAD = [
    ('steps: -1\n', 'steps', 'must be >= 1'),
    ('steps: 1.5\n', 'steps', 'expected an integer'),
    ('steps: "many"\n', 'steps', 'expected an integer'),
    ('steps: 100000000000\n', 'steps', 'must be <='),
    ('seed: -3\n', 'seed', 'must be >= 0'),
    ('mode: fast\n', 'mode', 'expected one of'),
    ('stepz: 10\n', 'stepz', 'unknown key'),
    ('plant: {model: tank}\n', 'plant.model', 'expected one of'),
    ('plant: {params: {dt: -0.01}}\n', 'plant.params.dt', 'must be > 0'),
    ('plant: {params: {mass: 1}}\n', 'plant.params.mass', 'unknown key'),
    ('plant: {params: {dt: .inf}}\n', 'plant.params.dt', 'must be finite'),
    ('plant: {u_limits: [1, -1]}\n', 'plant.u_limits', 'below upper'),
    ('plant: {y_initial: [a, b]}\n', 'plant.y_initial[0]', 'expected a number'),
    ("plant: {y_initial: ['1.5']}\n", 'plant.y_initial[0]', 'expected a number'),
    ('plant: {y_initial: [true]}\n', 'plant.y_initial[0]', 'expected a number'),
    ('name: ../../elsewhere\n', 'name', 'names the run folder'),
    ('name: a/b\n', 'name', 'names the run folder'),
    ('name: ""\n', 'name', 'names the run folder'),
    ('noise: {std: false}\n', 'noise.std', 'expected a number'),
    ('failures: [{T: 5, expression: "1", profile: incipient, alpha: 0}]\n',
     'failures[0].alpha', 'alpha > 0'),
    ('failures: [{T: 5, expression: "min(3)"}]\n', 'failures[0].expression', 'argument'),
    ('failures: [{T: 5, expression: "sin(1, 2)"}]\n', 'failures[0].expression', 'argument'),
    ('regulator: {law: first, estimator: {inputs: ["y(k)", "u(k)"]}}\n',
     'regulator.estimator.inputs[1]', 'u(k) is not known'),
    ('regulator: {estimator: {layers: [3, 5, 1]}}\n', 'regulator.estimator.layers',
     '2 inputs are named'),
    ('regulator: {estimator: {layers: [2, 5, 2]}}\n', 'regulator.estimator.layers',
     'output layer'),
    ('regulator: {corrective: {d_range: [5, 1]}}\n', 'regulator.corrective.d_range',
     'low < high'),
    ('regulator: {corrective: {window: 0}}\n', 'regulator.corrective.window', 'must be >= 1'),
    ('regulator: {estimator: {activation: relu}}\n', 'regulator.estimator.activation',
     'expected one of'),
    ('plant: [1, 2]\n', 'plant', 'expected a mapping'),
    ('failures: {T: 1}\n', 'failures', 'expected a list'),
    ('failures: [{expression: "y(k)"}]\n', 'failures[0].T', 'required'),
    ('failures: [{T: 5}]\n', 'failures[0].expression', 'required'),
    ('failures: [{T: -5, expression: "1"}]\n', 'failures[0].T', 'must be >= 0'),
    ('failures: [{T: 5, expression: "__import__(\'os\')"}]\n', 'failures[0].expression',
     'unknown function'),
    ('failures: [{T: 5, expression: "y.__class__"}]\n', 'failures[0].expression',
     'Attribute'),
    ('failures: [{T: 5, expression: "y2(k)"}]\n', 'failures[0].expression', 'uses y2'),
    ('failures: [{T: 5, expression: "1", profile: sudden}]\n', 'failures[0].profile',
     'expected one of'),
    ('failures: [{T: 5, expression: "1", alpha: -1}]\n', 'failures[0].alpha', 'must be >= 0'),
    ('failures: [{T: 5, expression: "1", colour: red}]\n', 'failures[0].colour',
     'unknown key'),
    ('noise: {std: 0.1, variance: 0.01}\n', 'noise', 'not both'),
    ('noise: {std: -0.1}\n', 'noise.std', 'must be >= 0'),
    ('reference: {r: "y(k)"}\n', 'reference.r', 'not available here'),
    ('detector: {window: 0}\n', 'detector.window', 'must be >= 1'),
    ('detector: {threshold: 0}\n', 'detector.threshold', 'must be > 0'),
    ('detector: {threshold: -1.0e-5}\n', 'detector.threshold', 'must be > 0'),
    ('detector: {type: magic}\n', 'detector.type', 'expected one of'),
    ('detector: {type: residual_cusum, drift: -0.01}\n', 'detector.drift', 'must be >= 0'),
    ('detector: {type: residual_cusum, drift: .inf}\n', 'detector.drift', 'must be finite'),
    ('detector: {type: tracking_cusum, drift: small}\n', 'detector.drift', 'expected a number'),
    ('detector: {type: tracking_cusum, threshold: 0}\n', 'detector.threshold', 'must be > 0'),
    ('detector: {type: cusum}\n', 'detector.type', 'tracking_cusum, residual_cusum'),
    ('detector: {type: tracking_cusum}\ndiagnosis: {enabled: true, use_bank: false}\n',
     'detector.type', "'residual_mse' or 'residual_cusum'"),
    ('regulator: {law: pid}\n', 'regulator.law', 'expected one of'),
    ('period: 0\n', 'period', 'must be > 0'),
    ('name: [1]\n', 'name', 'expected a string'),
    # cases 2-4
    ('plant: {model: expression}\n', 'plant.equations', 'expected a list'),
    ('plant: {model: expression, equations: ["y(k) + u(k)**2"]}\n', 'regulator.nominal',
     'not linear in control'),
    ('plant: {model: expression, equations: ["y(k) + u(k)"]}\n'
     'regulator: {nominal: nn, nominal_controller: c}\n', 'regulator.nominal_model',
     'needs an NN nominal model'),
    ('plant: {model: expression, equations: ["y(k) + open(u(k))"]}\n', 'plant.equations[0]',
     'unknown function'),
    ('plant: {model: expression, equations: ["y2(k)"]}\n', 'plant.equations[0]', 'uses y2'),
    ('plant: {model: expression, equations: ["u2(k)"], inputs: 1}\n', 'plant.inputs',
     'must be >= 2'),
    ('plant: {equations: ["y(k)"]}\n', 'plant.equations', 'only an'),
    ('regulator: {nominal: nn}\n', 'regulator.nominal_controller', 'needs an NN controller'),
    ('regulator: {nominal_controller: c}\n', 'regulator.nominal_controller', 'only with'),
    ('regulator: {law: corrective, nominal_model: case4_nominal_model}\n', 'regulator.law',
     'inverts the analytic'),
    ('regulator: {estimator: {type: adam}}\n', 'regulator.estimator.type', 'expected one of'),
    ('regulator: {estimator: {type: lmbr, layers: [2, 3, 3, 1]}}\n',
     'regulator.estimator.layers', 'one hidden layer'),
    ('regulator: {estimator: {window: 0}}\n', 'regulator.estimator.window', 'must be >= 1'),
    ('regulator: {estimator: {warmup: -1}}\n', 'regulator.estimator.warmup', 'must be >= 0'),
    ('regulator: {search: {increase: 2.5}}\n', 'regulator.search.increase', '1 < g < 2'),
    ('regulator: {search: {decrease: 1.0}}\n', 'regulator.search.decrease', '0 < q < 1'),
    ('regulator: {search: {rate_min: 2, rate_max: 1}}\n', 'regulator.search.rate_min',
     'must be <='),
    ('regulator: {search: {learning_rate: 0}}\n', 'regulator.search.learning_rate',
     'must be > 0'),
    ('regulator: {search: {start: random}}\n', 'regulator.search.start', 'expected one of'),
    ('regulator: {search: {tolerance: 1}}\n', 'regulator.search.tolerance', 'unknown key'),
    ('reference: {r: ["k", "k"]}\n', 'reference.r', 'expected 1 expressions'),
    ('failures: [{T: 5, expression: "1", origin: -2}]\n', 'failures[0].origin',
     'must be >= 0'),
    ('regulator: {estimator: {inputs: ["y(k)", "y2(k-1)"]}}\n', 'regulator.estimator.inputs[1]',
     'uses y2'),
    ('regulator: {nominal: nn, nominal_controller: c}\n', 'regulator.nominal_model',
     'needs an NN nominal model too'),
    # the training-free laws
    ('regulator: {law: tde, tde: {filter: 1.0}}\n', 'regulator.tde.filter', '0 <= beta < 1'),
    ('regulator: {tde: {filter: -0.2}}\n', 'regulator.tde.filter', 'must be >= 0'),
    ('regulator: {tde: {filter: fast}}\n', 'regulator.tde.filter', 'expected a number'),
    ('regulator: {tde: {beta: 0.5}}\n', 'regulator.tde.beta', 'unknown key'),
    ('regulator: {law: adrc, adrc: {bandwidth: 0}}\n', 'regulator.adrc.bandwidth',
     'must be > 0'),
    ('regulator: {adrc: {bandwidth: 315}}\n', 'regulator.adrc.bandwidth', 'Nyquist limit'),
    ('regulator: {adrc: {bandwidth: .inf}}\n', 'regulator.adrc.bandwidth', 'must be finite'),
    ('regulator: {adrc: {order: 4}}\n', 'regulator.adrc.order', 'must be <= 3'),
    ('regulator: {adrc: {order: 1}}\n', 'regulator.adrc.order', 'must be >= 2'),
    ('regulator: {adrc: {order: 2.5}}\n', 'regulator.adrc.order', 'expected an integer'),
    ('regulator: {adrc: [100]}\n', 'regulator.adrc', 'expected a mapping'),
    ('regulator: {law: nf_tde, nf_tde: {change_variance: -1.0e-4}}\n',
     'regulator.nf_tde.change_variance', 'must be >= 0'),
    ('regulator: {nf_tde: {change_variance: .nan}}\n', 'regulator.nf_tde.change_variance',
     'must be finite'),
    ('regulator: {nf_tde: {noise_variance: loud}}\n', 'regulator.nf_tde.noise_variance',
     'expected a number'),
    ('regulator: {nf_tde: {noise_variance: -1}}\n', 'regulator.nf_tde.noise_variance',
     'must be >= 0'),
    ('regulator: {nf_tde: {gain: 0.5}}\n', 'regulator.nf_tde.gain', 'unknown key'),
]


def test_adrc_bandwidth_defaults_to_one_over_dt_in_the_resolved_scenario():
    # regulator.adrc.bandwidth null: omega_o = 1/dt, written back so the run folder's
    # scenario.yaml names the value it ran with
    s = parse_scenario('plant: {model: three_tank}\nregulator: {law: adrc}\n')
    assert s.regulator.adrc.bandwidth == pytest.approx(10.0)   # dt = 0.1 s
    assert s.raw['regulator']['adrc'] == {'bandwidth': pytest.approx(10.0), 'order': 2}
    assert parse_scenario(dump_scenario(s)).regulator.adrc == s.regulator.adrc
    assert s.regulator.tde.filter == 0.0 and s.regulator.disturbance


def test_search_law_takes_u_k_and_a_general_plant():
    s = parse_scenario('plant: {model: expression, equations: ["0.3*y(k) + u1(k)**2 - u2(k)", '
                       '"y1(k)*y2(k) + u1(k)"]}\n'
                       'reference: {r: ["0.2*sin(k)", "0.1"]}\n'
                       'regulator: {law: search, nominal: nn, nominal_model: m, '
                       'nominal_controller: c, estimator: {type: lmbr, layers: [3, 4, 2], '
                       'inputs: ["y1(k)", "y2(k)", "0.5*u1(k)"]}}\n')
    model = s.plant.make_model()
    assert (model.n_outputs, model.n_inputs, model.controlled_outputs) == (2, 2, (0, 1))
    estimator = s.regulator.estimator
    assert estimator.shared and estimator.warmup == estimator.window == 20
    assert len(s.reference.r_per_output) == 2


@pytest.mark.parametrize('text, field, message', BAD, ids=[b[1] + ':' + b[2] for b in BAD])
def test_bad_fields_name_file_and_field(text, field, message):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, path='bad.yaml')
    assert info.value.field == field
    assert info.value.path == 'bad.yaml'
    assert message in str(info.value)
    assert str(info.value).startswith(f'bad.yaml: {field}: ')


@pytest.mark.parametrize('content, message', [
    (b'', 'empty file'),
    (b'\x00\xff\xfe\x9c garbage', 'not a UTF-8'),
    (b'steps: [1, 2\n', 'not valid YAML'),
    (b'- 1\n- 2\n', 'expected a mapping'),
    (b'!!python/object/apply:os.system ["true"]\n', 'not valid YAML'),
    (b'steps: 10\nsteps: 20\n', 'duplicate key'),
    (b'steps: ' + b'9' * 5000 + b'\n', 'not a usable YAML'),
])
def test_bad_files(tmp_path, content, message):
    path = tmp_path / 'bad.yaml'
    path.write_bytes(content)
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match='cannot read'):
        load_scenario(tmp_path / 'nope.yaml')


def test_every_field_is_documented():
    doc = (ROOT / 'docs' / 'scenarios.md').read_text()
    s = parse_scenario('failures: [{T: 1, expression: "1"}]\n')
    fields = []

    def walk(prefix, mapping):
        for key, value in mapping.items():
            fields.append(prefix + key)
            if isinstance(value, dict) and prefix + key != 'plant.params':
                walk(f'{prefix}{key}.', value)
    walk('', s.raw)
    fields += ['failures[].' + k
               for k in ('name', 'T', 'profile', 'alpha', 'origin', 'expression', 'channel',
                         'bank_model')]
    fields += ['noise.std', 'noise.variance', 'noise.bursts', 'plant.params']
    missing = [f for f in fields if f'`{f}`' not in doc]
    assert not missing, f'docs/scenarios.md does not document {missing}'
