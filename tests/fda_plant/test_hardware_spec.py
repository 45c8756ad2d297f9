"""The scenario block hardware (fda_plant.spec.HardwareSpec) and the arx plant model: what
stands for the plant in --hardware mode, every bad field named with the file."""
import pathlib

import pytest
from fda_bringup.scenario import dump_scenario, load_scenario, parse_scenario
from fda_core.errors import ScenarioError

ROOT = pathlib.Path(__file__).resolve().parents[2]
PENDULUM_SCENARIO = ROOT / 'scenarios' / 'own_pendulum_added_friction.yaml'
BRIDGE = (ROOT / 'config' / 'bridges' / 'pendulum.yaml').resolve()
ARX = 'plant: {model: arx, params: {dt: 0.02, a1: 1.9, a2: -0.95, b: 0.09, c: -0.001}}\n'


def test_a_motor_scenario_runs_against_the_motor_bridge_and_its_driver():
    s = load_scenario(ROOT / 'scenarios' / 's5_1_sinusoid.yaml')
    assert (s.hardware.bridge, s.hardware.driver, s.hardware.available) == ('', 'dc_motor', True)
    assert not parse_scenario('steps: 3\n').hardware.available     # a narma plant: no bridge


def test_the_pendulum_scenario_names_its_bridge_relative_to_itself_and_dumps_it_absolute():
    s = load_scenario(PENDULUM_SCENARIO)
    assert s.hardware.bridge == str(BRIDGE) and s.hardware.driver == 'pendulum'
    assert s.hardware.driver_params['friction_onset'] == 10.0
    again = parse_scenario(dump_scenario(s), path='/elsewhere/scenario.yaml')
    assert again.hardware == s.hardware


def test_the_arx_plant_takes_signed_coefficients_and_is_inverted_as_a_linear_model():
    s = parse_scenario(ARX + 'regulator: {law: tde, nominal: sliding}\n')
    model = s.plant.make_model()
    # F = 1.9*10 - 0.95*8 - 0.001 = 11.399, G = 0.09
    assert model.free_response([10.0, 8.0, 0.0, 0.0])[0] == pytest.approx(11.399, abs=1e-12)
    assert model.input_gain([0.0] * 4)[0, 0] == 0.09 and s.plant.dt == 0.02


@pytest.mark.parametrize('text, field', [
    ('plant: {model: arx, params: {b: 0.0}}\n', 'plant.params'),
    ('plant: {model: arx, params: {dt: -0.02}}\n', 'plant.params.dt'),
    (ARX + 'hardware: {bridge: no_such_file.yaml}\n', 'hardware.bridge'),
    (ARX + f'hardware: {{bridge: {BRIDGE}, driver: robot}}\n', 'hardware.driver'),
    (ARX + f'hardware: {{bridge: {BRIDGE}, driver: dc_motor}}\n', 'hardware.driver'),
    (ARX + f'hardware: {{bridge: {BRIDGE}, driver: pendulum, driver_params: {{mas: 1}}}}\n',
     'hardware.driver_params.mas'),
    (ARX + f'hardware: {{bridge: {BRIDGE}, driver: pendulum, '
     'driver_params: {torque_gain: 1.5}}\n', 'hardware.driver_params.torque_gain'),
    (ARX + f'hardware: {{bridge: {BRIDGE}, driver: pendulum, '
     'driver_params: {length: 0}}\n', 'hardware.driver_params.length'),
    (ARX + f'hardware: {{bridge: {BRIDGE}, driver: pendulum, driver_params: {{}}, x: 1}}\n',
     'hardware.x'),
])
def test_a_bad_field_is_named_with_the_file(text, field):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, path='my.yaml')
    assert err.value.field == field and err.value.path == 'my.yaml'


def test_an_error_inside_the_bridge_file_names_that_file(tmp_path):
    bad = tmp_path / 'bridge.yaml'
    bad.write_text('bridge: {outputs: [{joint: j}], inputs: [{limits: [1, 0]}]}\n')
    with pytest.raises(ScenarioError) as err:
        parse_scenario(ARX + 'hardware: {bridge: bridge.yaml}\n', path=str(tmp_path / 's.yaml'))
    assert err.value.path == str(bad) and 'limits' in err.value.field
