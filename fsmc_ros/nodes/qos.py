"""
QoS profiles of the fsmc_ros graph (all KEEP_LAST).

============================  ===========  ===============  =====
profile                       reliability  durability       depth
============================  ===========  ===============  =====
``DATA_QOS`` (odom, cmd...)   reliable     volatile         10000
``LATEST_QOS`` (realtime in)  reliable     volatile         1
``STATE_QOS`` (~/state)       reliable     volatile         10000
``LATCHED_QOS`` (paths)       reliable     transient local  1
``CLOCK_QOS`` (/clock)        reliable     volatile         10000
``DIAGNOSTICS_QOS``           reliable     volatile         10
============================  ===========  ===============  =====

The publishers' depth is what a lagging reliable reader can fall behind without loss: a
KEEP_LAST writer whose history is full drops its oldest sample even when a reader has not
acknowledged it (Fast DDS first blocks ``publish`` up to ``max_blocking_time``, 100 ms, per
sample). With depth 10 the recorder of a 1 kHz lockstep run lost samples and slowed the
graph each time it fell 10 samples behind. With 1000, once the lockstep graph ran 1000 steps
per second (raw messages, nodes/wire.py), the recorder of a 1 s run lost 5 /clock samples
in one run of six: 10 000 samples are about 10 s of a lockstep run at dt = 1 ms, for some
3.7 MB per endpoint, allocated when it is created.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def reliable_qos(depth: int, latched: bool = False) -> QoSProfile:
    """Reliable keep-last QoS of ``depth``; ``latched`` keeps it for late joiners."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


DATA_QOS = reliable_qos(10_000)
STATE_QOS = reliable_qos(10_000)
LATCHED_QOS = reliable_qos(1, latched=True)
CLOCK_QOS = reliable_qos(10_000)
DIAGNOSTICS_QOS = reliable_qos(10)
# Inputs of a realtime node keep only the newest sample: a controller that fell behind
# acts on the latest state instead of working through a backlog of old ones. Lockstep needs
# every sample (DATA_QOS).
LATEST_QOS = reliable_qos(1)
