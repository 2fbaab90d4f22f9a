"""Input watchdogs: acceptance, stamp order and age of each input topic of a node."""

from __future__ import annotations

from typing import Any
from collections.abc import Sequence

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from fsmc_ros.nodes.messages import BadInput
from fsmc_ros.topics import NS_PER_S


class InputMonitor:
    """
    Acceptance and age of one input topic: finite values, stamps in order, watchdog timeout.

    ``timeout`` [s] of 0 disables the watchdog. Ages are taken on the node clock at receipt,
    so a base whose clock is offset from ours does not look stale.
    """

    def __init__(self, topic: str, timeout: float) -> None:
        self.topic = topic
        self.timeout = float(timeout)
        self.last_stamp_ns: int | None = None
        self.last_receive_ns: int | None = None
        self.accepted = 0
        self.rejected: dict[str, int] = {}
        self.last_rejection = ''
        self.was_stale = False

    def check_stamp(self, stamp_ns: int, allow_equal: bool = False) -> None:
        """Raise :class:`BadInput` ``out_of_order`` for a stamp older than the last one."""
        last = self.last_stamp_ns
        if last is not None and (stamp_ns < last or (stamp_ns == last and not allow_equal)):
            raise BadInput('out_of_order', f'stamp {stamp_ns} ns after {last} ns')

    def accept(self, stamp_ns: int, now_ns: int) -> None:
        """Record an accepted message."""
        self.last_stamp_ns = stamp_ns
        self.last_receive_ns = now_ns
        self.accepted += 1

    def reject(self, exc: BadInput) -> None:
        """Record an ignored message and its reason."""
        self.rejected[exc.reason] = self.rejected.get(exc.reason, 0) + 1
        self.last_rejection = str(exc)

    def state(self, now_ns: int) -> str:
        """Return ``waiting`` (nothing yet), ``ok``, ``stale`` or ``disabled`` (timeout 0)."""
        if self.last_receive_ns is None:
            return 'waiting'
        if self.timeout <= 0.0:
            return 'disabled'
        return 'stale' if now_ns - self.last_receive_ns > self.timeout * NS_PER_S else 'ok'

    def key_values(self, now_ns: int) -> list[KeyValue]:
        """Diagnostic key/values of this input."""
        age = ('' if self.last_receive_ns is None
               else f'{(now_ns - self.last_receive_ns) / NS_PER_S:.3f}')
        out = [KeyValue(key=f'{self.topic} state', value=self.state(now_ns)),
               KeyValue(key=f'{self.topic} age [s]', value=age),
               KeyValue(key=f'{self.topic} timeout [s]', value=f'{self.timeout:g}'),
               KeyValue(key=f'{self.topic} accepted', value=str(self.accepted)),
               KeyValue(key=f'{self.topic} rejected', value=str(sum(self.rejected.values())))]
        for reason, count in sorted(self.rejected.items()):
            out.append(KeyValue(key=f'{self.topic} rejected {reason}', value=str(count)))
        if self.last_rejection:
            out.append(KeyValue(key=f'{self.topic} last rejection', value=self.last_rejection))
        return out


def inputs_status(monitors: Sequence[InputMonitor], now_ns: int,
                  lockstep: bool) -> tuple[Any, list[str], list[KeyValue]]:
    """Summarise input monitors: worst level, problems, key/values."""
    level = DiagnosticStatus.OK
    problems: list[str] = []
    values: list[KeyValue] = []
    for m in monitors:
        values += m.key_values(now_ns)
        state = m.state(now_ns)
        if state == 'stale' and not lockstep:
            level = max(level, DiagnosticStatus.ERROR)
            problems.append(f'{m.topic} stale: zero command')
        elif state == 'waiting':
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'waiting for {m.topic}')
        if m.rejected:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'{m.topic}: {sum(m.rejected.values())} rejected')
    return level, problems, values
