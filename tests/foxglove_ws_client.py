"""A Foxglove WebSocket protocol client written from the protocol's specification (the
foxglove/ws-protocol spec: JSON text messages with an ``op``, binary messages with a one-byte
opcode), on the ``websockets`` package; not the SDK's own code.

Server -> client: ``serverInfo``, ``advertise`` {channels: [{id, topic, encoding, schemaName,
schemaEncoding, schema}]}, ``unadvertise``, ``parameterValues``; binary 0x01 Message Data
(uint32 subscription id, uint64 log time ns, payload), 0x02 Time (uint64 ns).
Client -> server: ``subscribe`` {subscriptions: [{id, channelId}]}, ``setParameters``
{parameters: [{name, value}], id}, ``getParameters`` {parameterNames, id}.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time
from dataclasses import dataclass, field

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA, TIME = 0x01, 0x02


@dataclass
class Received:
    subprotocol: str | None = None
    server_info: dict = field(default_factory=dict)
    channels: dict[int, dict] = field(default_factory=dict)  # channel id -> advertisement
    messages: list[tuple[str, int, bytes, float]] = field(default_factory=list)  # topic, log
    #   time, payload, wall clock at receipt (time.monotonic)
    times: list[int] = field(default_factory=list)  # Time messages
    parameter_values: list[dict] = field(default_factory=list)
    sent_at: list[tuple[float, int]] = field(default_factory=list)  # (wall, newest log time)


async def _session(
    url: str, out: Received, set_at_ns: int | None, parameters: list[dict], timeout_s: float
) -> None:
    import websockets

    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        out.subprotocol = ws.subprotocol
        subscription_topic: dict[int, str] = {}
        next_id, newest, sent = 1, -1, set_at_ns is None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=deadline - time.monotonic())
            except (websockets.ConnectionClosed, asyncio.TimeoutError):
                return
            if isinstance(frame, str):
                message = json.loads(frame)
                op = message.get("op")
                if op == "serverInfo":
                    out.server_info = message
                elif op == "advertise":
                    subscriptions = []
                    for channel in message["channels"]:
                        out.channels[channel["id"]] = channel
                        subscription_topic[next_id] = channel["topic"]
                        subscriptions.append({"id": next_id, "channelId": channel["id"]})
                        next_id += 1
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
                elif op == "parameterValues":
                    out.parameter_values.append(message)
                continue
            if frame[0] == MESSAGE_DATA:
                subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                out.messages.append(
                    (
                        subscription_topic[subscription],
                        log_time,
                        bytes(frame[13:]),
                        time.monotonic(),
                    )
                )
                newest = max(newest, log_time)
            elif frame[0] == TIME:
                out.times.append(struct.unpack_from("<Q", frame, 1)[0])
            if not sent and newest >= set_at_ns:
                await ws.send(
                    json.dumps({"op": "setParameters", "parameters": parameters, "id": "steer-1"})
                )
                out.sent_at.append((time.monotonic(), newest))
                sent = True


def connect_and_listen(
    url: str,
    set_at_ns: int | None = None,
    parameters=(),
    timeout_s: float = 60.0,
    attempts: int = 50,
) -> Received:
    """Connect (retrying while the server comes up), subscribe to every channel, collect all
    until the server closes; once a message with log time >= ``set_at_ns`` arrived, send
    ``setParameters`` with ``parameters``."""
    import websockets

    for attempt in range(attempts):
        out = Received()
        try:
            asyncio.run(_session(url, out, set_at_ns, list(parameters), timeout_s))
            return out
        except (OSError, websockets.InvalidHandshake):
            if attempt == attempts - 1:
                raise
            time.sleep(0.1)
    return out
