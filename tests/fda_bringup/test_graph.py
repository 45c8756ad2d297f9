"""The node graph of a run (fda_bringup.graph): which nodes, and where their processes run."""
import pytest
from fda_bringup.graph import cpu_affinity, graph_nodes
from fda_plant.spec import HardwareSpec

HARDWARE = graph_nodes(diagnosis=False, hardware=HardwareSpec())
SIMULATED = graph_nodes(diagnosis=True)


def test_hardware_mode_is_bridge_and_driver_in_place_of_the_plant():
    names = [n.name for n in HARDWARE]
    assert 'plant' not in names and {'motor_bridge', 'motor_driver'} <= set(names)
    without_driver = graph_nodes(diagnosis=False, hardware=HardwareSpec(), driver=False)
    assert without_driver[-1].name == 'motor_bridge'
    assert 'diagnosis' in [n.name for n in SIMULATED]


@pytest.mark.parametrize('nodes,path', [
    (HARDWARE, {'motor_driver', 'motor_bridge', 'regulator'}),
    (SIMULATED, {'plant', 'regulator'}),
])
def test_auto_pins_the_command_path_to_the_highest_cpu_and_the_rest_elsewhere(nodes, path):
    plan = cpu_affinity(nodes, 'auto', cpus={0, 1, 2, 3})
    assert set(plan) == {n.name for n in nodes}
    assert {name for name, cpus in plan.items() if cpus == {3}} == path
    assert all(plan[n.name] == {0, 1, 2} for n in nodes if n.name not in path)


def test_a_named_cpu_takes_the_command_path_and_one_cpu_pins_nothing():
    plan = cpu_affinity(HARDWARE, '0', cpus={0, 1})
    assert plan['regulator'] == {0} and plan['recorder'] == {1} and plan['detector'] == {1}
    assert cpu_affinity(HARDWARE, 'auto', cpus={5}) is None
    assert cpu_affinity(HARDWARE, 'off', cpus={0, 1}) is None
    # one CPU named explicitly: every node shares it
    assert set(map(frozenset, cpu_affinity(HARDWARE, '5', cpus={5}).values())) == {
        frozenset({5})}


@pytest.mark.parametrize('setting,match', [('7', 'CPU 7 is not available'),
                                           ('fast', 'expected auto, off or a CPU number')])
def test_a_bad_setting_names_the_option(setting, match):
    with pytest.raises(ValueError, match=match) as err:
        cpu_affinity(HARDWARE, setting, cpus={0, 1})
    assert str(err.value).startswith('--cpu-affinity')


def test_a_bridge_file_puts_the_generic_bridge_and_its_driver_in_place_of_the_plant():
    import pathlib

    from fda_bringup.graph import driver_topics, hardware_params
    from fda_bringup.scenario import load_scenario
    root = pathlib.Path(__file__).resolve().parents[2]
    scenario = load_scenario(root / 'scenarios' / 'own_pendulum_added_friction.yaml')
    names = [n.name for n in graph_nodes(diagnosis=False, hardware=scenario.hardware)]
    assert 'plant' not in names and {'bridge', 'pendulum_driver'} <= set(names)
    params = hardware_params(scenario, scenario_file='scenario.yaml', driver=True)
    assert params['bridge']['ros__parameters'] == {
        'config': str((root / 'config' / 'bridges' / 'pendulum.yaml').resolve())}
    driver = params['pendulum_driver']['ros__parameters']
    assert driver['rate'] == 50.0 and driver['seed'] == 0       # the file's 0.02 s period
    assert driver['friction_onset'] == 10.0 and driver['coulomb_added'] == 1.5
    assert 'pendulum_driver' not in hardware_params(scenario, scenario_file='s', driver=False)
    assert driver_topics(scenario.hardware) == [
        'joint_states=sensor_msgs/msg/JointState',
        'effort_controller/commands=std_msgs/msg/Float64MultiArray']
