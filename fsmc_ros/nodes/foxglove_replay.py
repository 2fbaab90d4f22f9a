"""
``fsmc replay BAG --foxglove [HOST:]PORT``: a bag served as the live view serves the graph.

The bag's topics are advertised with encoding ``cdr`` and the ``ros2msg`` definitions the
bag carries, and each message is logged as the bytes stored, with its log time; the scene
(``live_view/scene``, ``live_view/transform``) is derived from the bag's ``/odom``,
``/reference``, ``/reference_path`` and ``/goal`` (:class:`fsmc_ros.nodes.scene.Scene`) and
the limit lines (``live_view/limits``) and the robot's footprint from the run's Config in
the bag, when it has one, with ``fsmc replay -p NAME:=VALUE`` set over it (over the defaults
where the bag records none).
Nothing goes over DDS: only the WebSocket, on loopback unless told otherwise.

Foxglove's playback control (foxglove-sdk ``Capability.PlaybackControl``, protocol
``playbackControlRequest`` / ``playbackState``): play, pause, seek and speed from the app's
player bar. The server starts paused and plays once a client has subscribed to a channel
(or asks it to); at the end of the bag it says ``Ended`` and keeps serving (seek back to
watch again), or starts again with ``loop``. A seek reads the bag again from its start up to
the time sought (the reader has no time index; a few ms for a run's bag).
"""

from __future__ import annotations

import signal
import threading
import time
from typing import Any

from foxglove.websocket import (PlaybackCommand, PlaybackControlRequest, PlaybackState,
                                PlaybackStatus)
from fsmc_ros import topics as tp
from fsmc_ros.bag import BagError, BagReader
from fsmc_ros.bag.runconfig import bag_config
from fsmc_ros.core.config import apply_overrides
from fsmc_ros.core.params import Config
from fsmc_ros.nodes.foxglove_server import FoxgloveServer
from fsmc_ros.nodes.scene import Scene

SCENE_PERIOD = 0.1        # [s] wall time between scene updates
TIME_PERIOD = 0.05        # [s] wall time between the server's time broadcasts
IDLE = 0.01               # [s] sleep while paused or ended
MAX_SLEEP = 0.05          # [s] longest sleep while playing (control stays responsive)
SCENE_KINDS = {tp.ODOM: 'odom', tp.REFERENCE: 'reference', tp.REFERENCE_PATH: 'reference_path',
               tp.GOAL: 'goal'}


class BagPlayer:
    """
    Plays a bag into a :class:`FoxgloveServer` at ``speed``, under playback control.

    :meth:`control` answers the SDK's requests (its own thread); :meth:`step`, called in a
    loop by :func:`serve_bag`, logs every message that is due and returns how long to sleep.
    """

    def __init__(self, reader: BagReader, speed: float = 1.0, loop: bool = False,
                 params: dict[str, Any] | None = None) -> None:
        self.reader = reader
        self.topics = [t for t, info in reader.topics.items() if not info.service]
        if not self.topics:
            raise BagError(f'{reader.path}: no topic to serve')
        self.start_ns, self.end_ns = int(reader.start_ns), int(reader.end_ns)
        self.speed = float(speed)
        self.loop = bool(loop)
        self.lock = threading.Lock()
        self.status = PlaybackStatus.Paused
        self.controlled = False       # a client has sent a playback request
        self.current = self.start_ns  # [ns] bag time of the playback
        self.served = 0
        config = bag_config(reader)
        if params:   # -p over the run's Config (the defaults where the bag records none)
            config = apply_overrides(config if config is not None else Config(), params, '-p')
        self.limits = ((config.limits.v_max, config.limits.omega_max)
                       if config is not None else None)
        side = 2.0 * (config.robot.half_track if config is not None else 0.15) + 0.1
        self.footprint = (side, side)
        self.server: FoxgloveServer | None = None
        self._rewind(self.start_ns)

    def attach(self, server: FoxgloveServer) -> None:
        """Advertise the bag's topics on ``server``."""
        self.server = server
        for name in self.topics:
            info = self.reader.topics[name]
            server.add_topic(name, info.type, info.definition or None)

    def time_range(self) -> tuple[int, int]:
        """Return the (first, last) log time of the bag [ns]."""
        return self.start_ns, max(self.end_ns, self.start_ns + 1)

    def _rewind(self, to_ns: int) -> None:
        """Restart the message stream at ``to_ns``; rebuild the scene up to it."""
        self.scene = Scene(footprint=self.footprint)
        self._messages = self.reader.messages(self.topics)
        self._pending: tuple[str, bytes, int] | None = None
        for topic, _, data, log_time, _ in self._messages:
            if log_time >= to_ns:
                self._pending = (topic, data, log_time)
                break
            kind = SCENE_KINDS.get(topic)
            if kind is not None:
                self.scene.take(kind, data)
        self.current = max(int(to_ns), self.start_ns)
        self._anchor = (time.monotonic_ns(), self.current)
        self._last_scene = 0.0
        self._last_time = 0.0

    def _state(self, request_id: str | None, did_seek: bool = False) -> PlaybackState:
        return PlaybackState(status=self.status, current_time=self.current,
                             playback_speed=self.speed, did_seek=did_seek,
                             request_id=request_id)

    def control(self, request: PlaybackControlRequest) -> PlaybackState:
        """Apply a playback control request (seek, speed, play or pause); return the state."""
        with self.lock:
            self.controlled = True
            did_seek = request.seek_time is not None
            if did_seek:
                self._rewind(min(max(int(request.seek_time), self.start_ns), self.end_ns))
            if request.playback_speed > 0 and request.playback_speed != self.speed:
                self._anchor = (time.monotonic_ns(), self.current)
                self.speed = float(request.playback_speed)
            if request.playback_command == PlaybackCommand.Play:
                if self.status == PlaybackStatus.Ended:
                    self._rewind(self.start_ns)
                self._anchor = (time.monotonic_ns(), self.current)
                self.status = PlaybackStatus.Playing
            elif request.playback_command == PlaybackCommand.Pause:
                self.status = PlaybackStatus.Paused
            return self._state(request.request_id, did_seek)

    def step(self) -> float:
        """Log what is due; return the wall time [s] to sleep before the next step."""
        server = self.server
        with self.lock:
            if (self.status == PlaybackStatus.Paused and not self.controlled
                    and server.monitor.figures()['subscriptions']):
                self.status = PlaybackStatus.Playing   # a viewer is there: start
                self._anchor = (time.monotonic_ns(), self.current)
            if self.status != PlaybackStatus.Playing:
                return IDLE
            wall0, bag0 = self._anchor
            now = time.monotonic_ns()
            due = bag0 + int((now - wall0) * self.speed)
            while True:
                if self._pending is None:
                    item = next(self._messages, None)
                    if item is None:
                        return self._at_end()
                    topic, _, data, log_time, _ = item
                    self._pending = (topic, data, log_time)
                topic, data, log_time = self._pending
                if log_time > due:
                    break
                server.channels[topic].log(data, log_time=log_time)
                self.served += 1
                kind = SCENE_KINDS.get(topic)
                if kind is not None:
                    self.scene.take(kind, data)
                    if kind == 'odom':
                        transform = self.scene.transform()
                        if transform is not None:
                            server.transform.log(transform, log_time=log_time)
                self._pending = None
            self.current = min(due, self.end_ns)
            wall = time.monotonic()
            if wall - self._last_scene >= SCENE_PERIOD:
                self._last_scene = wall
                server.scene.log(self.scene.scene_update(self.current), log_time=self.current)
                if self.limits is not None:
                    server.log_limits(*self.limits, self.current)
            if wall - self._last_time >= TIME_PERIOD:
                self._last_time = wall
                server.server.broadcast_time(self.current)
            wait = (self._pending[2] - due) / self.speed / 1e9
            return min(max(wait, 0.0), MAX_SLEEP)

    def _at_end(self) -> float:
        """End the pass: start again with ``loop``, else say Ended (lock held)."""
        self.current = self.end_ns
        if self.loop:
            self._rewind(self.start_ns)
            return 0.0
        self.status = PlaybackStatus.Ended
        self.server.server.broadcast_playback_state(self._state(None))
        return IDLE


def serve_bag(bag: str, host: str, port: int, speed: float = 1.0, loop: bool = False,
              announce: Any = None, params: dict[str, Any] | None = None) -> int:
    """
    Serve ``bag`` on ``host``:``port`` until SIGINT or SIGTERM; return the exit code (0).

    A bag that cannot be read raises BagError; a port in use or a bad address ValueError
    (one line each); ``params`` (``-p``) that do not fit the run's Config ConfigError.
    ``announce`` is called with the server's ``ws://`` address once it listens.
    """
    reader = BagReader(bag)
    try:
        player = BagPlayer(reader, speed, loop, params)
        server = FoxgloveServer(host, port, name=f'fsmc replay {bag}', playback=player.control,
                                time_range=player.time_range())
        try:
            player.attach(server)
            if announce is not None:
                announce(server.url)
            stop: list[int] = []
            previous = {sig: signal.signal(sig, lambda s, _f: stop.append(s))
                        for sig in (signal.SIGINT, signal.SIGTERM)}
            try:
                while not stop:
                    time.sleep(player.step())
            finally:
                for sig, handler in previous.items():
                    signal.signal(sig, handler)
        finally:
            server.stop()
    finally:
        reader.close()
    return 0


__all__ = ['BagPlayer', 'serve_bag']
