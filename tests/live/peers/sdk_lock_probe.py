"""Peer process: foxglove-sdk's server and a thread logging on a channel, as the live node's
poll loop does, while a WebSocket client sends duplicate subscriptions -- the one request the
server answers (with a debug log record) while it holds the client's subscriptions lock, which
``Channel.log`` waits for with the GIL held.

Usage: sdk_lock_probe.py {guarded,unguarded} N_DUPLICATES TIMEOUT_S

``guarded`` applies the live node's ``sdk_logging`` first; ``unguarded`` leaves the SDK's logging
as ``start_server`` sets it up. Either way Python's own logging is at DEBUG (as a user debugging
the process would set it), so every record the SDK passes on needs the GIL. Prints one JSON line:
how many messages the logging thread logged before and after the duplicates; exit 0 when it went
on logging after them, 1 when it did not within TIMEOUT_S. A deadlocked process never prints:
the caller's timeout is the verdict then.
"""

from __future__ import annotations

import json
import logging
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # the repository: tests.live
from tests.live.wsclient import WsClient


def main() -> int:
    mode, duplicates, timeout = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    import foxglove
    from foxglove import Channel, Schema
    from foxglove.websocket import ServerListener

    if mode == "guarded":
        from clutch_rig.nodes.live import sdk_logging

        sdk_logging({})
    elif mode != "unguarded":
        raise SystemExit(f"mode must be guarded or unguarded, got {mode!r}")
    logging.basicConfig(level=logging.DEBUG, stream=sys.stderr)
    logging.getLogger().setLevel(logging.DEBUG)

    class Listener(ServerListener):
        def on_subscribe(self, client: object, channel: object) -> None:
            return None

    server = foxglove.start_server(port=0, server_listener=Listener())
    channel = Channel("/probe", message_encoding="cdr",
                      schema=Schema(name="probe/msg/Probe", encoding="ros2msg", data=b""))
    logged = [0]

    def spin() -> None:  # the poll loop's part: Channel.log with the GIL held, over and over
        while True:
            channel.log(b"\0" * 64)
            logged[0] += 1

    ws = WsClient("127.0.0.1", server.port, timeout=timeout).connect()
    channel_id = None
    while channel_id is None:
        frame = ws.recv()
        if frame.opcode == 1 and frame.json().get("op") == "advertise":
            channel_id = frame.json()["channels"][0]["id"]
    ws.subscribe([(1, channel_id)])

    warnings = [0]  # the server's answers to the duplicates (status messages)

    def drain() -> None:  # read what the server sends, so that its queues never fill
        try:
            while True:
                frame = ws.recv()
                if frame.opcode == 1 and frame.json().get("op") == "status":
                    warnings[0] += 1
        except Exception:
            return

    threading.Thread(target=drain, daemon=True).start()
    threading.Thread(target=spin, daemon=True).start()
    for _ in range(duplicates):
        ws.subscribe([(1, channel_id)])  # "already subscribed": answered under the lock
    deadline = time.monotonic() + timeout
    while warnings[0] < duplicates and time.monotonic() < deadline:
        time.sleep(0.05)  # every duplicate answered: the server went through the locked part
    before = logged[0]
    while logged[0] <= before + 1000 and time.monotonic() < deadline:
        time.sleep(0.05)
    after = logged[0]
    ok = warnings[0] == duplicates and after > before + 1000
    print(json.dumps({"answered": warnings[0], "before": before, "after": after}), flush=True)
    import os

    os._exit(0 if ok else 1)  # no teardown of the server: the verdict is out


if __name__ == "__main__":
    sys.exit(main())
