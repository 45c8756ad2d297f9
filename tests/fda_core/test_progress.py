"""fda_core.progress: the style from the stream and FDA_PROGRESS, plain lines every few
seconds with the counts and times worked out by hand."""
import io

import pytest
from fda_core.progress import Progress, progress_style


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize('stream,environ,expected', [
    (io.StringIO(), {}, 'lines'),
    (Terminal(), {}, 'bar'),
    (Terminal(), {'FDA_PROGRESS': 'lines'}, 'lines'),
    (io.StringIO(), {'FDA_PROGRESS': 'off'}, 'off'),
])
def test_style_follows_the_stream_unless_the_environment_names_one(stream, environ, expected):
    assert progress_style(stream, environ) == expected


def test_an_unknown_style_is_refused_with_the_variable_named():
    with pytest.raises(ValueError, match='FDA_PROGRESS'):
        progress_style(io.StringIO(), {'FDA_PROGRESS': 'fancy'})


def test_plain_lines_come_every_period_with_done_total_and_time_left():
    out, clock = io.StringIO(), Clock()
    with Progress(200, desc='run s', unit='step', stream=out, every=5.0, style='lines',
                  clock=clock) as bar:
        clock.now = 102.0
        bar.set(40)          # 2 s in: no line yet
        clock.now = 105.0
        bar.set(50)          # 5 s in, 50 of 200: 15 s left at this pace
        clock.now = 106.0
        bar.update(10)       # 1 s after the last line: none
        clock.now = 110.0
        bar.set(30)          # a smaller count is ignored
        bar.set(100)
        clock.now = 112.0
        bar.set(200)
    assert out.getvalue().splitlines() == [
        '[run s] 50/200 steps (25 %), 5 s, about 15 s left',
        '[run s] 100/200 steps (50 %), 10 s, about 10 s left',
        '[run s] 200/200 steps (100 %), 12 s done',
    ]


def test_off_writes_nothing_and_a_bar_goes_to_its_stream():
    quiet = io.StringIO()
    with Progress(3, desc='x', stream=quiet, style='off') as bar:
        bar.update(3)
    assert quiet.getvalue() == ''
    shown = Terminal()
    with Progress(3, desc='tasks', unit='task', stream=shown) as bar:
        bar.update(3)
    assert '3/3' in shown.getvalue() and 'tasks' in shown.getvalue()
