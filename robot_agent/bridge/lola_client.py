"""The client end of LoLA's Unix socket: one sensor packet in, one actuator packet out.

LoLA writes a sensor packet every cycle whether or not the client keeps up; a client that
fell behind finds several waiting. `read` returns the newest complete one and counts the
older ones as skipped: answering each of them would keep the robot a backlog behind.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from typing import Any

from messages.errors import WireError
from messages.lola import SENSOR_PACKET, PacketStream

RECV_BYTES = 65536
CONNECT_RETRY_S = 0.1


class LolaGone(RuntimeError):
    """The socket closed, or LoLA stopped writing: the bridge cannot drive the robot."""


class LolaClient:
    def __init__(self, path: str, connect_timeout_s: float = 10.0, stop: threading.Event | None = None) -> None:
        self.path = path
        self.skipped = 0  # complete packets read but not answered: a newer one was waiting
        self.malformed = 0  # byte runs that were not msgpack
        self._stream = PacketStream(SENSOR_PACKET)
        self._sock = self._connect(connect_timeout_s, stop)

    def _connect(self, timeout_s: float, stop: threading.Event | None) -> socket.socket:
        give_up = time.monotonic() + timeout_s
        while True:
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                sock.connect(self.path)
                return sock
            except OSError as exc:
                sock.close()
                if time.monotonic() >= give_up or (stop is not None and stop.is_set()):
                    raise LolaGone(f"cannot connect to LoLA at {self.path}: {exc.strerror or exc}") from None
                time.sleep(CONNECT_RETRY_S)

    def close(self) -> None:
        self._sock.close()

    def read(self, timeout_s: float) -> tuple[Any, float]:
        """The newest complete packet (an unpacked map, still to be checked) and the
        `perf_counter` time its bytes came; waits up to ``timeout_s`` for one."""
        newest = None
        arrived = 0.0
        give_up = time.monotonic() + timeout_s
        wait = timeout_s
        while True:
            ready, _, _ = select.select([self._sock], [], [], max(0.0, wait))
            if not ready:
                if newest is not None:
                    return newest, arrived
                if time.monotonic() >= give_up:
                    raise LolaGone(f"no sensor packet from LoLA for {timeout_s:g} s")
                wait = give_up - time.monotonic()
                continue
            try:
                data = self._sock.recv(RECV_BYTES)
            except OSError as exc:
                raise LolaGone(f"cannot read from LoLA: {exc.strerror or exc}") from None
            if not data:
                raise LolaGone("LoLA closed the socket")
            arrived = time.perf_counter()
            try:
                self._stream.feed(data)
                for packet in self._stream.packets():
                    if newest is not None:
                        self.skipped += 1
                    newest = packet
            except WireError:
                self.malformed += 1
            wait = 0.0  # drain whatever else is already there, without waiting

    def write(self, payload: bytes) -> None:
        try:
            self._sock.sendall(payload)
        except OSError as exc:
            raise LolaGone(f"cannot write to LoLA: {exc.strerror or exc}") from None
