"""Progress of long work: a tqdm bar on a terminal, a plain line every few seconds elsewhere.

Every command that can run longer than a few seconds (a run's steps, a sweep's tasks, a
training's epochs) reports through :class:`Progress`. On a terminal it is tqdm's bar; when the
stream is not a terminal (CI logs, pipes, files) a bar's carriage returns would pile up, so it
writes one plain line every ``every`` seconds and a last line when the work ends.

``FDA_PROGRESS`` overrides the choice: ``bar``, ``lines`` or ``off``.
"""
from __future__ import annotations

import os
import sys
import time
from typing import Callable, TextIO

STYLES = ('bar', 'lines', 'off')


def progress_style(stream: TextIO, environ=None) -> str:
    """``'bar'`` on a terminal, ``'lines'`` elsewhere, unless ``FDA_PROGRESS`` names a style.

    Raises
    ------
    ValueError
        If ``FDA_PROGRESS`` is set to something other than :data:`STYLES`.
    """
    chosen = (os.environ if environ is None else environ).get('FDA_PROGRESS', '')
    if chosen:
        if chosen not in STYLES:
            raise ValueError(f'FDA_PROGRESS: expected one of {", ".join(STYLES)}, got {chosen!r}')
        return chosen
    isatty = getattr(stream, 'isatty', None)
    if isatty is None or not isatty():
        return 'lines'
    # a terminal of no width (a pseudo-terminal nobody sized): a bar would draw nothing
    return 'bar' if _columns(stream) != 0 else 'lines'


def _columns(stream) -> int | None:
    """Columns of the terminal ``stream`` is, or None where it cannot say."""
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):
        return None


class Progress:
    """Done out of ``total`` units of work, shown as it advances.

    Parameters
    ----------
    total : int
        Units of the whole work (steps, tasks, epochs); 0 or None when unknown.
    desc : str
        What is being done, shown first (``'reproduce'``, ``'run s4_1_1_1_abrupt'``).
    unit : str
        Name of one unit (``'step'``, ``'task'``, ``'epoch'``).
    stream : file-like, optional
        Where it is shown (default: ``sys.stderr``, so that stdout keeps only the results).
    every : float
        Seconds between two plain lines (style ``'lines'``).
    style : str, optional
        ``'bar'``, ``'lines'`` or ``'off'`` (default: :func:`progress_style` of ``stream``).
    clock : callable
        Monotonic time in seconds (a test passes its own).
    """

    def __init__(self, total: int | None, *, desc: str, unit: str = 'step',
                 stream: TextIO | None = None, every: float = 5.0, style: str | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.total = int(total or 0)
        self.desc = desc
        self.unit = unit
        self.stream = sys.stderr if stream is None else stream
        self.every = float(every)
        self.style = progress_style(self.stream) if style is None else style
        self.clock = clock
        self.done = 0
        self.start = clock()
        self._last_line = self.start
        self._closed = False
        self._bar = None
        if self.style == 'bar':
            from tqdm import tqdm
            self._bar = tqdm(total=self.total or None, desc=desc, unit=unit, file=self.stream,
                             dynamic_ncols=True, leave=True)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, n: int = 1) -> None:
        """``n`` more units done."""
        self.set(self.done + n)

    def set(self, done: int) -> None:
        """``done`` units done in all (a count that only grows; a smaller one is ignored)."""
        if done <= self.done or self._closed:
            return
        if self._bar is not None:
            self._bar.update(done - self.done)
        self.done = done
        if self.style == 'lines':
            now = self.clock()
            if now - self._last_line >= self.every:
                self._last_line = now
                self._write(self.line(now))

    def line(self, now: float) -> str:
        """The plain line at time ``now``: done/total, percent, elapsed and remaining time."""
        elapsed = now - self.start
        text = f'[{self.desc}] {self.done}'
        if self.total:
            text += f'/{self.total} {self.unit}s ({100.0 * self.done / self.total:.0f} %)'
        else:
            text += f' {self.unit}s'
        text += f', {elapsed:.0f} s'
        if self.total and 0 < self.done < self.total:
            text += f', about {elapsed * (self.total - self.done) / self.done:.0f} s left'
        return text

    def close(self) -> None:
        """End the display; plain lines end with the final count."""
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        elif self.style == 'lines' and self.done:
            self._write(self.line(self.clock()) + ' done')

    def _write(self, text: str) -> None:
        print(text, file=self.stream, flush=True)
