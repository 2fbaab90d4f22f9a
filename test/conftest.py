"""Shared test set-up: keep DDS on loopback and give this run its own domain."""

import asyncio
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# DDS must never leave loopback; set before anything imports rclpy.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(90 + os.getpid() % 10))
# No detached background compiles from the tests (test_first_run starts one on purpose).
os.environ.setdefault('FSMC_BACKGROUND_COMPILE', '0')
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@pytest.fixture(scope='module')
def node(request):
    """
    A publisher node with its own context and executor on the module's ``DOMAIN_ID``.

    ``node.executor_for_test`` spins it (for tests that also subscribe).
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=request.module.DOMAIN_ID)
    name = 'fsmc_' + request.module.__name__.rsplit('.', 1)[-1] + '_publisher'
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    node.executor_for_test = executor
    yield node
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


# Deadlines, not sleeps: on a loaded 2-core machine a recorder subprocess took seconds to
# start and to take what it was sent; a test waits for the condition, up to this long.
DEADLINE_S = 60.0


def wait_subscribed(pub, proc, timeout: float = DEADLINE_S) -> None:
    """
    Wait until ``pub`` has matched a subscriber, the subprocess ``proc``'s (fail if it died).

    Only the publisher's side: :func:`wait_recording` also waits for the recorder's.
    """
    deadline = time.monotonic() + timeout
    while pub.get_subscription_count() == 0:
        assert proc.poll() is None, proc.communicate()[1].decode()
        assert time.monotonic() < deadline, 'recorder never subscribed'
        time.sleep(0.05)


def wait_recorder(node, proc, bag, expected: dict, timeout: float = DEADLINE_S) -> dict:
    """
    Wait until the recorder ``proc`` of ``bag`` reports at least ``expected`` (key -> number).

    Its own report, ``/recorder/counts`` (every flush period; hardware_id the bag, so another
    recorder's is not taken for it), is what is waited on, with ``node`` spun meanwhile:
    ``<topic> publishers`` 1 once its reader matched the test's publisher (a publisher can
    count the recorder's reader before the recorder has matched it), ``<topic> messages`` N
    once it wrote N (a fixed sleep before the stop lost the last messages when the recorder
    was behind, on a loaded machine). Fail if the process died or the deadline passed;
    return the last report.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from fsmc_ros.topics import RECORDER_COUNTS
    report: dict = {}

    def on_counts(msg):
        for status in msg.status:
            if status.name == 'recorder' and status.hardware_id == str(bag):
                report.update({kv.key: int(kv.value) for kv in status.values})

    sub = node.create_subscription(DiagnosticArray, RECORDER_COUNTS, on_counts, 10)
    deadline = time.monotonic() + timeout
    try:
        while any(report.get(key, 0) < n for key, n in expected.items()):
            assert proc.poll() is None, proc.communicate()[1].decode()
            assert time.monotonic() < deadline, f'recorder reported {report}, not {expected}'
            node.executor_for_test.spin_once(timeout_sec=0.1)
    finally:
        node.destroy_subscription(sub)
    return report


def wait_recording(node, pubs, proc, bag, timeout: float = DEADLINE_S) -> None:
    """Wait until the recorder ``proc`` of ``bag`` and the publishers ``pubs`` matched."""
    for pub in pubs:
        wait_subscribed(pub, proc, timeout)
    wait_recorder(node, proc, bag, {f'{pub.topic_name} publishers': 1 for pub in pubs},
                  timeout)


TWIST_T0 = 1_700_000_000_000_000_000  # log time of the first message of write_twist_bag [ns]
TWIST_PER_CHUNK = 10  # messages per chunk of write_twist_bag


def write_twist_bag(path, n: int = 200) -> list:
    """
    Write ``/cmd_vel`` Twists at 100 Hz with a 0.1 s chunk period to the bag ``path``.

    Exactly ``TWIST_PER_CHUNK`` messages a chunk; ``linear.x`` is the message index.
    Return ``[(topic, cdr bytes, log time [ns])]`` in order.
    """
    from fsmc_ros.bag import BagWriter, cdr
    msgs = []
    with BagWriter(path, chunk_period=0.1) as writer:
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        for i in range(n):
            data = cdr.encode('geometry_msgs/msg/Twist', {'linear': {'x': float(i)}})
            stamp = TWIST_T0 + i * 10_000_000
            writer.write('/cmd_vel', data, stamp)
            msgs.append(('/cmd_vel', data, stamp))
    return msgs


FOXGLOVE_SUBPROTOCOLS = ['foxglove.websocket.v1', 'foxglove.sdk.v1']


async def foxglove_connect(port: int, deadline: float, what: str = 'the server'):
    """Connect to a Foxglove WebSocket server on loopback, retrying until it listens."""
    import websockets
    while True:
        try:
            return await websockets.connect(f'ws://127.0.0.1:{port}', max_size=None,
                                            subprotocols=FOXGLOVE_SUBPROTOCOLS)
        except OSError:
            assert time.monotonic() < deadline, f'{what} never listened'
            await asyncio.sleep(0.2)


def free_port() -> int:
    """Return a TCP port free on loopback now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def replay_over_foxglove(bag, watch, *params: str, timeout: float = 60.0):
    """
    Run ``fsmc replay BAG --foxglove`` on a free loopback port while ``watch(port)`` runs.

    Stop it with SIGINT after ``watch`` (a coroutine function, at most ``timeout`` s);
    return (what ``watch`` returned, the replay's exit code, its stderr).
    """
    port = free_port()
    proc = subprocess.Popen([sys.executable, '-m', 'fsmc_ros.cli', 'replay', str(bag),
                             '--foxglove', f'127.0.0.1:{port}', *params],
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        out = asyncio.run(asyncio.wait_for(watch(port), timeout))
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    return out, proc.returncode, err
