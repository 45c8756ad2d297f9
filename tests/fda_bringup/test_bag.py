"""Bags round-trip: written by the recorder core, read back by rosbags and by the independent
mcap + mcap_ros2 reader in a process that never imports the project."""
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from fda_bringup.bag import (BagRecorder, RunCompletion, read_bag, read_progress,  # noqa: E402
                             step_of, write_progress)
from fda_msgs.msg import ControlCommand, FaultStatus, PlantOutput  # noqa: E402
from fda_ros.topics import COMMAND, FAULT_STATUS, PLANT_OUTPUT, TYPES  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402


def make_output(step, frame_id=''):
    msg = PlantOutput(step=step, dt=0.01, y=[0.1 * step], u_applied=[1.0, 2.0],
                      command_step=step - 1, final=step == 3)
    msg.header.frame_id = frame_id
    msg.header.stamp.sec = 5
    return msg


@pytest.mark.parametrize('frame_id', ['', 'a', 'abc', 'abcdefgh'])
@pytest.mark.parametrize('step', [0, 1, 255, 2 ** 40 + 3])
def test_step_is_read_from_raw_cdr(step, frame_id):
    assert step_of(serialize_message(make_output(step, frame_id))) == step
    cmd = ControlCommand(step=step, u=[1.0], law='nominal')
    cmd.header.frame_id = frame_id
    assert step_of(serialize_message(cmd)) == step


def test_run_completion():
    done = RunCompletion(3, [PLANT_OUTPUT, COMMAND])
    for k in range(3):
        done.observe(PLANT_OUTPUT, k)
        done.observe(COMMAND, k)
    assert not done.done and done.missing() == {PLANT_OUTPUT: (2, 3)}
    done.observe(PLANT_OUTPUT, 10 ** 9)       # past the run (a foreign or broken publisher)
    assert not done.done
    done.observe(PLANT_OUTPUT, 3)
    assert done.done


def test_steps_done_is_the_slowest_topic_against_its_final_step(tmp_path):
    # N = 5: outputs end at step 5, commands at 4 (they answer samples 0 .. 4)
    done = RunCompletion(5, [PLANT_OUTPUT, COMMAND])
    assert done.steps_done == 0
    done.observe(PLANT_OUTPUT, 0)
    assert done.steps_done == 0          # no command yet: 5 - (4 - -1) = 0
    for k in range(3):
        done.observe(COMMAND, k)
    done.observe(PLANT_OUTPUT, 3)
    assert done.steps_done == 3          # commands 0..2: 5 - (4 - 2); outputs 0..3: 5 - 2
    write_progress(tmp_path / 'p', done)
    assert read_progress(tmp_path / 'p') == 3 and read_progress(tmp_path / 'none') is None


def write_bag(path):
    rec = BagRecorder(path, {PLANT_OUTPUT: TYPES[PLANT_OUTPUT],
                             FAULT_STATUS: TYPES[FAULT_STATUS]})
    for k in range(4):
        rec.write(PLANT_OUTPUT, 1_000 + k, serialize_message(make_output(k)))
        status = FaultStatus(step=k, alarm=k > 1, metric=0.5 * k, threshold=1e-5, window=5,
                             detector='tracking_mse', y_desired=[0.0])
        rec.write(FAULT_STATUS, 1_001 + k, serialize_message(status))
    rec.close()
    rec.close()  # idempotent
    return rec


def test_round_trip_through_rosbags(tmp_path):
    write_bag(tmp_path / 'bag')
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
    topics = read_bag(tmp_path / 'bag')
    outputs = [m for _, m in topics[PLANT_OUTPUT]]
    assert [m.step for m in outputs] == [0, 1, 2, 3]
    assert outputs[2].y.tolist() == pytest.approx([0.2])
    assert outputs[3].final and outputs[3].u_applied.tolist() == [1.0, 2.0]
    assert [m.alarm for _, m in topics[FAULT_STATUS]] == [False, False, True, True]


INDEPENDENT_READER = textwrap.dedent('''
    import json, sys
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    assert not any(m.startswith(('fda_', 'rclpy', 'rosbags')) for m in sys.modules)
    rows = []
    with open(sys.argv[1], 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            rows.append([channel.topic, schema.name, decoded.step,
                         list(getattr(decoded, 'y', []))])
    print(json.dumps(rows))
''')


def test_independent_mcap_reader_decodes_it(tmp_path):
    write_bag(tmp_path / 'bag')
    mcap_file = next((tmp_path / 'bag').glob('*.mcap'))
    out = subprocess.run([sys.executable, '-I', '-c', INDEPENDENT_READER, str(mcap_file)],
                         capture_output=True, text=True, check=True, timeout=120)
    rows = json.loads(out.stdout)
    assert [r[2] for r in rows if r[0] == PLANT_OUTPUT] == [0, 1, 2, 3]
    assert {r[1] for r in rows} == {'fda_msgs/msg/PlantOutput', 'fda_msgs/msg/FaultStatus'}
    assert rows[4][3] == pytest.approx([0.2])


def test_empty_float_sequences_round_trip(tmp_path):
    """rosbags' own deserializer misreads these (an empty float64[] before a narrower field);
    read_bag decodes with rclpy's, which wrote them."""
    rec = BagRecorder(tmp_path / 'bag', {COMMAND: TYPES[COMMAND]})
    for law in ('', 'ab', 'first', 'corrective'):
        rec.write(COMMAND, 1, serialize_message(ControlCommand(step=3, u=[1.0], y_desired=[],
                                                               law=law)))
    rec.close()
    decoded = [m for _, m in read_bag(tmp_path / 'bag')[COMMAND]]
    assert [m.law for m in decoded] == ['', 'ab', 'first', 'corrective']
    assert all(list(m.u) == [1.0] and list(m.y_desired) == [] for m in decoded)


# PlantOutput as it was before the command-loss and publisher checks added fields
OLD_FIELDS_CUT = ('uint8 command_mode', 'uint64 safe_steps', 'uint64 foreign_commands',
                  'uint64 rejected_commands', 'uint64 unverified_commands')


def old_typestore(tmp_path):
    from fda_bringup.bag import fda_typestore, msg_dir
    old = tmp_path / 'old_msg'
    old.mkdir()
    for path in msg_dir().glob('*.msg'):
        text = path.read_text()
        if path.stem == 'PlantOutput':
            text = '\n'.join(line for line in text.split('\n')
                             if not line.startswith(OLD_FIELDS_CUT))
        (old / path.name).write_text(text)
    return fda_typestore(old)


def write_old_bag(tmp_path, steps=4):
    store = old_typestore(tmp_path)
    cls = store.types['fda_msgs/msg/PlantOutput']
    header = store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    rec = BagRecorder(tmp_path / 'old_bag', {PLANT_OUTPUT: 'fda_msgs/msg/PlantOutput'},
                      typestore=store)
    for k in range(steps):
        fields = {'header': header(stamp=stamp(sec=5, nanosec=k), frame_id='rig'),
                  'step': k, 'dt': 0.01, 'y': np.array([0.5 * k]),
                  'u_applied': np.array([1.0, -k]), 'command_step': k - 1,
                  'deadline_misses': 2, 'late_ticks': 3, 'final': k == steps - 1}
        raw = store.serialize_cdr(cls(**fields), 'fda_msgs/msg/PlantOutput')
        rec.write(PLANT_OUTPUT, 1000 + k, raw)
    rec.close()
    return tmp_path / 'old_bag'


def test_a_bag_of_an_older_message_definition_reads_into_the_installed_classes(tmp_path):
    from fda_bringup.bag import BagSchemaWarning, read_raw
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    bag = write_old_bag(tmp_path)
    with pytest.raises(Exception):            # what rclpy alone makes of the old layout
        with Reader(bag) as reader:
            for _, _, raw in reader.messages():
                deserialize_message(raw, PlantOutput)
    with pytest.warns(BagSchemaWarning, match='safe_steps, foreign_commands, '
                      'unverified_commands, rejected_commands at their defaults'):
        outputs = read_bag(bag)[PLANT_OUTPUT]
    assert [t for t, _ in outputs] == [1000, 1001, 1002, 1003]
    for k, (_, msg) in enumerate(outputs):
        assert isinstance(msg, PlantOutput) and msg.step == k and msg.header.frame_id == 'rig'
        assert msg.header.stamp.sec == 5 and msg.header.stamp.nanosec == k
        np.testing.assert_array_equal(msg.u_applied, [1.0, -k])
        assert (msg.y[0], msg.command_step, msg.late_ticks, msg.final) == (0.5 * k, k - 1, 3,
                                                                           k == 3)
        assert (msg.command_mode, msg.safe_steps, msg.foreign_commands,
                msg.unverified_commands) == (0, 0, 0, 0)
    # the raw reader hands replay and tune the installed layout
    with pytest.warns(BagSchemaWarning):
        messages, types, note = read_raw(bag)
    assert note == '' and types == {PLANT_OUTPUT: 'fda_msgs/msg/PlantOutput'}
    again = [deserialize_message(raw, PlantOutput) for _, _, raw in messages]
    assert [m.step for m in again] == [0, 1, 2, 3] and again[2].y[0] == 1.0


def test_a_bag_of_the_installed_definitions_is_read_as_it_is(tmp_path):
    import warnings

    from fda_bringup.bag import read_raw
    rec = BagRecorder(tmp_path / 'bag', {PLANT_OUTPUT: 'fda_msgs/msg/PlantOutput'})
    raws = [serialize_message(make_output(k)) for k in range(3)]
    for k, raw in enumerate(raws):
        rec.write(PLANT_OUTPUT, k, raw)
    rec.close()
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        assert [m.step for _, m in read_bag(tmp_path / 'bag')[PLANT_OUTPUT]] == [0, 1, 2]
        assert [raw for _, _, raw in read_raw(tmp_path / 'bag')[0]] == raws
