"""The generic bridge (fda_plant.bridge.ChannelBridge) and its channels and params loader
(fda_plant.bridge_channels): units, samples of several joints or of an array, per-channel
guards, the safe command, staleness, command loss, config errors, and the motor bridge as one
configuration of it."""
import math

import numpy as np
import pytest
from fda_core.codes import MODE_COMMANDED, MODE_HELD, MODE_NO_COMMAND, MODE_SAFE
from fda_core.errors import FdaError, ScenarioError
from fda_plant.bridge import BridgeConfig, ChannelBridge, MotorBridge
from fda_plant.bridge_channels import (ChannelBridgeConfig, ChannelError, InputChannel,
                                       OutputChannel, load_bridge_config, unit_size)
from fda_plant.motor import RPM

PERIOD = 0.01


def vector_bridge(outputs, inputs=None, **kwargs):
    inputs = inputs or [InputChannel(limits=(-1.0, 1.0))]
    config = ChannelBridgeConfig(outputs=outputs, inputs=inputs, period=PERIOD, **kwargs)
    return ChannelBridge(config, start_s=0.0)


def two_inputs(**kwargs):
    """u0 in [-1, 1] at 10 /s (0.1 per period), to element 1; u1 in [2, 50], no slew, to
    element 0 as 2 u1 + 1."""
    return vector_bridge([OutputChannel(joint='a')], [
        InputChannel(index=1, limits=(-1.0, 1.0), slew_rate=10.0, units='N·m'),
        InputChannel(index=0, limits=(2.0, 50.0), scale=2.0, offset=1.0, units='V')],
        **kwargs)


# -- units -------------------------------------------------------------------------------------
@pytest.mark.parametrize('field, raw_units, units, raw, expected', [
    ('velocity', '', 'rpm', 1.0, 60.0 / (2.0 * math.pi)),       # 1 rad/s = 60/2π rpm
    ('velocity', '', 'rad_s', 2.5, 2.5),
    ('velocity', '', 'deg/s', 1.0, 180.0 / math.pi),
    ('velocity', '', 'deg_s', math.pi, 180.0),
    ('velocity', '', 'rev/s', 4.0 * math.pi, 2.0),
    ('position', '', 'deg', 1.0, 180.0 / math.pi),              # 1 rad = 180/π deg
    ('position', '', 'rev', math.pi, 0.5),
    ('position', 'm', 'mm', 0.25, 250.0),                       # a prismatic joint
    ('velocity', 'm_s', 'km/h', 10.0, 36.0),
    ('effort', '', 'mN·m', 0.5, 500.0),
    ('effort', '', 'Nm', 0.5, 0.5),
    ('effort', 'N', 'kN', 2500.0, 2.5),
    ('effort', '', '', 0.75, 0.75),                             # no units: the SI one
])
def test_a_channel_converts_the_fields_si_unit_to_its_units(field, raw_units, units, raw,
                                                            expected):
    channel = OutputChannel(joint='j', field=field, raw_units=raw_units, units=units)
    assert channel.convert(raw) == pytest.approx(expected, rel=1e-15)
    assert channel.gain == pytest.approx(expected / raw, rel=1e-15)


def test_the_rpm_conversion_is_the_motor_bridges_to_the_last_bit():
    assert unit_size('rpm', si='rad/s') == RPM
    channel = OutputChannel(joint='motor_joint', units='rpm')
    for w in np.random.default_rng(0).normal(0.0, 300.0, 1000):
        assert channel.convert(float(w)) == float(w) / RPM


def test_an_explicit_scale_and_offset_replace_the_table():
    channel = OutputChannel(joint='j', field='effort', units='A', scale=0.5, offset=1.0)
    assert channel.convert(4.0) == 3.0 and channel.gain == 0.5
    deg = OutputChannel(joint='j', field='position', units='deg', offset=-90.0)
    assert deg.convert(math.pi / 2) == pytest.approx(0.0, abs=1e-12)
    assert InputChannel(limits=(0, 1), scale=-2.0, offset=5.0).to_raw(1.5) == 2.0


@pytest.mark.parametrize('kwargs, field', [
    (dict(joint='j', units='furlong'), 'units'),
    (dict(joint='j', field='position', units='rpm'), 'units'),   # rad to rpm: no such thing
    (dict(joint='j', field='speed'), 'field'),
    (dict(joint=''), 'joint'),
    (dict(joint='j', raw_units='N'), 'raw_units'),               # a velocity is not in N
    (dict(joint='j', scale=0.0), 'scale'),
    (dict(joint='j', offset=math.nan), 'offset'),
    (dict(source='bus', joint='j'), 'source'),
    (dict(source='array', index=-1), 'index'),
    (dict(source='array', joint='j'), 'joint'),
    (dict(source='array', index=0, raw_units='furlong'), 'raw_units'),
])
def test_a_bad_output_channel_is_a_value_error_naming_the_field(kwargs, field):
    with pytest.raises(ChannelError) as info:
        OutputChannel(**kwargs)
    assert info.value.field == field and str(info.value).startswith(f'{field}: ')
    assert isinstance(info.value, ValueError) and isinstance(info.value, FdaError)


def test_a_unit_error_names_the_channel_and_what_it_can_convert():
    with pytest.raises(ValueError, match=r"units: 'wheel': cannot convert rad/s to 'furlong'; "
                                         r"from rad/s: rad/s, rpm, deg/s"):
        OutputChannel(joint='wheel', units='furlong')


# -- samples -----------------------------------------------------------------------------------
def test_a_joint_state_of_two_joints_is_one_sample_of_the_y_vector():
    b = vector_bridge([OutputChannel(joint='arm', field='position', units='deg'),
                       OutputChannel(joint='wheel', field='velocity', units='rpm'),
                       OutputChannel(joint='arm', field='effort', units='N·m')])
    y = b.on_joint_state(['wheel', 'other', 'arm'], stamp_s=0.0, position=[9.0, 9.0, 0.5],
                         velocity=[2.0, 9.0, 9.0], effort=[9.0, 9.0, -1.25])
    assert y.shape == (3,) and b.step == 0 and b.counters.samples == 1
    np.testing.assert_allclose(y, [0.5 * 180.0 / math.pi, 2.0 * 60.0 / (2 * math.pi), -1.25],
                               rtol=1e-15)
    np.testing.assert_array_equal(b.y, y)
    # one joint absent: no sample, counted, and the staleness clock not refreshed
    assert b.on_joint_state(['arm'], stamp_s=0.01, position=[0.1], velocity=[0.0],
                            effort=[0.0]) is None
    c = b.counters
    assert c.missing_joint == 1 and "'wheel' not in ['arm']" in c.reasons['missing_joint']
    # a field the message lacks (effort empty) or a NaN in it: no sample either
    assert b.on_joint_state(['arm', 'wheel'], stamp_s=0.02, position=[0.1, 0.0],
                            velocity=[0.0, 1.0]) is None
    assert b.on_joint_state(['arm', 'wheel'], stamp_s=0.03, position=[math.nan, 0.0],
                            velocity=[0.0, 1.0], effort=[0.0, 0.0]) is None
    assert c.nonfinite_values == 2 and c.nonfinite_velocity == 2
    assert c.reasons['nonfinite_values'] == "position of 'arm' is nan"
    assert b.step == 0 and c.samples == 1 and b.last_data == 0.0
    with pytest.raises(FdaError, match='reads joint channels'):
        b.on_array([1.0], stamp_s=0.04)


def test_a_float64_multi_array_is_one_sample_of_its_elements():
    b = vector_bridge([OutputChannel(source='array', index=2, raw_units='rad', units='deg'),
                       OutputChannel(source='array', index=0),
                       OutputChannel(source='array', index=0, scale=-2.0, offset=1.0)])
    y = b.on_array([1.5, 9.0, math.pi], stamp_s=0.0)
    np.testing.assert_allclose(y, [180.0, 1.5, -2.0], rtol=1e-15)
    assert b.on_array([1.5, 9.0], stamp_s=0.01) is None          # no element 2
    assert b.on_array([math.inf, 9.0, 0.0], stamp_s=0.02) is None
    assert b.on_array([1e308, 9.0, 0.0], stamp_s=0.03) is None    # overflows the scale
    c = b.counters
    assert c.short_array == 1 and 'element 2, the array has 2' in c.reasons['short_array']
    assert c.nonfinite_values == 2 and c.reasons['nonfinite_values'].startswith('element 0 is')
    assert b.step == 0 and c.samples == 1
    with pytest.raises(FdaError, match='reads array channels'):
        b.on_joint_state(['j'], stamp_s=0.04, velocity=[0.0])


# -- commands ----------------------------------------------------------------------------------
def test_each_input_channel_is_clamped_and_slewed_on_its_own():
    b = two_inputs()
    np.testing.assert_array_equal(b.applied, [0.0, 2.0])       # 0 clamped into [2, 50]
    # u0 5 -> clamped to 1 -> slewed to 0.1; u1 100 -> 50, raw 2*50+1 = 101 at element 0
    np.testing.assert_allclose(b.command([5.0, 100.0], now_s=0.0), [101.0, 0.1])
    np.testing.assert_allclose(b.applied, [0.1, 50.0])
    # u0 -5 -> -1 -> 0.1 - 0.1 = 0; u1 20 -> 20, raw 41
    np.testing.assert_allclose(b.command([-5.0, 20.0], now_s=0.01), [41.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(b.command([-5.0, 20.0], now_s=0.02), [41.0, -0.1])
    np.testing.assert_allclose(b.command([0.05, 1.0], now_s=0.03), [5.0, 0.0],   # 2*2+1
                               atol=1e-15)
    assert b.counters.clamped == 4 and b.counters.rate_limited == 4
    assert b.counters.commands == 4


@pytest.mark.parametrize('bad', [[0.5, math.nan], [math.inf, 30.0], [0.5], [0.5, 30.0, 1.0]])
def test_one_bad_element_sends_the_safe_command_on_every_channel(bad):
    zero = two_inputs(safe_command='zero')
    zero.command([0.05, 30.0], now_s=0.0)
    np.testing.assert_allclose(zero.command(bad, now_s=0.01), [5.0, 0.0])   # u = [0, 2]
    np.testing.assert_array_equal(zero.applied, [0.0, 2.0])
    c = zero.counters
    assert c.safe_commands == 1 and c.nonfinite_commands + c.malformed_commands == 1
    reason = c.reasons.get('nonfinite_commands') or c.reasons['malformed_commands']
    assert ('u[' in reason) if len(bad) == 2 else (f'{len(bad)} elements for 2' in reason)
    hold = two_inputs(safe_command='hold')
    hold.command([0.05, 30.0], now_s=0.0)
    np.testing.assert_allclose(hold.command(bad, now_s=0.01), [61.0, 0.05])
    np.testing.assert_allclose(hold.applied, [0.05, 30.0])


def test_the_vector_bridge_goes_stale_and_sends_the_safe_command_on_every_channel():
    b = two_inputs(stale_periods=5)
    assert b.check_stale(0.051) and b.stale_command(0.052) is None     # no sample yet
    y = b.on_joint_state(['a'], stamp_s=0.06, velocity=[1.0])
    assert y.tolist() == [1.0] and not b.stale and b.counters.recoveries == 1
    b.command([0.05, 30.0], now_s=0.061)
    assert not b.check_stale(0.109)
    np.testing.assert_allclose(b.stale_command(0.1101), [5.0, 0.0])
    assert b.stale_since == 0.1101 and b.counters.stale_events == 2
    np.testing.assert_allclose(b.command([0.05, 30.0], now_s=0.12), [5.0, 0.0])
    b.on_joint_state(['a'], stamp_s=0.2, velocity=[1.0])                # data back
    assert b.command_mode == MODE_SAFE and b.counters.safe_samples == 1
    np.testing.assert_allclose(b.command([0.05, 30.0], now_s=0.21), [61.0, 0.05])
    assert b.counters.recoveries == 2 and b.counters.safe_commands == 2


def test_the_vector_bridge_sends_the_safe_command_while_commands_are_lost():
    b = two_inputs(command_timeout_periods=5, stale_periods=1000)
    b.on_joint_state(['a'], stamp_s=0.0, velocity=[0.0])
    assert b.command([0.05, 30.0], now_s=0.005, step=0) is None        # held for the sample
    assert b.lost_command(1.0) is None
    b.on_joint_state(['a'], stamp_s=0.0099, velocity=[0.0])
    assert b.step == 0 and b.command_mode == MODE_NO_COMMAND
    np.testing.assert_allclose(b.release_first(0.010), [61.0, 0.05])
    assert b.release_first(0.0101) is None
    assert b.lost_command(0.059) is None and not b.command_lost
    np.testing.assert_allclose(b.lost_command(0.061), [5.0, 0.0])
    assert b.command_lost and b.lost_command(0.071) is not None
    assert b.counters.command_losses == 1
    b.on_joint_state(['a'], stamp_s=0.075, velocity=[0.0])
    assert b.step == 1 and b.command_mode == MODE_SAFE
    np.testing.assert_allclose(b.command([0.05, 30.0], now_s=0.08, step=1), [61.0, 0.05])
    assert not b.command_lost and b.counters.command_recoveries == 1
    b.on_joint_state(['a'], stamp_s=0.085, velocity=[0.0])
    assert b.command_mode == MODE_COMMANDED
    b.on_joint_state(['a'], stamp_s=0.095, velocity=[0.0])             # step 2 unanswered
    assert b.command_mode == MODE_HELD and b.counters.deadline_misses == 1
    np.testing.assert_allclose(b.shutdown_command(), [5.0, 0.0])


# -- the motor ---------------------------------------------------------------------------------
def motor_events(rng, n):
    """A random sequence of what a motor bridge sees: samples (some without the joint or with
    a NaN), commands for this step, an older one, none, NaN or huge, timer checks, the first
    command's release, and pauses long enough for stale data and command losses."""
    t, events = 0.0, []
    for _ in range(n):
        t += float(rng.choice([0.0, 0.002, 0.01, 0.011, 0.03, 0.2]))
        kind = rng.choice(['sample', 'command', 'timer', 'release'], p=[0.35, 0.4, 0.2, 0.05])
        if kind == 'sample':
            w = float(rng.choice([rng.normal(0, 200), math.nan]))
            names = ['motor_joint'] if rng.random() < 0.9 else ['other']
            events.append(('sample', names, [w], t))
        elif kind == 'command':
            u = float(rng.choice([rng.uniform(-120, 120), math.nan, math.inf, 1e300]))
            events.append(('command', u, t, int(rng.integers(-2, 2))))
        else:
            events.append((kind, t))
    return events


@pytest.mark.parametrize('seed', range(4))
def test_the_motor_bridge_is_the_generic_bridge_configured_as_the_motor(seed):
    config = BridgeConfig(units='rpm', v_min=-12.0, v_max=90.0, rate_limit=500.0,
                          stale_periods=4, command_timeout_periods=6,
                          safe_command='hold' if seed % 2 else 'zero')
    motor = MotorBridge(config, start_s=0.0)
    generic = ChannelBridge(ChannelBridgeConfig(
        outputs=[OutputChannel(joint='motor_joint', field='velocity', units='rpm')],
        inputs=[InputChannel(index=0, limits=(-12.0, 90.0), slew_rate=500.0, units='V',
                             name='voltage')],
        period=0.01, stale_periods=4, command_timeout_periods=6,
        safe_command=config.safe_command), start_s=0.0)

    def first(vector):
        return None if vector is None else float(vector[0])
    for event in motor_events(np.random.default_rng(seed), 600):
        if event[0] == 'sample':
            _, names, w, t = event
            got = motor.on_joint_state(names, w, t), first(
                generic.on_joint_state(names, stamp_s=t, velocity=w))
        elif event[0] == 'command':
            _, u, t, offset = event
            step = None if offset == -2 else max(motor.step + offset, 0)
            got = motor.command(u, t, step), first(generic.command([u], now_s=t, step=step))
        elif event[0] == 'timer':
            got = ((motor.stale_command(event[1]), first(generic.stale_command(event[1])))
                   + (motor.lost_command(event[1]), first(generic.lost_command(event[1]))))
        else:
            got = motor.release_first(event[1]), first(generic.release_first(event[1]))
        assert got[0::2] == got[1::2], event
        assert (motor.step, motor.command_step, motor.command_mode, motor.stale,
                motor.command_lost, motor.last_sent) == (
            generic.step, generic.command_step, generic.command_mode, generic.stale,
            generic.command_lost, float(generic.applied[0])), event
    assert vars(motor.counters) == vars(generic.counters)
    assert motor.counters.samples > 50 and motor.counters.stale_events > 0
    assert motor.counters.command_losses > 0 and motor.counters.nonfinite_commands > 0
    assert motor.config.channels == generic.config


def test_the_motor_configuration_from_a_params_mapping_is_the_motor_bridges():
    params = {'outputs': [{'joint': 'motor_joint', 'units': 'rpm'}],
              'inputs': [{'limits': [-90, 90], 'slew_rate': 1000, 'units': 'V',
                          'name': 'voltage'}]}
    assert load_bridge_config(params, path='motor.yaml') == BridgeConfig().channels


# -- the params loader -------------------------------------------------------------------------
GOOD = {'outputs': [{'joint': 'pendulum_joint', 'field': 'position', 'units': 'deg'},
                    {'joint': 'pendulum_joint', 'field': 'velocity', 'units': 'deg_s'}],
        'inputs': [{'limits': [-2.0, 2.0], 'slew_rate': 100.0, 'units': 'N*m'}],
        'period': 0.02, 'safe_command': 'hold'}


def test_a_params_mapping_gives_the_config():
    config = load_bridge_config(GOOD, path='pendulum.yaml')
    assert (config.n_y, config.n_u, config.source, config.period) == (2, 1, 'joint', 0.02)
    assert config.outputs[1].units == 'deg_s' and config.outputs[1].raw_units == 'rad/s'
    assert config.inputs[0].limits == (-2.0, 2.0) and config.max_steps == (2.0,)
    assert (config.stale_periods, config.command_timeout_periods) == (5, 30)
    arrays = load_bridge_config({'outputs': [{'source': 'array', 'index': 3}],
                                 'inputs': [{'limits': [0, 1]}, {'limits': [0, 1]}]},
                                path='p.yaml')
    assert [ch.index for ch in arrays.inputs] == [0, 1]           # by position


def changed(path, value):
    """GOOD with ``value`` at ``path`` (keys and list indices; None deletes)."""
    params = {'outputs': [dict(o) for o in GOOD['outputs']],
              'inputs': [dict(i) for i in GOOD['inputs']],
              **{k: v for k, v in GOOD.items() if k not in ('outputs', 'inputs')}}
    *parents, last = path
    target = params
    for key in parents:
        target = target[key]
    if value is None:
        del target[last]
    else:
        target[last] = value
    return params


@pytest.mark.parametrize('path, value, field, message', [
    (('outputs', 0, 'joint'), None, 'outputs[0].joint', 'names its joint'),
    (('outputs', 1, 'units'), 'furlong/s', 'outputs[1].units', 'cannot convert rad/s'),
    (('outputs', 0, 'units'), 'rpm', 'outputs[0].units', 'cannot convert rad to'),
    (('inputs', 0, 'limits'), [2.0, -2.0], 'inputs[0].limits', 'need min < max'),
    (('inputs', 0, 'limits'), [1.0, 1.0], 'inputs[0].limits', 'need min < max'),
    (('inputs', 0, 'limits'), [1.0], 'inputs[0].limits', 'expected 2 numbers'),
    (('inputs', 0, 'limits'), None, 'inputs[0].limits', 'missing'),
    (('outputs', 1, 'field'), 'speed', 'outputs[1].field', 'position, velocity, effort'),
    (('outputs', 0, 'colour'), 'red', 'outputs[0].colour', 'unknown key'),
    (('frequency',), 100, 'frequency', 'unknown key'),
    (('outputs', 1), {'source': 'array', 'index': 0}, 'outputs[1].source', 'one source'),
    (('outputs', 1), {'source': 'array'}, 'outputs[1].index', 'missing'),
    (('outputs', 0, 'raw_units'), 'N', 'outputs[0].raw_units', 'rad or m'),
    (('outputs', 0, 'scale'), 'big', 'outputs[0].scale', 'expected a number'),
    (('outputs', 0, 'joint'), 7, 'outputs[0].joint', 'names its joint'),
    (('outputs',), [], 'outputs', 'at least one'),
    (('inputs',), None, 'inputs', 'missing'),
    (('inputs',), {'limits': [0, 1]}, 'inputs', 'expected a list'),
    (('inputs', 0, 'index'), 1, 'inputs[0].index', 'one element per input channel'),
    (('inputs', 1), {'index': 0, 'limits': [0, 1]}, 'inputs[1].index', "inputs[0]'s too"),
    (('inputs', 0, 'slew_rate'), -1.0, 'inputs[0].slew_rate', '>= 0'),
    (('inputs', 0, 'scale'), 0, 'inputs[0].scale', 'nonzero'),
    (('safe_command',), 'coast', 'safe_command', 'zero, hold'),
    (('period',), 0.0, 'period', '> 0'),
    (('stale_periods',), 0, 'stale_periods', '>= 1'),
    (('command_timeout_periods',), 2.5, 'command_timeout_periods', 'an integer'),
])
def test_a_bad_params_mapping_names_the_file_and_the_field(path, value, field, message):
    if path[:2] == ('inputs', 1):
        params = changed(('inputs',), GOOD['inputs'] + [value])
    else:
        params = changed(path, value)
    with pytest.raises(ScenarioError) as info:
        load_bridge_config(params, path='robot.yaml')
    err = info.value
    assert (err.path, err.field) == ('robot.yaml', field), str(err)
    assert str(err).startswith(f'robot.yaml: {field}: ') and message in err.reason, str(err)
    assert '\n' not in str(err)


def test_the_fields_are_named_inside_their_block():
    with pytest.raises(ScenarioError, match=r'^robot.yaml: bridge.outputs\[0\].joint: '):
        load_bridge_config(changed(('outputs', 0, 'joint'), None), path='robot.yaml',
                           block='bridge')
    with pytest.raises(ScenarioError, match=r'^robot.yaml: bridge: expected a mapping'):
        load_bridge_config(['outputs'], path='robot.yaml', block='bridge')
