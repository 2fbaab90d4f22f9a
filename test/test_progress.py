"""
Progress bars: redrawn in place on a terminal, one line per 10 % into a file or a pipe.

``fsmc tune ... 2>log`` used to write a redraw every 0.2 s into the log (about 600 for one
run); a non-terminal stderr now gets at most 11 lines of a bar, none with a carriage return.
"""

import contextlib
import io
import re

from fsmc_ros import cli
from fsmc_ros.core.progress import is_terminal, ProgressBar


class Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self):
        return True


def test_a_file_gets_one_line_per_ten_percent():
    stream = io.StringIO()
    bar = ProgressBar(600, 'tune', stream)
    assert not bar.terminal and not is_terminal(stream)
    for done in range(601):      # a redraw every 0.2 s of a 2-minute run
        bar.update(done, f'best J {1.0 / (done + 1):.4f}')
    bar.close()
    text = stream.getvalue()
    assert '\r' not in text
    lines = text.splitlines()
    assert [re.search(r'\] +([\d.]+)%', line).group(1) for line in lines] == \
        [f'{p:.1f}' for p in range(10, 101, 10)]
    assert all(line.startswith('tune [') for line in lines)
    assert lines[-1].endswith('best J 0.0017')  # the note of the update that made the line


def test_a_file_gets_the_state_where_the_work_stopped():
    stream = io.StringIO()
    bar = ProgressBar(100, 'study', stream)
    for done in range(56):
        bar.update(done)
    bar.update(55)  # the same state again is not a new line
    bar.close()
    percents = [re.search(r'\] +([\d.]+)%', line).group(1)
                for line in stream.getvalue().splitlines()]
    assert percents == ['10.0', '20.0', '30.0', '40.0', '50.0', '55.0']


def test_a_finished_bar_updated_again_writes_no_second_last_line():
    stream = io.StringIO()
    bar = ProgressBar(4, 'study', stream)
    for done in (1, 2, 3, 4, 4):   # study reports the last task, then the total again
        bar.update(done)
    bar.close()
    assert len(stream.getvalue().splitlines()) == 4


def test_a_terminal_keeps_the_redraw():
    stream = Terminal()
    bar = ProgressBar(50, 'reading run', stream)
    assert bar.terminal
    for done in range(51):
        bar.update(done)
    bar.close()
    text = stream.getvalue()
    assert text.count('\r') == 51 and text.endswith('\n') and text.count('\n') == 1
    assert text.rsplit('\r', 1)[1].startswith('reading run [' + '#' * 30 + '] 100.0%')


def test_fsmc_tune_into_a_redirected_stderr_writes_at_most_eleven_bar_lines(tmp_path):
    config = tmp_path / 'short.yaml'
    config.write_text('scenario: {duration: 1.0, dt: 0.005}\n')
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = cli.main(['tune', '--config', str(config), '--laws', 'kanayama', '--budget',
                         '30', '--runs', '2', '--validation-runs', '2', '--jobs', '1',
                         '--seed', '3'])
    assert code == 0, err.getvalue()
    text = err.getvalue()
    assert '\r' not in text
    bar = [line for line in text.splitlines() if line.startswith('tune kanayama: ')]
    assert 1 <= len(bar) <= 11, text
    assert bar[-1].split('] ')[1].startswith('100.0%'), bar


def test_fsmc_analyze_into_a_redirected_stderr_writes_lines(tmp_path, monkeypatch):
    from fsmc_ros.analysis import run
    code = cli.main(['sim', '--duration', '5', '--dt', '0.01', '--out', str(tmp_path / 'b')])
    assert code == 0
    monkeypatch.setattr(run, 'PROGRESS_MIN_CHUNKS', 0)   # a bar for this short bag too
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        assert cli.main(['analyze', str(tmp_path / 'b'), '--json']) == 0
    text = err.getvalue()
    bar = [line for line in text.splitlines() if line.startswith('reading b [')]
    assert '\r' not in text and 1 <= len(bar) <= 11, text
    assert bar[-1].split('] ')[1].startswith('100.0%'), bar
