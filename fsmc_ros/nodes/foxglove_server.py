"""
The Foxglove WebSocket server of the live view and of ``fsmc replay --foxglove``.

A thin layer over ``foxglove-sdk`` (Foxglove's own server of its WebSocket protocol; the
clients speak subprotocol ``foxglove.sdk.v1``, the successor of ``foxglove.websocket.v1``):

- :func:`parse_address` and :func:`check_address`: ``[HOST:]PORT`` to listen on (loopback
  by default), refused with one line (a ``ValueError``) when malformed or not bindable;
- :class:`FoxgloveServer`: the server, one channel per ROS topic with encoding ``cdr`` and
  the ``ros2msg`` schema rosbag2 writes (:func:`fsmc_ros.bag.msgdefs.schema_text`), the
  messages logged as the raw bytes received, plus the derived scene channels in Foxglove's
  own schemas (``foxglove.FrameTransform``, ``foxglove.SceneUpdate``);
- :class:`ClientMonitor`: what the server did with its clients, for ``/diagnostics``.

The SDK never lets a client's queue grow: each client has a bounded outbox of ``backlog``
messages; when a slow client's outbox is full the oldest data messages are dropped, and a
client whose control queue overflows is disconnected (foxglove-sdk
``websocket/connected_client``). ``Channel.log`` only puts the message in those outboxes
(``try_send``): it never waits on a socket, so a callback that logs never blocks on the
network. The SDK reports connections and full outboxes only through its log (the Python
API has no callback for them), so :class:`ClientMonitor` counts its log records.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import socket
import threading
from typing import Any

import foxglove
from foxglove import Channel, Schema
from foxglove.channels import FrameTransformChannel, SceneUpdateChannel
from foxglove.websocket import Capability, ChannelView, Client
from fsmc_ros import topics as tp
from fsmc_ros.bag.msgdefs import normalize_type, schema_text

DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
DEFAULT_BACKLOG = 256          # [messages] outbox of each client (the SDK's default: 1024)
SDK_LOGGER = 'foxglove'
# /live_view/limits: the command limits as plottable lines (null where unlimited)
LIMITS_SCHEMA = {'type': 'object', 'title': 'fsmc_ros.CommandLimits', 'properties': {
    name: {'type': ['number', 'null']}
    for name in ('v_max', 'v_min', 'omega_max', 'omega_min')}}


def parse_address(text: str, default_host: str = DEFAULT_HOST) -> tuple[str, int]:
    """
    Return (host, port) of ``[HOST:]PORT`` (``[::1]:8765`` for IPv6); ValueError if malformed.

    The port is 0 (any free port) to 65535; the host an IP address or a host name.
    """
    text = str(text).strip()
    host, port_text = default_host, text
    if text.startswith('['):
        inner, sep, rest = text[1:].partition(']')
        if not sep or not rest.startswith(':'):
            raise ValueError(f'{text!r}: expected [HOST:]PORT, e.g. 127.0.0.1:8765')
        host, port_text = inner, rest[1:]
    elif ':' in text:
        host, _, port_text = text.rpartition(':')
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ValueError(f'{text!r}: the port must be a number in [0, 65535]')
    if not host:
        raise ValueError(f'{text!r}: empty host')
    return host, int(port_text)


def _is_ip(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
    except ValueError:
        return False
    return True


def check_address(host: str, port: int) -> None:
    """
    Raise ValueError (one line) unless a server can listen on ``host``:``port`` now.

    The same bind the server does (SO_REUSEADDR, as tokio on Linux), released at once.
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise ValueError(f'cannot listen on {host}:{port}: bad address ({exc})') from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(addr)
        except OSError as exc:
            raise ValueError(f'cannot listen on {host}:{port}: {exc.strerror or exc}') from None


def free_port(host: str = DEFAULT_HOST) -> int:
    """Return a TCP port free on ``host`` now (the system's choice)."""
    family, kind, proto, _, addr = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0]
    with socket.socket(family, kind, proto) as sock:
        sock.bind(addr)
        return int(sock.getsockname()[1])


class ClientMonitor(logging.Handler):
    """
    Counts the server's clients: connections, disconnections, full outboxes, subscriptions.

    A ``ServerListener`` of the SDK (subscriptions, playback control, which it hands to
    ``playback``) and a ``logging.Handler`` on the SDK's logger (connections and full
    outboxes; warnings and errors go on to ``log``). Thread-safe: the SDK calls both from its
    own threads.
    """

    def __init__(self, log: Any = None, playback: Any = None) -> None:
        super().__init__(logging.INFO)
        self._lock = threading.Lock()
        self.connected = 0        # clients connected now
        self.connections = 0      # clients that ever connected
        self.disconnections = 0   # clients gone (closed, vanished, or dropped by the server)
        self.slow_events = 0      # "outbox full" reports: a slow client lost its oldest data
        self.subscriptions: dict[tuple[int, int], str] = {}  # (client, channel) -> topic
        self._log = log
        self._playback = playback

    def emit(self, record: logging.LogRecord) -> None:
        """Count one SDK log record (connections, disconnections, full outboxes)."""
        text = record.getMessage()
        with self._lock:
            if text.startswith('Registered client'):
                self.connected += 1
                self.connections += 1
            elif text.startswith('Unregistered client'):
                self.connected = max(self.connected - 1, 0)
                self.disconnections += 1
            elif text.startswith('outbox for client'):
                self.slow_events += 1
        if record.levelno >= logging.WARNING and self._log is not None:
            self._log(f'foxglove-sdk: {text}')

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        """Note a client's subscription."""
        with self._lock:
            self.subscriptions[(client.id, channel.id)] = channel.topic

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        """Forget a subscription (also called for each one of a client that disconnects)."""
        with self._lock:
            self.subscriptions.pop((client.id, channel.id), None)

    def on_playback_control_request(self, request: Any) -> Any:
        """Hand a playback control request (``fsmc replay --foxglove``) to the player."""
        return self._playback(request) if self._playback is not None else None

    def figures(self) -> dict[str, int]:
        """Return the counts, for ``/diagnostics``."""
        with self._lock:
            return {'clients': self.connected, 'clients connected': self.connections,
                    'clients disconnected': self.disconnections,
                    'slow client events': self.slow_events,
                    'subscriptions': len(self.subscriptions),
                    'subscribed clients': len({c for c, _ in self.subscriptions})}


_SDK_LOGGING = [False]


def _capture_sdk_log(monitor: ClientMonitor) -> None:
    """Route the SDK's log records to ``monitor`` only (not to stderr)."""
    logger = logging.getLogger(SDK_LOGGER)
    logger.addHandler(monitor)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    if not _SDK_LOGGING[0]:
        _SDK_LOGGING[0] = True
        foxglove.set_log_level('INFO')   # only the first call of a process counts


class FoxgloveServer:
    """
    A Foxglove WebSocket server of raw ROS topics and the live view's scene.

    ``host``/``port``: where to listen (port 0: any free port, see :attr:`port`); a port in
    use or a bad address raises ValueError with one line. ``playback`` and
    ``time_range`` (absolute [ns]): serve a bag with the SDK's playback control (play,
    pause, seek, speed); ``playback`` answers each request with a ``PlaybackState``.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, name: str = 'fsmc_ros',
                 backlog: int = DEFAULT_BACKLOG, log: Any = None, playback: Any = None,
                 time_range: tuple[int, int] | None = None,
                 scene_topic: str = tp.LIVE_VIEW_SCENE,
                 transform_topic: str = tp.LIVE_VIEW_TRANSFORM) -> None:
        if not _is_ip(host):
            check_address(host, port)   # a host name: say "bad address" before the SDK
        self.monitor = ClientMonitor(log, playback)
        _capture_sdk_log(self.monitor)
        capabilities = [Capability.Time] + ([Capability.PlaybackControl] if playback else [])
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port, capabilities=capabilities,
                server_listener=self.monitor, message_backlog_size=int(backlog),
                playback_time_range=time_range)
        except RuntimeError as exc:
            reason = str(exc).replace('FoxgloveError: ', '').splitlines()[0]
            raise ValueError(f'cannot listen on {host}:{port}: {reason}') from None
        self.host = host
        self.channels: dict[str, Channel] = {}
        self.scene = SceneUpdateChannel(scene_topic)
        self.transform = FrameTransformChannel(transform_topic)
        self.limits = Channel(tp.LIVE_VIEW_LIMITS, schema=LIMITS_SCHEMA)

    @property
    def port(self) -> int:
        """Return the port the server listens on."""
        return int(self.server.port)

    @property
    def url(self) -> str:
        """Return the ``ws://`` address of the server."""
        host = f'[{self.host}]' if ':' in self.host else self.host
        return f'ws://{host}:{self.port}'

    def add_topic(self, topic: str, type_name: str, schema: str | None = None) -> Channel:
        """Advertise ``topic`` (encoding cdr, its ros2msg schema); return its channel."""
        type_name = normalize_type(type_name)
        text = schema if schema is not None else schema_text(type_name)
        channel = Channel(topic, message_encoding='cdr', schema=Schema(
            name=type_name, encoding='ros2msg', data=text.encode('utf-8')))
        self.channels[topic] = channel
        return channel

    def log_limits(self, v_max: float, omega_max: float, log_time: int) -> None:
        """Log the command limits |v_c| <= v_max [m/s], |omega_c| <= omega_max [rad/s]."""
        if not self.limits.has_sinks():
            return

        def value(x: float) -> float | None:
            return x if math.isfinite(x) else None

        self.limits.log({'v_max': value(v_max), 'v_min': value(-v_max),
                         'omega_max': value(omega_max), 'omega_min': value(-omega_max)},
                        log_time=log_time)

    def stop(self) -> None:
        """Stop the server and close its channels."""
        self.server.stop()
        for channel in self.channels.values():
            channel.close()
        self.scene.close()
        self.transform.close()
        self.limits.close()
        logging.getLogger(SDK_LOGGER).removeHandler(self.monitor)


__all__ = ['check_address', 'ClientMonitor', 'DEFAULT_BACKLOG', 'DEFAULT_HOST', 'DEFAULT_PORT',
           'FoxgloveServer', 'free_port', 'LIMITS_SCHEMA', 'parse_address']
