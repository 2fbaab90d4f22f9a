"""
A one-line progress bar on stderr: redrawn in place on a terminal, a line per step else.

On a terminal every update redraws the line (a carriage return, no newline). Into a file
or a pipe (``2>log``) a redraw would be one more line of the log each time (a tuning
redraws several times a second), so the bar writes a line only when it crosses the next
10 % (at most 11 lines: the ten steps, and where it stopped if that is not 100 %).
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

STEP = 0.1  # a non-terminal stream gets one line per this fraction of the work


def is_terminal(stream: Any) -> bool:
    """Return True if ``stream`` is an open terminal (False for files, pipes, StringIO)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
        return False


class ProgressBar:
    """
    A progress bar of ``total`` units of work on ``stream`` (default stderr).

    ``update(done, note)`` reports ``done`` units finished; ``close()`` ends the bar.
    ``terminal`` (default: whether the stream is a terminal) chooses between redrawing in
    place and one line per 10 %.
    """

    def __init__(self, total: float, label: str, stream: TextIO | None = None,
                 width: int = 30, terminal: bool | None = None) -> None:
        self.total = max(total, 1)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.terminal = is_terminal(self.stream) if terminal is None else terminal
        self.t0 = time.perf_counter()
        self._steps_shown = 0        # non-terminal: the 10 % steps written so far
        self._written = -1.0         # non-terminal: the fraction of the last line written
        # terminal: the line drawn; else the last line not written (None: none pending)
        self._last: str | None = None

    def _line(self, frac: float, note: str) -> str:
        fill = int(round(frac * self.width))
        bar = '#' * fill + '-' * (self.width - fill)
        elapsed = time.perf_counter() - self.t0
        return f'{self.label} [{bar}] {100 * frac:5.1f}% {elapsed:6.1f} s {note}'

    def update(self, done: float, note: str = '') -> None:
        """Report ``done`` of ``total`` finished (redraw, or a line at each 10 % step)."""
        frac = min(max(done / self.total, 0.0), 1.0)
        line = self._line(frac, note)
        if self.terminal:
            if line != self._last:  # the same text again (a fast loop) is not redrawn
                self.stream.write('\r' + line)
                self.stream.flush()
                self._last = line
            return
        steps = int(frac / STEP + 1e-9)
        if steps > self._steps_shown:
            self._steps_shown = steps
            self._written = frac
            self.stream.write(line.rstrip() + '\n')
            self.stream.flush()
            self._last = None
        elif frac > self._written:
            self._last = line.rstrip()

    def callback(self, done: float, total: int) -> None:
        """Report ``done`` tasks finished (the progress callback of an Executor)."""
        self.update(done)

    def close(self) -> None:
        """End the bar: the terminal's line, or the last state if no line said it."""
        if self.terminal:
            if self._last is not None:
                self.stream.write('\n')
                self._last = None
        elif self._last is not None:
            self.stream.write(self._last + '\n')
            self._last = None
        self.stream.flush()
