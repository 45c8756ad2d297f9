"""Bags round-trip: written by the recorder core, read back by rosbags and by the independent
mcap + mcap_ros2 reader in a process that never imports the project."""
import json
import subprocess
import sys
import textwrap

import pytest

rclpy = pytest.importorskip('rclpy')
from fda_bringup.bag import BagRecorder, RunCompletion, read_bag, step_of  # noqa: E402
from fda_msgs.msg import ControlCommand, FaultStatus, PlantOutput  # noqa: E402
from fda_plant.topics import COMMAND, FAULT_STATUS, PLANT_OUTPUT, TYPES  # noqa: E402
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
