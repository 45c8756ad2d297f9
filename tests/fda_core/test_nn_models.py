"""The off-line NN artifacts of sections 4.3.1/4.4.3 (nominal) and 6.2.2 (post-failure bank of
case 4): the packaged files, the numpy loader and its refusals, and small deterministic training
runs."""
import hashlib
import json
import math
import re

import numpy as np
import pytest
import yaml
from fda_core import nn_models
from fda_core.expr import compile_expression
from fda_core.nn_models import (FORMAT, VERSION, ModelFileError, NnModel, format_model_json,
                                load_model, model_from_dict, packaged_model_names)
from fda_experiments.train_models import SPEC_PATH

SPEC = yaml.safe_load(SPEC_PATH.read_text())['artifacts']
NOMINAL = ['case3_nominal_model', 'case3_nominal_controller', 'case4_nominal_model',
           'case4_nominal_controller', 'mimo_nominal_model', 'mimo_nominal_controller']
POST_FAILURE = [f'case4_post_failure_{i}_{part}' for part in ('model', 'controller')
                for i in (1, 2, 3)]
NAMES = NOMINAL + POST_FAILURE
MODELS = [n for n in NOMINAL if n.endswith('_model')]
CONTROLLERS = [n for n in NOMINAL if n.endswith('_controller')]
PF_MODELS = [n for n in POST_FAILURE if n.endswith('_model')]
PF_CONTROLLERS = [n for n in POST_FAILURE if n.endswith('_controller')]
SIGNAL = {'y(k)': ('y', 0, 0), 'y(k-1)': ('y', 0, 1), 'u(k)': ('u', 0, 0),
          'y1(k)': ('y', 0, 0), 'y2(k)': ('y', 1, 0), 'u1(k)': ('u', 0, 0), 'u2(k)': ('u', 1, 0)}


def equations_at(name, X):
    """The nominal equations of training.yaml (the spec, not the file's record) at rows of X,
    columns in the order of the model's inputs."""
    spec = SPEC[name]
    exprs = [compile_expression(t) for t in spec['equations']]
    index = {SIGNAL[s]: j for j, s in enumerate(spec['inputs'])}
    out = np.empty((len(X), len(exprs)))
    for i, row in enumerate(X):
        for j, expr in enumerate(exprs):
            out[i, j] = expr(0, lambda kind, ch, lag: row[index[(kind, ch, lag)]])
    return out


def assert_within(actual, desired, atol):
    """assert_allclose column by column, atol[j] for output j (numpy takes a scalar atol)."""
    for j, tol in enumerate(np.broadcast_to(atol, actual.shape[1:])):
        np.testing.assert_allclose(actual[:, j], desired[:, j], rtol=0, atol=float(tol),
                                   err_msg=f'output {j}')


def box_points(model, n, seed, bound=math.inf):
    rng = np.random.default_rng(seed)
    low = np.maximum(model.input_min, -bound)
    high = np.minimum(model.input_max, bound)
    return low + (high - low) * rng.random((n, model.n_inputs))


def sha256_of(name):
    return hashlib.sha256((nn_models.MODELS_DIR / f'{name}.json').read_bytes()).hexdigest()


def test_packaged_names():
    assert packaged_model_names() == sorted(NAMES)


@pytest.mark.parametrize('name', NAMES)
def test_artifact_matches_its_spec(name):
    spec = SPEC[name]
    model = load_model(name, kind=spec['kind'], layers=spec['layers'])
    assert model.name == name
    assert model.layers == tuple(spec['layers'])
    assert model.inputs == tuple(spec['inputs']) and model.outputs == tuple(spec['outputs'])
    assert [w.shape for w in model.weights] == [
        (spec['layers'][i + 1], spec['layers'][i]) for i in range(len(spec['layers']) - 1)]
    # The inputs were normalized over the sampling box [-1.5, 1.5] of the text.
    np.testing.assert_array_equal(model.input_min, -1.5)
    np.testing.assert_array_equal(model.input_max, 1.5)
    t = model.training
    # 2,000 patterns (section 4.3.1), 3,000 for the post-failure models (section 6.2.2).
    assert t['samples'] == spec.get('samples', 2000) and t['sampling'] == 'box'
    # Accuracy goals, so that a poorer retraining fails here.
    if spec['kind'] == 'nominal_model':
        assert max(t['test_rmse']) < 1e-3
    elif spec['kind'] == 'post_failure_model':
        assert t['samples'] == 3000 and max(t['test_rmse']) < 1e-4
        assert t['model'] == spec['model'] and t['model_sha256'] == sha256_of(spec['model'])
    else:
        assert max(t['closed_loop']['max_window_mse']) < 1e-5  # the text's lambda = 1e-5
        assert t['model_sha256'] == sha256_of(spec['model'])
    if spec['kind'] == 'post_failure_controller':
        assert t['failure_model'] == spec['failure_model']
        assert t['failure_model_sha256'] == sha256_of(spec['failure_model'])


@pytest.mark.parametrize('name', MODELS)
def test_model_predicts_the_nominal_equation(name):
    model = load_model(name)
    assert model.training['equations'] == SPEC[name]['equations']
    X = box_points(model, 300, seed=1)
    # Tolerance: twice the largest error the training run recorded on 10,000 held-out points of
    # the same box (300 fresh points almost surely stay below that maximum).
    atol = 2.0 * np.array(model.training['test_max_abs'])
    assert_within(model.predict_batch(X), equations_at(name, X), atol)
    # And the recorded figure itself is small against the outputs' range (~60).
    assert np.all(atol < 2e-3)
    # Inside the closed-loop operating region the recorded error is smaller still.
    region = [r for r in model.training['regions'] if r['bound'] == 1.0][0]
    Xr = box_points(model, 300, seed=2, bound=1.0)
    assert_within(model.predict_batch(Xr), equations_at(name, Xr),
                  2.0 * np.array(region['max_abs']))
    for x in X[:5]:
        np.testing.assert_allclose(model.predict(x), model.predict_batch(x[None])[0],
                                   rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize('name', NAMES)
def test_input_jacobian_against_finite_differences(name):
    model = load_model(name)
    step = 1e-6
    for x in box_points(model, 5, seed=3):
        y, jac = model.input_jacobian(x)
        assert y.shape == (model.n_outputs,) and jac.shape == (model.n_outputs, model.n_inputs)
        np.testing.assert_allclose(y, model.predict(x), rtol=1e-13, atol=1e-12)
        fd = np.empty_like(jac)
        for j in range(model.n_inputs):
            e = np.zeros(model.n_inputs)
            e[j] = step
            fd[:, j] = (model.predict(x + e) - model.predict(x - e)) / (2 * step)
        # Central differences: truncation ~ step^2 |f'''|, rounding ~ 1e-16 |y| / step.
        np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-7)
        yb, jb = model.input_jacobian_batch(x[None])
        np.testing.assert_allclose(jb[0], jac, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(yb[0], y, rtol=1e-13, atol=1e-12)


def test_jacobian_of_the_plant_sign():
    # Case 3: dy/du = 2u - 20 and case 4: 2u - 5, both negative on the box.
    for name, slope in (('case3_nominal_model', -20.0), ('case4_nominal_model', -5.0)):
        _, jac = load_model(name).input_jacobian([0.2, -0.1, 0.0])
        np.testing.assert_allclose(jac[0], [0.3, 0.6, slope], atol=1e-3)


@pytest.mark.parametrize('name', CONTROLLERS)
def test_controller_inverts_the_model(name):
    ctl = load_model(name, kind='nominal_controller')
    model = load_model(SPEC[name]['model'], kind='nominal_model')
    n_y = ctl.n_inputs - model.n_outputs
    X = box_points(ctl, 300, seed=4)
    u = ctl.predict_batch(X)
    assert np.all(u >= model.input_min[n_y:]) and np.all(u <= model.input_max[n_y:])
    y_next = model.predict_batch(np.hstack([X[:, :n_y], u]))
    # Tolerance from the recorded |NN_model(y, C(y, t)) - t| on 10,000 held-out box points.
    atol = 2.0 * np.array(ctl.training['test_model_target_max_abs'])
    assert np.all(atol < 2e-3)
    assert_within(y_next, X[:, n_y:], atol)
    # And through the true nominal equation (adds the model's own error).
    true_next = equations_at(SPEC[name]['model'], np.hstack([X[:, :n_y], u]))
    atol = 2.0 * np.array(ctl.training['test_target_max_abs'])
    assert_within(true_next, X[:, n_y:], atol)


def test_post_failure_bank_is_the_texts():
    # Section 6.2.2: 3-30-1, 2-20-1, 1-20-1 failure models; 3-20-1, 3-20-1, 3-10-1 controllers.
    layers = [[3, 30, 1], [2, 20, 1], [1, 20, 1], [3, 20, 1], [3, 20, 1], [3, 10, 1]]
    inputs = [['y(k)', 'y(k-1)', 'u(k)'], ['y(k)', 'u(k)'], ['u(k)']] + \
        [['y(k)', 'y(k-1)', 'y*(k+1)']] * 3
    for name, net, names in zip(POST_FAILURE, layers, inputs):
        kind = 'post_failure_' + name.rsplit('_', 1)[1]
        model = load_model(name, kind=kind, layers=net)
        assert model.kind == kind and list(model.inputs) == names
        assert SPEC[name]['model'] == 'case4_nominal_model'
    for i, name in enumerate(PF_CONTROLLERS, 1):
        assert SPEC[name]['failure_model'] == f'case4_post_failure_{i}_model'


def nominal_plus_failure(name, X3, nets=False):
    """The plant under failure ``name`` (a post-failure model) at rows [y(k), y(k-1), u(k)]:
    the true equations (nominal + failure), or the NN nominal model + the NN failure model."""
    nominal = SPEC[name]['model']
    cols = [SPEC[nominal]['inputs'].index(n) for n in SPEC[name]['inputs']]
    if nets:
        return (load_model(nominal).predict_batch(X3)
                + load_model(name).predict_batch(X3[:, cols]))
    return equations_at(nominal, X3) + equations_at(name, X3[:, cols])


@pytest.mark.parametrize('name', PF_MODELS)
def test_post_failure_model_predicts_its_failure(name):
    model = load_model(name, kind='post_failure_model')
    t = model.training
    assert t['equations'] == SPEC[name]['equations']
    assert t['nominal_equations'] == SPEC[SPEC[name]['model']]['equations']
    # Tolerance: twice the largest error against the failure equations alone that the training
    # run recorded on 10,000 held-out points of the same box.
    X = box_points(model, 300, seed=5)
    atol = 2.0 * np.array(t['test_max_abs'])
    assert np.all(atol < 1e-4)                        # against the outputs' range of ~1 to ~20
    assert_within(model.predict_batch(X), equations_at(name, X), atol)
    # NN nominal + NN failure against the true plant under failure, at [y(k), y(k-1), u(k)]:
    # that is the error against the fitted target (which holds the nominal model's error).
    X3 = box_points(load_model(SPEC[name]['model']), 300, seed=6)
    assert_within(nominal_plus_failure(name, X3, nets=True), nominal_plus_failure(name, X3),
                  2.0 * np.array(t['test_target_max_abs']))


@pytest.mark.parametrize('name', PF_CONTROLLERS)
def test_post_failure_controller_inverts_model_plus_failure(name):
    ctl = load_model(name, kind='post_failure_controller')
    failure = SPEC[name]['failure_model']
    nominal = load_model(SPEC[name]['model'], kind='nominal_model')
    # Reachable box targets: the plant under each failure is monotonic in u on [-1.5, 1.5]
    # (dy/du = 4, 2u - 5 - 0.05 y sin(u), 0.4u - 1.5), so y*(k+1) is reachable when it lies
    # between the outputs at u = -1.5 and u = 1.5 (post failure 3 cannot reach its whole box).
    X = box_points(ctl, 400, seed=7)
    ends = [nominal_plus_failure(failure, np.hstack([X[:, :2], np.full((len(X), 1), u)]),
                                 nets=True)[:, 0]
            for u in (nominal.input_min[2], nominal.input_max[2])]
    keep = (X[:, 2] >= np.minimum(*ends)) & (X[:, 2] <= np.maximum(*ends))
    assert keep.sum() > 300
    X = X[keep]
    u = ctl.predict_batch(X)
    assert np.all(np.abs(u) <= 1.5)
    X_next = np.hstack([X[:, :2], u])
    # (NN nominal + NN failure)(y, C(y, t)) = t, to twice the largest recorded error on 10,000
    # held-out reachable box targets; and through the true plant under failure.
    atol = 2.0 * np.array(ctl.training['test_model_target_max_abs'])
    assert np.all(atol < 1e-3)
    assert_within(nominal_plus_failure(failure, X_next, nets=True), X[:, 2:], atol)
    assert_within(nominal_plus_failure(failure, X_next), X[:, 2:],
                  2.0 * np.array(ctl.training['test_target_max_abs']))
    cl = ctl.training['closed_loop']
    assert cl['plant'] == [f'({a}) + ({b})' for a, b in zip(
        SPEC['case4_nominal_model']['equations'], SPEC[failure]['equations'])]
    assert cl['steps_outside_domain'] == 0


def test_post_failure_1_flips_the_gain():
    # Plant under post failure 1: 0.06 y(k)^2 + 4 u(k), dy/du = 4 against 2u - 5 nominally.
    X3 = np.array([[0.2, -0.1, u] for u in (-0.5, 0.0, 0.5)])
    y = nominal_plus_failure('case4_post_failure_1_model', X3, nets=True)[:, 0]
    np.testing.assert_allclose(np.diff(y), [2.0, 2.0], atol=1e-4)


@pytest.mark.parametrize('name', POST_FAILURE)
def test_post_failure_kinds_are_refused_elsewhere(name):
    kind = 'post_failure_' + name.rsplit('_', 1)[1]
    for other in nn_models.KINDS:
        if other != kind:
            with pytest.raises(ModelFileError, match=rf'kind: the file holds a {kind}, '
                               rf'expected a {other}'):
                load_model(name, kind=other)
    nominal = name.replace('post_failure_1', 'nominal').replace(
        'post_failure_2', 'nominal').replace('post_failure_3', 'nominal')
    with pytest.raises(ModelFileError, match=f'holds a {nominal.split("_", 1)[1]}'):
        load_model(nominal, kind=kind)


def test_shape_errors_and_read_only():
    model = load_model('case3_nominal_model')
    with pytest.raises(ValueError, match='expected'):
        model.predict([0.0, 0.0])
    with pytest.raises(ValueError, match='expected'):
        model.predict_batch(np.zeros(3))
    with pytest.raises(ValueError):
        model.weights[0][0, 0] = 1.0
    with pytest.raises(AttributeError):
        model.name = 'other'


def test_format_is_deterministic_and_round_trips(tmp_path):
    path = nn_models.MODELS_DIR / 'mimo_nominal_model.json'
    text = path.read_text()
    data = json.loads(text)
    assert data['format'] == FORMAT and data['version'] == VERSION
    assert format_model_json(data) == text          # the committed bytes are the writer's own
    copy_path = tmp_path / 'copy.json'
    copy_path.write_text(format_model_json(data))
    a, b = load_model(path), load_model(copy_path)
    for wa, wb in zip(a.weights + a.biases, b.weights + b.biases):
        np.testing.assert_array_equal(wa, wb)
    assert isinstance(a, NnModel)


# ------------------------------------------------------------------------------------------
# Refusals

def _good():
    return json.loads((nn_models.MODELS_DIR / 'case3_nominal_model.json').read_text())


def _set(path, value):
    def mutate(d):
        target = d
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
        return d
    return mutate


def _drop(key):
    def mutate(d):
        del d[key]
        return d
    return mutate


BAD_FILES = {
    'not_json': (b'{"format": "fda-nn-model", ', None, 'not JSON'),
    'empty': (b'', None, 'empty file'),
    'binary': (bytes(range(256)) * 4, None, 'not UTF-8'),
    'top_level_list': (b'[1, 2, 3]', '(top level)', 'JSON object'),
    'duplicate_key': (b'{"format": "fda-nn-model", "format": "x"}', 'format', 'duplicate'),
    'wrong_format': (_set(['format'], 'onnx'), 'format', 'fda-nn-model'),
    'version_2': (_set(['version'], 2), 'version', 'unsupported version 2'),
    'version_bool': (_set(['version'], True), 'version', 'unsupported'),
    'wrong_kind': (_set(['kind'], 'estimator'), 'kind', 'not one of'),
    'missing_field': (_drop('biases'), 'biases', 'missing field'),
    'extra_field': (_set(['pickle'], 'cos\nsystem'), 'pickle', 'unknown field'),
    'layers_zero': (_set(['layers'], [3, 0, 1]), 'layers', 'neuron counts'),
    'activation': (_set(['activation'], 'relu'), 'activation', 'not one of'),
    'input_count': (_set(['inputs'], ['y(k)', 'u(k)']), 'inputs', '2 names for a layer of 3'),
    'output_name_type': (_set(['outputs'], [7]), 'outputs', 'signal names'),
    'weight_rows': (lambda d: _set(['weights', 0], d['weights'][0][:-1])(d), 'weights[0]',
                    '29 entries where the layers need 30'),
    'weight_cols': (lambda d: _set(['weights', 1, 0], d['weights'][1][0] + [0.5])(d),
                    'weights[1][0]', '31 entries'),
    'bias_count': (_set(['biases'], [[0.0] * 30]), 'biases', 'expected a list of 2 arrays'),
    'nan_weight': (_set(['weights', 1, 0, 3], float('nan')), 'weights[1][0][3]', 'non-finite'),
    'inf_range': (_set(['output_max', 0], float('inf')), 'output_max[0]', 'non-finite'),
    'huge_int': (_set(['biases', 1, 0], 10 ** 400), 'biases[1][0]', 'non-finite'),
    'string_number': (_set(['biases', 0, 4], '0.5'), 'biases[0][4]', 'expected a number'),
    'bool_number': (_set(['input_min', 2], False), 'input_min[2]', 'expected a number'),
    'min_equals_max': (lambda d: _set(['input_min', 1], d['input_max'][1])(d), 'input_min[1]',
                       'not below input_max[1]'),
    'min_above_max': (_set(['output_min'], [1e6]), 'output_min[0]', 'not below'),
    'training_not_object': (_set(['training'], []), 'training', 'JSON object'),
}


@pytest.mark.parametrize('case', sorted(BAD_FILES))
def test_loader_refuses(tmp_path, case):
    content, fld, words = BAD_FILES[case]
    path = tmp_path / f'{case}.json'
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(json.dumps(content(_good())))
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    message = str(info.value)
    assert str(path) in message and words in message, message
    assert info.value.path == str(path)
    if fld is not None:
        assert f': {fld}: ' in message, message
        assert info.value.field == fld


def test_loader_refuses_on_request(tmp_path):
    path = tmp_path / 'ok.json'
    path.write_text(json.dumps(_good()))
    assert load_model(path, kind='nominal_model', layers=[3, 30, 1]).layers == (3, 30, 1)
    with pytest.raises(ModelFileError, match=r'ok\.json: kind: the file holds a nominal_model'):
        load_model(path, kind='nominal_controller')
    with pytest.raises(ModelFileError, match=r'ok\.json: layers: .*3-30-1.*expected 3-20-1'):
        load_model(path, layers=(3, 20, 1))
    with pytest.raises(ModelFileError, match='no such file'):
        load_model(tmp_path / 'absent.json')
    with pytest.raises(ModelFileError, match=r'no such file \(packaged models: case3'):
        load_model('no_such_model')
    with pytest.raises(ModelFileError, match='not a model name'):
        load_model('..')
    with pytest.raises(ModelFileError, match='cannot read'):
        load_model(tmp_path)                             # a folder
    with pytest.raises(ModelFileError, match=r'<dict>: format'):
        model_from_dict({'format': 'x'}, source='<dict>')


def test_files_hold_data_only():
    # Nothing in a model file can run: JSON with numbers and strings only, no code hooks.
    for name in NAMES:
        text = (nn_models.MODELS_DIR / f'{name}.json').read_text()
        assert '__' not in text and 'pickle' not in text
        data = json.loads(text)
        assert set(data) == set(nn_models.FIELDS)


# ------------------------------------------------------------------------------------------
# Training (torch)

TINY = {'samples': 200, 'test_samples': 200, 'regions': [1.0], 'optimizer': {'iterations': 15},
        'search': {'iterations': 20}, 'closed_loop': {'steps': 200}}


def test_tiny_training_is_deterministic(tmp_path):
    from fda_experiments.train_models import train_artifacts
    lines = []
    runs = []
    for folder in ('a', 'b'):
        runs.append(train_artifacts(tmp_path / folder, only=['case3_nominal_controller'],
                                    overrides=TINY, log=lines.append))
    # The controller's model was trained first (no file of it yet), then the controller.
    assert list(runs[0]) == ['case3_nominal_model', 'case3_nominal_controller']
    for name in runs[0]:
        a = (tmp_path / 'a' / f'{name}.json').read_bytes()
        assert a == (tmp_path / 'b' / f'{name}.json').read_bytes()
        model = load_model(tmp_path / 'a' / f'{name}.json', layers=(3, 30, 1))
        assert model.training['samples'] == 200
    t = runs[0]['case3_nominal_controller']['data']['training']
    assert t['search']['dropped'] == 0 and t['closed_loop']['steps'] == 200
    assert any('closed loop' in line for line in lines)
    other = train_artifacts(tmp_path / 'c', only=['case3_nominal_model'], seed=1,
                            overrides=TINY, log=lines.append)
    assert other['case3_nominal_model']['path'].read_bytes() != a


def test_search_drops_unreachable_targets():
    from fda_experiments.train_models import search_inputs
    model = load_model('case4_nominal_model')
    # y*(k+1) = 0.3 y + 0.6 y1 + u^2 - 5u reaches at most ~9.8 for u in [-1.5, 1.5].
    y_part = np.zeros((3, 2))
    u, ok = search_inputs(model, y_part, np.array([[0.1], [-2.0], [50.0]]))
    assert ok.tolist() == [True, True, False]
    np.testing.assert_allclose(model.predict_batch(np.hstack([y_part, u]))[:2, 0], [0.1, -2.0],
                               atol=1e-9)
    assert -1.5 <= u[2, 0] <= 1.5


def test_search_through_a_failure_model():
    from fda_experiments.train_models import search_inputs
    model = load_model('case4_nominal_model')
    failure = load_model('case4_post_failure_3_model')
    # Under post failure 3, y(k+1) = 0.3 y + 0.6 y1 + 0.2 u^2 - 1.5 u: -1.8 .. 2.7 at y = y1 = 0.
    y_part = np.zeros((3, 2))
    u, ok = search_inputs(model, y_part, np.array([[-1.0], [2.5], [-2.5]]), failure=failure)
    assert ok.tolist() == [True, True, False]
    np.testing.assert_allclose(0.2 * u[:2, 0] ** 2 - 1.5 * u[:2, 0], [-1.0, 2.5], atol=1e-4)
    assert u[2, 0] == pytest.approx(1.5)


def test_tiny_post_failure_training(tmp_path):
    from fda_experiments.train_models import train_artifacts
    runs = train_artifacts(tmp_path, only=['case4_post_failure_3_controller'], overrides=TINY,
                           log=lambda line: None)
    # The controller's nominal and failure models were trained first.
    assert list(runs) == ['case4_nominal_model', 'case4_post_failure_3_model',
                          'case4_post_failure_3_controller']
    sha = {n: hashlib.sha256(r['path'].read_bytes()).hexdigest() for n, r in runs.items()}
    pf = load_model(runs['case4_post_failure_3_model']['path'], kind='post_failure_model')
    assert pf.training['model_sha256'] == sha['case4_nominal_model']
    ctl = load_model(runs['case4_post_failure_3_controller']['path'],
                     kind='post_failure_controller', layers=(3, 10, 1))
    t = ctl.training
    assert t['model_sha256'] == sha['case4_nominal_model']
    assert t['failure_model_sha256'] == sha['case4_post_failure_3_model']
    # Part of the box is out of reach under post failure 3 (y*(k+1) - 0.3 y - 0.6 y1 < -1.8).
    assert 0 < t['search']['dropped'] < 40 and t['search']['kept'] + t['search']['dropped'] == 200


def _spec_with(tmp_path, name, **changes):
    raw = yaml.safe_load(SPEC_PATH.read_text())
    raw['artifacts'][name].update(changes)
    path = tmp_path / 'training.yaml'
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.parametrize('name, changes, fld', [
    ('case4_post_failure_1_controller', {'failure_model': 'case4_nominal_model'},
     'failure_model'),
    ('case4_post_failure_1_controller', {'model': 'case3_nominal_model'}, 'failure_model'),
    ('case4_nominal_controller', {'failure_model': 'case4_post_failure_1_model'},
     'failure_model'),
    ('case4_post_failure_2_model', {'inputs': ['y(k)', 'u2(k)']}, 'inputs'),
    ('case4_post_failure_2_model', {'model': 'case4_nominal_controller'}, 'model'),
    ('case4_post_failure_3_model', {'equations': ['-0.8*u(k']}, 'equations[0]'),
    ('case4_post_failure_3_model', {'layers': [1, 20, 2], 'outputs': ['a', 'b'],
                                    'equations': ['u(k)', 'u(k)']}, 'outputs'),
])
def test_spec_refuses_bad_post_failure_entries(tmp_path, name, changes, fld):
    from fda_experiments.train_models import TrainingSpecError, load_spec
    with pytest.raises(TrainingSpecError, match=rf'artifacts\.{name}\.{re.escape(fld)}: '):
        load_spec(_spec_with(tmp_path, name, **changes))


def test_equation_reader_matches_the_spec():
    from fda_experiments.train_models import evaluate_equations
    X = np.array([[0.5, -0.25, 0.1]])
    expected = 0.3 * 0.5 + 0.6 * -0.25 + 0.1 ** 2 - 20 * 0.1
    got = evaluate_equations(SPEC['case3_nominal_model']['equations'], ['y(k)', 'y(k-1)', 'u(k)'],
                             X)
    assert got[0, 0] == pytest.approx(expected, rel=1e-15)
    np.testing.assert_allclose(got, equations_at('case3_nominal_model', X), rtol=1e-15)


def test_spec_is_complete():
    assert list(SPEC) == NAMES
    for name in CONTROLLERS + PF_MODELS + PF_CONTROLLERS:
        assert SPEC[SPEC[name]['model']]['kind'] == 'nominal_model'
    for name in PF_CONTROLLERS:
        assert SPEC[SPEC[name]['failure_model']]['kind'] == 'post_failure_model'


def test_trajectory_sampling(tmp_path):
    from fda_experiments.train_models import train_artifacts
    result = train_artifacts(tmp_path, only=['case3_nominal_model'],
                             overrides={**TINY, 'sampling': 'trajectory'}, log=lambda line: None)
    model = load_model(result['case3_nominal_model']['path'])
    assert model.training['sampling'] == 'trajectory'
    # Simulating the plant with random u spreads y far beyond the box (the reason for 'box').
    assert model.input_min[0] < -5 and model.input_max[0] > 5
    np.testing.assert_array_equal(model.input_min[2:], model.input_min[2:].clip(-1.5))
