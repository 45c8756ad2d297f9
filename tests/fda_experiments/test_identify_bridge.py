"""Identification of a bridged plant (fda_experiments.identify_bridge), its pure part: the
excitation block of a bridge file, the fit of recorded records against a known system, the
threshold by hand, and the files it writes read back by the scenario loader."""
import math
import pathlib

import numpy as np
import pytest
import yaml
from fda_bringup.scenario import load_scenario
from fda_core.errors import ScenarioError
from fda_experiments import identify_bridge as ib
from fda_experiments.arx import ArxModel

ROOT = pathlib.Path(__file__).resolve().parents[2]
PENDULUM = ROOT / 'config' / 'bridges' / 'pendulum.yaml'
BRIDGE = """\
bridge:
  outputs: [{joint: j, field: position, units: deg}]
  inputs: [{name: torque, units: N*m, limits: [-4.0, 4.0]}]
  period: 0.02
"""
# a lightly damped second-order system: poles 0.95 +- 0.2j (|z| = 0.97)
TRUE = ArxModel(a=np.array([1.9, -0.9425]), b=np.array([[0.05]]), c=0.01)


def test_the_pendulum_file_excites_within_its_torque_limits():
    spec = ib.excitation_spec(PENDULUM)
    assert (spec.kind, spec.amplitude, spec.hold, spec.period) == ('prbs', 2.0, 20, 0.02)
    assert spec.limits == (-4.0, 4.0)


@pytest.mark.parametrize('block, field', [
    ('', 'excitation'),
    ('excitation: {kind: prbs}\n', 'excitation.amplitude'),
    ('excitation: {amplitude: 3.0, mean: 2.0}\n', 'excitation.amplitude'),
    ('excitation: {amplitude: 1.0, kind: chirp}\n', 'excitation.kind'),
    ('excitation: {amplitude: 1.0, hold: 0}\n', 'excitation.hold'),
    ('excitation: {amplitude: 1.0, kind: multisine, f_max: 40.0}\n', 'excitation.f_max'),
    ('excitation: {amplitude: 1.0, band: 2}\n', 'excitation.band'),
])
def test_a_bad_excitation_block_names_the_file_and_the_field(tmp_path, block, field):
    path = tmp_path / 'plant.yaml'
    path.write_text(BRIDGE + block)
    with pytest.raises(ScenarioError) as err:
        ib.excitation_spec(path)
    assert err.value.path == str(path) and err.value.field == field


def records(n=3000, noise=0.0, seeds=(1,)):
    out = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        u = np.repeat(rng.choice([-2.0, 2.0], size=n // 10 + 1), 10)[:n]
        y = TRUE.free_run(np.zeros(2), u) + noise * rng.standard_normal(n)
        out.append((y, u))
    return out


def test_the_fit_recovers_a_known_second_order_system_from_two_records():
    result = ib.fit_records(records(seeds=(1, 2)), noise=False)
    model = result['model']
    assert model.na == 2
    np.testing.assert_allclose(model.a, TRUE.a, atol=1e-9)
    assert model.b[0, 0] == pytest.approx(0.05, abs=1e-9) and model.c == pytest.approx(0.01)
    assert all(h['free_run_rms'] < 1e-6 for h in result['held_out'])


def test_under_noise_the_held_out_free_run_stays_within_a_per_cent_of_the_range():
    result = ib.fit_records(records(noise=0.02))
    # from the third differences, which also hold the system's own jerk at each switch of
    # the input (one sample in ten here): a little high
    assert result['noise_std'] == pytest.approx(0.02, rel=0.25)
    assert result['model'].na == 2
    assert result['held_out'][0]['free_run_percent'] < 1.0


def test_the_threshold_by_hand():
    # y(k+1) = y(k) + u(k) exactly, but for one sample 0.5 off: residuals 0 except one 0.5;
    # the windowed mean over 5 peaks at 0.1, times the margin 1.5 = 0.15
    model = ArxModel(a=np.array([1.0]), b=np.array([[1.0]]), c=0.0)
    u = np.ones(20)
    y = np.arange(20.0)
    y[10:] += 0.5
    res = ib.residual_threshold([(y, u)], model, window=5, margin=1.5)
    assert res['windowed_max'] == pytest.approx(0.1) and res['threshold'] == pytest.approx(0.15)
    assert res['samples'] == 19


def test_the_written_files_set_the_scenario_the_regulator_runs(tmp_path):
    recs = records(noise=0.01)
    result = ib.identify_records(recs, dt=0.02)
    written = ib.write_outputs(tmp_path, result, dt=0.02,
                               provenance={'bags': ['x'], 'split': ib.SPLIT, 'samples': 3000})
    params = yaml.safe_load(written['params'].read_text())
    scenario = load_scenario(ROOT / 'scenarios' / 'own_pendulum_added_friction.yaml',
                             overrides=params)
    assert scenario.plant.model == 'arx'
    assert scenario.plant.params['a1'] == pytest.approx(result['model'].a[0])
    assert scenario.detector.threshold == pytest.approx(result['residuals']['threshold'])
    block = yaml.safe_load(written['model'].read_text())['plant']
    assert block['model'] == 'arx' and block['params']['dt'] == 0.02
    assert all(p.exists() for p in written['plots'])
    assert 'free run' in written['report'].read_text() and not math.isnan(
        result['held_out'][0]['free_run_rms'])
