"""A Foxglove WebSocket client for tests, written from the protocol's specification
(github.com/foxglove/ws-protocol, docs/spec.md: the ``advertise`` and ``subscribe`` JSON
operations, binary ``message data`` frames: opcode 0x01, u32 subscription id, u64 timestamp,
payload), not from foxglove-sdk, the server it tests."""

from __future__ import annotations

import asyncio
import json
import struct
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field

import websockets

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


@dataclass
class Received:
    channels: dict[str, dict] = field(default_factory=dict)  # by topic: the advertisement
    messages: dict[str, list[tuple[int, bytes]]] = field(
        default_factory=lambda: defaultdict(list))  # by topic: (timestamp ns, payload)


def collect(port: int, topics: list[str], done: Callable[[Received], bool],
            timeout: float) -> Received:
    """Subscribe to ``topics`` once they are advertised and keep what comes until ``done``
    holds or ``timeout`` seconds pass."""
    return asyncio.run(_collect(port, topics, done, timeout))


async def _collect(port: int, topics: list[str], done: Callable[[Received], bool],
                   timeout: float) -> Received:
    got = Received()
    by_subscription: dict[int, str] = {}
    deadline = time.monotonic() + timeout
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS,
                                  max_size=None) as ws:
        while time.monotonic() < deadline and not done(got):
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                message = json.loads(frame)
                if message.get("op") == "advertise":
                    new = []
                    for channel in message["channels"]:
                        got.channels[channel["topic"]] = channel
                        if channel["topic"] in topics:
                            sid = len(by_subscription) + 1
                            by_subscription[sid] = channel["topic"]
                            new.append({"id": sid, "channelId": channel["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif frame[0] == 0x01:
                sid, stamp = struct.unpack_from("<IQ", frame, 1)
                got.messages[by_subscription[sid]].append((stamp, bytes(frame[13:])))
    return got
