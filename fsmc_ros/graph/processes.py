"""Node processes of a graph run: start each one, watch it, stop it (SIGINT, TERM, KILL)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

from fsmc_ros.graph.plan import GraphError, SIGINT_TIMEOUT, SIGTERM_TIMEOUT


# the signal a node process answers with its threads' stacks on stderr (its log; run_node)
STACKS_SIGNAL = signal.SIGUSR2
STACKS_WAIT = 0.5   # [s] for that dump to be written, before SIGKILL


def stop_processes(procs: dict[str, subprocess.Popen],
                   sigint_timeout: float = SIGINT_TIMEOUT) -> dict[str, int | None]:
    """
    SIGINT every process, then SIGTERM, then SIGKILL after timeouts; return exit codes.

    A process still alive before SIGKILL first gets :data:`STACKS_SIGNAL`: a node dumps its
    threads' stacks to its log, which names what held its exit. Its exit code is then
    ``-SIGKILL`` (see :func:`killed_at_stop`).
    """
    for sig, timeout in ((signal.SIGINT, sigint_timeout), (signal.SIGTERM, SIGTERM_TIMEOUT),
                         (STACKS_SIGNAL, STACKS_WAIT), (signal.SIGKILL, 5.0)):
        alive = [p for p in procs.values() if p.poll() is None]
        if not alive:
            break
        for p in alive:
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout
        for p in alive:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    return {name: p.poll() for name, p in procs.items()}


def killed_at_stop(code: int | None) -> bool:
    """
    Whether an exit code of :func:`stop_processes` is one of its kills: a hang at the stop.

    SIGKILL, the stacks signal, or SIGTERM: a node answers SIGINT and SIGTERM itself while
    it runs (:func:`fsmc_ros.nodes.process.run_node`), and only a process held past its
    run, after run_node restored the default handlers (in the middleware's destructors or
    the interpreter's exit), dies of SIGTERM.
    """
    return code in (-signal.SIGTERM, -signal.SIGKILL, -STACKS_SIGNAL)


def check_alive(procs: dict[str, subprocess.Popen], logs: Path) -> None:
    for name, p in procs.items():
        code = p.poll()
        if code is not None:
            tail = ''
            try:
                lines = (logs / f'{name}.log').read_text(errors='replace').strip().splitlines()
                tail = f': {lines[-1]}' if lines else ''
            except OSError:
                pass
            raise GraphError(f'{name} died (exit code {code}){tail}')


def cpu_seconds(procs: dict[str, subprocess.Popen]) -> dict[str, float]:
    """
    CPU time [s] (user + system, every thread) of each running process, and of this one.

    From ``/proc/<pid>/stat`` (Linux; clock-tick resolution, 10 ms): a process whose entry
    cannot be read is left out, so elsewhere the result holds this process only. This
    process is ``'bringup'`` (the collector and its waits).
    """
    out = {'bringup': time.process_time()}
    tick = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100
    for name, proc in procs.items():
        try:
            with open(f'/proc/{proc.pid}/stat', encoding='ascii') as f:
                fields = f.read().rpartition(')')[2].split()
            out[name] = (int(fields[11]) + int(fields[12])) / tick   # utime, stime
        except (OSError, ValueError, IndexError):
            continue
    return out
