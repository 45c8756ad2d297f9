"""NN nominal model and controller of a recorded plant (fda_experiments.identify_nn, and
identify.sh --model nn): against a known nonlinear system, the files loaded back by the
regulator's nominal controller and a lock-step run of a scenario that uses them."""
import math
import pathlib

import numpy as np
import yaml
from fda_bringup.scenario import parse_scenario
from fda_bringup.simulate import simulate
from fda_experiments import identify_bridge as ib
from fda_experiments.identify_nn import NnPredictor, fit_nn_controller, fit_nn_model

ROOT = pathlib.Path(__file__).resolve().parents[2]


def truth(y0, y1, u):
    """A damped nonlinear second-order system: y(k+1) = 1.6 y(k) - 0.7 y(k-1) + 0.3 tanh(u)."""
    return 1.6 * y0 - 0.7 * y1 + 0.3 * math.tanh(u)


def record(n=1500, seed=1):
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-2.0, 2.0, size=n // 8 + 1), 8)[:n]
    y = np.zeros(n)
    for k in range(1, n - 1):
        y[k + 1] = truth(y[k], y[k - 1], u[k])
    return y, u


def test_the_nn_model_learns_the_nonlinear_system_and_its_controller_inverts_it():
    y, u = record()
    data = fit_nn_model([(y[:1000], u[:1000])], 2, hidden=8, seed=0)
    model = NnPredictor(data)
    assert data['inputs'] == ['y(k)', 'y(k-1)', 'u(k)'] and data['kind'] == 'nominal_model'
    one_step = model.predict(y[1000:], u[1000:]) - y[1002:]      # predictions of y(1002 ...)
    assert np.sqrt(np.mean(one_step ** 2)) < 0.01 * np.ptp(y)
    ctl = fit_nn_controller(data, [(y[:1000], u[:1000])], hidden=8, seed=0)
    assert ctl['inputs'] == ['y(k)', 'y(k-1)', 'y*(k+1)'] and ctl['kind'] == 'nominal_controller'
    # the controller's u, through the true system, lands near the target it was asked for
    from fda_core.nn_models import model_from_dict
    c = model_from_dict(ctl, source='ctl')
    errors = []
    for k in range(1000, 1400):
        target = y[k + 1] + 0.3 * (y[k + 1] - y[k])
        uk = c.predict(np.array([y[k], y[k - 1], target]))[0]
        errors.append(truth(y[k], y[k - 1], uk) - target)
    assert np.sqrt(np.mean(np.square(errors))) < 0.02 * np.ptp(y)


def test_identify_nn_writes_files_a_scenario_runs_on(tmp_path):
    y, u = record(n=1200)
    result = ib.identify_records([(y, u)], dt=0.02, kind='nn', hidden=8)
    written = ib.write_outputs(tmp_path, result, dt=0.02,
                               provenance={'bags': ['x'], 'split': ib.SPLIT, 'samples': 1200})
    params = yaml.safe_load(written['params'].read_text())
    assert params['regulator.nominal'] == 'nn'
    assert pathlib.Path(params['regulator.nominal_model']).is_file()
    assert result['held_out'][0]['free_run_percent'] < 5.0
    # the true system as the simulated plant, known to the regulator only through the files:
    # nominal control of the identified NN tracks a slow sinusoid
    text = ('steps: 400\nplant: {model: expression, params: {dt: 0.02}, equations: '
            "['1.6*y(k) - 0.7*y(k-1) + 0.3*tanh(u(k))'], u_limits: [-2, 2]}\n"
            "reference: {r: '0.4*sin(2*pi*k/200)', a: [0.6, 0.2]}\n"
            'regulator: {law: nominal, a: 5.0}\n')
    overrides = {k: v for k, v in params.items() if k.startswith('regulator.')}
    scenario = parse_scenario(text, overrides=overrides)
    out = simulate(scenario)
    error = out['y_desired'][100:, 0] - out['y'][100:, 0]
    assert np.sqrt(np.mean(error ** 2)) < 0.05 * np.ptp(out['y_desired'][100:, 0])
