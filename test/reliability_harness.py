"""
Reliability benchmarks: a long lockstep run sampled over time, and process memory.

:func:`long_run` runs :func:`fsmc_ros.graph.run_graph` in lockstep in a thread and, every
``sample_period`` seconds of wall time, samples the resident memory of each node process
(``VmRSS`` and its peak ``VmHWM`` from ``/proc/<pid>/status``) and the step count of the
plant (from its ``/diagnostics``), so growth of memory or of the step time over the run
shows. Linux only (``/proc``).
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from typing import Any

from fsmc_ros.core.params import Config


def proc_status_kb(pid: int, field: str = 'VmRSS') -> int:
    """``VmRSS``, ``VmHWM`` (peak RSS) or another ``Vm*`` field of a process [kB]."""
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith(field + ':'):
                return int(line.split()[1])
    raise KeyError(field)


def node_children(parent: int | None = None) -> dict[str, int]:
    """Child processes of ``parent`` (default: this one) running an fsmc node, by node name."""
    parent = os.getpid() if parent is None else parent
    out: dict[str, int] = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as f:
                ppid = int(f.read().rsplit(')', 1)[1].split()[1])
            if ppid != parent:
                continue
            with open(f'/proc/{entry}/cmdline', 'rb') as f:
                args = f.read().split(b'\0')
        except (OSError, ValueError, IndexError):
            continue
        for arg in args:
            if arg.startswith(b'fsmc_ros.nodes.'):
                out[arg.decode().rsplit('.', 1)[1]] = int(entry)
    return out


@dataclasses.dataclass
class Sample:
    """
    One sample of a long run: wall time [s], plant steps, RSS and peak RSS [kB] by node.

    ``received`` is the number of kinematic controller states the bringup collector had
    received; ``steps - received`` is how far it lags behind the plant.
    """

    wall_s: float
    steps: int
    received: int
    rss_kb: dict[str, int]
    hwm_kb: dict[str, int]
    self_rss_kb: int


@dataclasses.dataclass
class LongRun:
    """The graph result and the samples taken while it ran."""

    result: Any
    samples: list[Sample]

    def step_rates(self) -> list[float]:
        """
        Plant steps per wall second between successive samples while the run was going.

        Samples after the plant reached its last step (bringup decoding and stopping the
        graph) are left out: they would read as a rate of zero.
        """
        s = [x for x in self.samples if x.steps > 0]
        if s:
            final = max(x.steps for x in s)
            s = s[:next(i for i, x in enumerate(s) if x.steps == final) + 1]
        return [(b.steps - a.steps) / (b.wall_s - a.wall_s) for a, b in zip(s, s[1:])
                if b.wall_s > a.wall_s]


def long_run(config: Config, domain_id: int, sample_period: float = 5.0) -> LongRun:
    """Run the lockstep graph of ``config``, sampling memory and step count as it runs."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from diagnostic_msgs.msg import DiagnosticArray
    from fsmc_ros.graph import run_graph
    from fsmc_ros.nodes.process import keep_discovery_local
    from fsmc_ros.nodes.qos import DIAGNOSTICS_QOS
    keep_discovery_local()
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box['result'] = run_graph(config, 'lockstep', domain_id=domain_id,
                                      on_collector=lambda c: box.setdefault('collector', c))
        except BaseException as exc:  # re-raised in the caller's thread
            box['error'] = exc

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('fsmc_bench_reliability', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    steps = [0]

    def on_diag(msg: Any) -> None:
        for status in msg.status:
            if status.name == 'simulated_plant':
                for kv in status.values:
                    if kv.key == 'steps':
                        steps[0] = int(kv.value)

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, DIAGNOSTICS_QOS)
    samples: list[Sample] = []
    thread = threading.Thread(target=target, name='long_run', daemon=True)
    t0 = time.monotonic()
    thread.start()
    try:
        next_sample = t0 + sample_period
        while thread.is_alive():
            executor.spin_once(timeout_sec=0.2)
            if time.monotonic() < next_sample:
                continue
            next_sample += sample_period
            rss, hwm = {}, {}
            for name, pid in node_children().items():
                try:
                    rss[name] = proc_status_kb(pid, 'VmRSS')
                    hwm[name] = proc_status_kb(pid, 'VmHWM')
                except (OSError, KeyError):
                    pass
            collector = box.get('collector')
            received = len(collector.raw['kin']) if collector is not None else 0
            samples.append(Sample(time.monotonic() - t0, steps[0], received, rss, hwm,
                                  proc_status_kb(os.getpid(), 'VmRSS')))
        thread.join()
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    if 'error' in box:
        raise box['error']
    return LongRun(box['result'], samples)
