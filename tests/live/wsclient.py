"""A minimal client of the Foxglove WebSocket protocol (RFC 6455 framing over a plain socket,
standard library only), for the live node's Python-side tests and stress runs: connect with the
``foxglove.sdk.v1`` / ``foxglove.websocket.v1`` subprotocols, read the server's JSON and binary
messages, subscribe, unsubscribe, advertise and publish.

Not a general WebSocket client: no TLS, no extensions; frames from the server are read whole
(continuation frames are joined). Client frames are masked as RFC 6455 5.3 requires.
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Any

__all__ = ["DiagnosticsObserver", "Frame", "WsClient", "WsError"]

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
_TEXT, _BINARY, _CLOSE, _PING, _PONG = 0x1, 0x2, 0x8, 0x9, 0xA
# foxglove WebSocket protocol, server binary opcodes (ws-protocol spec.md, "Message Data")
MESSAGE_DATA = 0x01
# client binary opcodes (spec.md, "Client Message Data")
CLIENT_MESSAGE_DATA = 0x01
#: the /diagnostics status names of the live node and the sim in /clutch_rig (nodes/diagnostics.py:
#: "<node's fully qualified name without the leading slash>: <task>")
LIVE_REPORT = b"clutch_rig/live: server"
SIM_REPORT = b"clutch_rig/sim: physics loop"


class WsError(Exception):
    """The connection failed or the server broke the protocol."""


@dataclass(frozen=True)
class Frame:
    opcode: int
    payload: bytes

    def json(self) -> Any:
        return json.loads(self.payload)


@dataclass
class WsClient:
    host: str
    port: int
    timeout: float = 30.0
    sock: socket.socket | None = None
    _buf: bytearray = field(default_factory=bytearray)
    _parts: list[bytes] = field(default_factory=list)
    _opcode: int = 0

    # -- connection ---------------------------------------------------------------------------
    def connect(self) -> WsClient:
        sock = socket.create_connection((self.host, self.port), timeout=self.timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        request = (f"GET / HTTP/1.1\r\nHost: {self.host}:{self.port}\r\nUpgrade: websocket\r\n"
                   f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                   f"Sec-WebSocket-Version: 13\r\n"
                   f"Sec-WebSocket-Protocol: {', '.join(SUBPROTOCOLS)}\r\n\r\n")
        sock.sendall(request.encode())
        self.sock = sock
        head = self._read_until(b"\r\n\r\n")
        status = head.split(b"\r\n", 1)[0]
        if b" 101 " not in status + b" ":
            raise WsError(f"handshake refused: {status.decode(errors='replace')}")
        return self

    def close(self) -> None:
        if self.sock is None:
            return
        try:
            self._send(_CLOSE, struct.pack("!H", 1000))
        except OSError:
            pass
        self.sock.close()
        self.sock = None

    def __enter__(self) -> WsClient:
        return self.connect()

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # -- reading --------------------------------------------------------------------------------
    def _read_until(self, end: bytes) -> bytes:
        assert self.sock is not None
        while end not in self._buf:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise WsError("connection closed during the handshake")
            self._buf += chunk
        i = self._buf.index(end) + len(end)
        out = bytes(self._buf[:i])
        del self._buf[:i]
        return out

    def _parse(self) -> tuple[int, int, bytes] | None:
        """(fin, opcode, payload) of the first whole frame in the buffer (consumed), or None."""
        buf = self._buf
        if len(buf) < 2:
            return None
        b0, b1 = buf[0], buf[1]
        n, i = b1 & 0x7F, 2
        if n == 126:
            if len(buf) < 4:
                return None
            (n,), i = struct.unpack("!H", buf[2:4]), 4
        elif n == 127:
            if len(buf) < 10:
                return None
            (n,), i = struct.unpack("!Q", buf[2:10]), 10
        mask = b""
        if b1 & 0x80:
            if len(buf) < i + 4:
                return None
            mask, i = bytes(buf[i:i + 4]), i + 4
        if len(buf) < i + n:
            return None
        payload = bytes(buf[i:i + n])
        del buf[:i + n]
        if mask:
            payload = bytes(c ^ mask[k % 4] for k, c in enumerate(payload))
        return b0 & 0x80, b0 & 0x0F, payload

    def recv(self) -> Frame:
        """The next data frame (text or binary); answers pings; WsError on close. A socket
        timeout (TimeoutError) loses nothing: a partly read frame stays buffered."""
        assert self.sock is not None
        while True:
            parsed = self._parse()
            if parsed is None:
                chunk = self.sock.recv(65536)
                if not chunk:
                    raise WsError("connection closed by the server")
                self._buf += chunk
                continue
            fin, opcode, payload = parsed
            if opcode == _PING:
                self._send(_PONG, payload)
                continue
            if opcode == _PONG:
                continue
            if opcode == _CLOSE:
                raise WsError(f"closed by the server: {payload[2:].decode(errors='replace')}")
            if opcode:
                self._opcode = opcode
            self._parts.append(payload)
            if fin:
                frame = Frame(self._opcode, b"".join(self._parts))
                self._parts.clear()
                return frame

    # -- writing --------------------------------------------------------------------------------
    def _send(self, opcode: int, payload: bytes) -> None:
        assert self.sock is not None
        n = len(payload)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack("!H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack("!Q", n)
        mask = os.urandom(4)
        masked = bytes(c ^ mask[i % 4] for i, c in enumerate(payload))
        self.sock.sendall(head + mask + masked)

    def send_json(self, doc: dict[str, Any]) -> None:
        self._send(_TEXT, json.dumps(doc).encode())

    def subscribe(self, pairs: list[tuple[int, int]]) -> None:
        """Subscribe: (subscription id, channel id) pairs."""
        self.send_json({"op": "subscribe",
                        "subscriptions": [{"id": s, "channelId": c} for s, c in pairs]})

    def unsubscribe(self, ids: list[int]) -> None:
        self.send_json({"op": "unsubscribe", "subscriptionIds": ids})

    def advertise(self, channel_id: int, topic: str, encoding: str, schema_name: str) -> None:
        self.send_json({"op": "advertise", "channels": [
            {"id": channel_id, "topic": topic, "encoding": encoding,
             "schemaName": schema_name}]})

    def unadvertise(self, channel_id: int) -> None:
        self.send_json({"op": "unadvertise", "channelIds": [channel_id]})

    def publish(self, channel_id: int, data: bytes) -> None:
        self._send(_BINARY, struct.pack("<BI", CLIENT_MESSAGE_DATA, channel_id) + data)


class DiagnosticsObserver(threading.Thread):
    """A client that stays connected to a live server: subscribes to ``/diagnostics`` as soon as
    it is advertised, and records (monotonic time) when ``watched_topic`` was advertised and when
    a report of the sim and of the live node last arrived (found by name in the CDR bytes)."""

    def __init__(self, port: int, watched_topic: str) -> None:
        super().__init__(daemon=True)
        self.port = port
        self.watched_topic = watched_topic
        self.advertised: float | None = None
        self.last = {LIVE_REPORT: 0.0, SIM_REPORT: 0.0}
        self.error: str | None = None
        self.stop = threading.Event()

    def run(self) -> None:
        try:
            with WsClient("127.0.0.1", self.port, timeout=60.0) as ws:
                assert ws.sock is not None
                ws.sock.settimeout(0.5)  # connected: poll, so that ``stop`` is seen
                next_id = 1
                while not self.stop.is_set():
                    try:
                        frame = ws.recv()
                    except TimeoutError:
                        continue
                    if frame.opcode == _TEXT:
                        doc = frame.json()
                        if doc.get("op") != "advertise":
                            continue
                        for ch in doc["channels"]:
                            if ch["topic"] == self.watched_topic:
                                self.advertised = time.monotonic()
                            if ch["topic"] == "/diagnostics":
                                ws.subscribe([(next_id, ch["id"])])
                                next_id += 1
                    elif frame.opcode == _BINARY and frame.payload[:1] == bytes([MESSAGE_DATA]):
                        for key in self.last:
                            if key in frame.payload:
                                self.last[key] = time.monotonic()
        except (OSError, WsError) as exc:
            self.error = f"observer: {exc}"
