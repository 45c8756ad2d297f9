"""Bag replay into live nodes (scripts/replay.sh), recorded ground truth, truncated bags."""
import pytest

pytest.importorskip('rclpy')
from fda_bringup.bag import read_bag, read_raw  # noqa: E402
from fda_bringup.replay import main as replay_main  # noqa: E402
from fda_bringup.run import main as run_main  # noqa: E402


@pytest.fixture(scope='module')
def run_6_2_1_2(tmp_path_factory):
    out = tmp_path_factory.mktemp('replay') / 'run'
    assert run_main(['--scenario', 's6_2_1_2_anticipated_then_unanticipated', '--steps', '400',
                     '--out', str(out), '--in-process', '--no-plots']) == 0
    return out


def test_the_bag_holds_the_failure_schedule_as_ground_truth(run_6_2_1_2):
    (_, truth), = read_bag(run_6_2_1_2 / 'bag')['ground_truth']
    assert truth.scenario == 's6_2_1_2_anticipated_then_unanticipated'
    assert list(truth.names) == ['f1', 'f2'] and list(truth.onsets) == [70, 367]
    assert list(truth.profiles) == ['abrupt', 'incipient']
    assert list(truth.bank_models) == ['post_failure_3', '']


def test_lockstep_replay_into_live_nodes_gives_the_recorded_statuses(run_6_2_1_2, capsys):
    assert replay_main([str(run_6_2_1_2), '--lockstep', '--live', '--compare']) == 0
    out = capsys.readouterr().out
    assert 'republished 401 messages of plant/output in lock-step' in out
    assert '401 of 401 steps equal to the recording' in out


def test_a_truncated_bag_is_replayed_up_to_its_last_complete_chunk(run_6_2_1_2, tmp_path,
                                                                   capsys):
    mcap = next((run_6_2_1_2 / 'bag').glob('*.mcap'))
    cut = tmp_path / 'cut.mcap'
    data = mcap.read_bytes()
    cut.write_bytes(data[:int(len(data) * 0.6)])
    messages, _, note = read_raw(cut)
    assert 'recovered' in note and 0 < len(messages)
    assert replay_main([str(cut), '--rate', '1000']) == 0
    err = capsys.readouterr().err
    assert f'recovered {len(messages)} messages' in err


@pytest.mark.parametrize('content', [b'', b'\x00\x01garbage' * 50, b'not a bag\n'])
def test_an_unreadable_file_is_one_error_line_and_exit_2(tmp_path, capsys, content):
    path = tmp_path / 'x.mcap'
    path.write_bytes(content)
    assert replay_main([str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: ')


def test_a_missing_topic_is_refused(run_6_2_1_2, capsys):
    assert replay_main([str(run_6_2_1_2), '--topics', 'nope/topic']) == 2
    assert "no topic 'nope/topic'" in capsys.readouterr().err


def test_remap_arguments():
    from fda_bringup.replay import parse_args
    args = parse_args(['bag', '--remap', '/plant/output:=rig1/plant/output'])
    assert args.remaps == {'plant/output': 'rig1/plant/output'}
    with pytest.raises(SystemExit):
        parse_args(['bag', '--remap', 'plant/output'])
    with pytest.raises(SystemExit):
        parse_args(['bag', '--rate', '2', '--lockstep'])


def test_a_bag_with_a_missing_step_is_refused_by_a_lockstep_replay(run_6_2_1_2, tmp_path,
                                                                   capsys):
    from fda_bringup.bag import BagRecorder, step_of
    messages, types, _ = read_raw(run_6_2_1_2)
    gap = BagRecorder(tmp_path / 'gap', {t: types[t] for t in types if t != 'ground_truth'})
    for topic, ts, raw in messages:
        if topic != 'ground_truth' and not (topic == 'plant/output' and step_of(raw) == 200):
            gap.write(topic, ts, raw)
    gap.close()
    assert replay_main([str(tmp_path / 'gap'), '--lockstep', '--live', '--scenario',
                        str(run_6_2_1_2 / 'scenario.yaml')]) == 2
    assert 'plant/output has no step 200' in capsys.readouterr().err


def test_compare_needs_live_lockstep(capsys):
    from fda_bringup.replay import parse_args
    with pytest.raises(SystemExit):
        parse_args(['bag', '--compare'])
