"""fda_ros.step_join: the parts of each step k joined across topics, and re-sent copies told
from new steps; expected values worked out by hand from the sequences."""
from fda_ros.step_join import NEW, RESENT, STALE, StepJoin


def test_a_step_is_complete_once_each_part_is_in_and_taking_it_moves_on():
    join = StepJoin(('output', 'status'))
    assert join.offer('output', 0, 'y0') == NEW and join.complete(('output', 'status')) == []
    assert join.offer('status', 0, 's0') == NEW
    assert join.complete(('output', 'status')) == [0]
    assert join.take(0) == {'output': 'y0', 'status': 's0'} and join.next_step == 1
    # y(0) again: a copy of the step just taken; a copy of an older one is stale
    assert join.offer('output', 0, 'y0') == RESENT
    join.offer('output', 1, 'y1')
    join.offer('status', 1, 's1')
    join.take(1)
    assert join.offer('output', 0, 'y0') == STALE and join.pending('output') == []


def test_taking_a_later_step_drops_the_incomplete_ones_before_it():
    join = StepJoin(('output', 'status'))
    for k in (0, 1, 2):
        join.offer('output', k, f'y{k}')
    join.offer('status', 2, 's2')          # the statuses of 0 and 1 were lost
    assert join.complete(('output', 'status')) == [2]
    dropped = join.drop_before(2)
    assert dropped['output'] == {0: 'y0', 1: 'y1'} and join.next_step == 2
    assert join.take(2) == {'output': 'y2', 'status': 's2'} and join.next_step == 3


def test_the_newest_part_is_kept_even_for_a_step_already_taken():
    join = StepJoin(('output', 'alarm'))
    assert join.newest('alarm', False) == (-1, False)
    join.offer('output', 0, 'y0')
    join.take(0)
    assert join.offer('alarm', 0, True) == RESENT     # late: its step is done already
    assert join.newest('alarm') == (0, True)
    join.offer('alarm', 3, False)
    join.offer('alarm', 2, True)                      # older than the newest: not newest
    assert join.newest('alarm') == (3, False)
    assert join.pending('alarm') == [2, 3] and join.value('alarm', 2) is True
