"""A minimal client of Foxglove's WebSocket protocol (subprotocol ``foxglove.sdk.v1``, formerly ``foxglove.websocket.v1``) for the
tests: it reads the advertised channels, subscribes, and decodes the messages (JSON, or
protobuf from the advertised FileDescriptorSet) — what Foxglove's app does, written from
the protocol's specification."""

from __future__ import annotations

import asyncio
import base64
import json
import struct
import time

SUBPROTOCOL = "foxglove.sdk.v1"  # foxglove-sdk >= 0.x; formerly foxglove.websocket.v1


def _decoder(channel: dict):
    if channel["encoding"] == "json":
        return lambda b: json.loads(b)
    from mcap.records import Schema
    from mcap_protobuf.decoder import DecoderFactory

    schema = Schema(id=channel["id"], name=channel["schemaName"], encoding="protobuf",
                    data=base64.b64decode(channel["schema"]))  # fmt: skip
    return DecoderFactory().decoder_for("protobuf", schema)


async def _collect(
    url: str, topics: set[str], seconds: float, until=None, connect_for=20.0, subscribed=None
):
    import websockets

    deadline = time.monotonic() + connect_for
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.1)
    channels, subs, got = {}, {}, {t: [] for t in topics}
    end = time.monotonic() + seconds
    async with ws:
        while time.monotonic() < end:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=max(0.01, end - time.monotonic()))
            except (TimeoutError, websockets.ConnectionClosed):  # the run ended: its server too
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch
                        if ch["topic"] in topics:
                            sid = len(subs) + 1
                            subs[sid] = (ch["topic"], _decoder(ch))
                            new.append({"id": sid, "channelId": ch["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                    if subscribed is not None and {t for t, _ in subs.values()} >= topics:
                        subscribed.set()
                continue
            if frame[0] != 0x01:  # messageData
                continue
            sid, log_time = struct.unpack_from("<IQ", frame, 1)
            topic, decode = subs[sid]
            got[topic].append((log_time, decode(frame[13:])))
            if until is not None and until(got):
                break
    return {ch["topic"]: ch for ch in channels.values()}, got


def collect(url: str, topics, seconds: float, until=None, subscribed=None):
    """``(advertised channels by topic, {topic: [(log_time, message), ...]})`` heard on
    ``url`` within ``seconds`` (or until ``until(got)`` is true); ``subscribed`` (a
    threading.Event) is set once every topic is subscribed to."""
    return asyncio.run(_collect(url, set(topics), seconds, until, subscribed=subscribed))
