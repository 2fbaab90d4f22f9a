"""
The process side of every fsmc_ros node: loopback-only discovery, executor, main loop.

:func:`run_node` is the Jazzy ``main()`` idiom shared by the four graph nodes, the recorder
and the replay node.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import time
from typing import Any
from collections.abc import Callable, Mapping

from fsmc_ros.bag.errors import BagError
from fsmc_ros.core.config import ConfigError
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

EXIT_DUMP_S = 3.0  # [s] after run_node's cleanup: dump the stacks if still running


def localhost_env(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """Copy of ``env`` (default os.environ) with DDS discovery kept on loopback unless set."""
    out = dict(os.environ if env is None else env)
    out.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return out


def keep_discovery_local() -> None:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in this process unless the user set it."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def run_node(node_class: Callable[[], Node], args: list[str] | None = None,
             prog: str | None = None) -> int:
    """
    Run one node until SIGINT or SIGTERM: the Jazzy ``main()`` idiom; return the exit code.

    The signal handlers only set a flag; the spin loop (0.1 s timeout) sees it, then the node
    is destroyed and the context shut down outside any callback, so a signal arriving in the
    middle of a callback or of the executor cannot leave the process hanging. A node ends
    the loop itself by setting ``exit_requested`` (the replay node at the end of its bag).
    After the loop, and before the node is destroyed, its ``finish()`` (if it has one)
    completes its work and returns the exit code (the recorder finishes its bag: non-zero if
    the recording failed). A parameter set that fails validation at start, or a bag that
    cannot be read or written, is a user error: one line ``PROG: error: ...`` on stderr
    (``prog``: default the node's ``NODE_NAME``) and exit code 2. The caller is expected to
    exit with the code: a process still alive :data:`EXIT_DUMP_S` after the cleanup dumps
    its threads' stacks on stderr (faulthandler), to name what holds its exit.
    """
    keep_discovery_local()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []

    def request_stop(signum: int, _frame: Any) -> None:
        stop.append(signum)

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    # a process that does not exit on SIGINT / SIGTERM gets SIGUSR2 before SIGKILL from
    # fsmc's launchers (fsmc_ros.graph.processes): the stacks of every thread to stderr,
    # from C, also while the main thread is held in the middleware
    faulthandler.register(signal.SIGUSR2, all_threads=True)
    node = None
    executor = None
    code = 0
    try:
        node = node_class()
        executor = make_executor()
        executor.add_node(node)
        while not stop and rclpy.ok() and not getattr(node, 'exit_requested', False):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (BagError, ConfigError, ValueError, ParameterException) as exc:
        name = prog or getattr(node_class, 'NODE_NAME', 'fsmc_ros')
        # (a conditional expression before !r would repr the whole message)
        reason = str(exc).splitlines()[0] if str(exc) else repr(exc)
        print(f'{name}: error: {reason}', file=sys.stderr)
        code = 2
    finally:
        try:
            if executor is not None and node is not None:
                executor.remove_node(node)
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)   # its threads end before the node's
            finish = getattr(node, 'finish', None)
            if finish is not None:
                code = finish() or code
        finally:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            # The process should be gone well within this; if its exit (the executor's and
            # the middleware's destructors, the interpreter's finalization) hangs, the
            # threads' stacks go to stderr, the node's log, before bringup's SIGTERM.
            faulthandler.dump_traceback_later(EXIT_DUMP_S, exit=False)
    return code


def make_executor(context: Any = None) -> Any:
    """
    Return the executor of a node process.

    rclpy's C++ EventsExecutor where available, else the SingleThreadedExecutor
    (``FSMC_EXECUTOR=single`` forces the latter).

    The events executor dispatches without rebuilding a wait set per callback, which takes
    about a millisecond off every hop of the control chain on a loaded machine.
    """
    if os.environ.get('FSMC_EXECUTOR', 'events') != 'single':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except ImportError:
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def spin_for(executor: Any, seconds: float, period: float) -> None:
    """Process ``executor``'s callbacks for ``seconds`` [s], waking at least every ``period``."""
    deadline = time.monotonic() + seconds
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        executor.spin_once(timeout_sec=min(left, period))
