"""A client of the Foxglove WebSocket protocol v1, written from the published specification
(foxglove/ws-protocol, docs/spec.md), independent of foxglove-sdk. It offers both names of the v1
subprotocol, as the Foxglove app does: `foxglove.sdk.v1` (what servers built on foxglove-sdk, 0.30
here, accept) and the older `foxglove.websocket.v1`; the messages are the same. Text
frames are JSON objects with an `op` (serverInfo, advertise, unadvertise, status, ...); binary frames
start with a one-byte opcode, 0x01 being Message Data: uint32 subscription id, uint64 receive time
(ns), then the payload in the channel's encoding (all little endian). Messages are decoded with the
schema the server advertised (mcap_ros2's decoder built from the ros2msg text alone)."""
from __future__ import annotations

import json
import struct
import time
from typing import Any

from websockets.sync.client import connect

SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
MESSAGE_DATA = 0x01


class FoxgloveClient:
    def __init__(self, url: str, *, timeout: float = 10.0) -> None:
        self._connection = connect(url, subprotocols=SUBPROTOCOLS, open_timeout=timeout, max_size=None)
        self.ws = self._connection.__enter__()
        self.subprotocol = self.ws.subprotocol
        self.server_info: dict[str, Any] = {}
        self.channels: dict[int, dict[str, Any]] = {}      # id -> advertised channel
        self.subscriptions: dict[int, int] = {}            # subscription id -> channel id
        self.pending: list[tuple[int, int, bytes]] = []
        self._next_sub = 0
        self._decoders: dict[int, Any] = {}

    def close(self) -> None:
        self._connection.__exit__(None, None, None)

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # --- receiving ----------------------------------------------------------------------------------
    def _pump(self, timeout: float) -> None:
        try:
            frame = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return
        if isinstance(frame, str):
            msg = json.loads(frame)
            op = msg.get('op')
            if op == 'serverInfo':
                self.server_info = msg
            elif op == 'advertise':
                for ch in msg['channels']:
                    self.channels[int(ch['id'])] = ch
            elif op == 'unadvertise':
                for cid in msg['channelIds']:
                    self.channels.pop(int(cid), None)
            return
        if frame and frame[0] == MESSAGE_DATA:
            sub_id, stamp = struct.unpack_from('<IQ', frame, 1)
            self.pending.append((sub_id, stamp, bytes(frame[13:])))

    def channel(self, topic: str, timeout: float = 15.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for ch in self.channels.values():
                if ch['topic'] == topic:
                    return ch
            self._pump(0.2)
        raise TimeoutError(f'no channel {topic} advertised within {timeout} s (have: '
                           f'{sorted(c["topic"] for c in self.channels.values())})')

    def subscribe(self, channel: dict[str, Any]) -> int:
        sub_id = self._next_sub
        self._next_sub += 1
        self.subscriptions[sub_id] = int(channel['id'])
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [{'id': sub_id, 'channelId': int(channel['id'])}]}))
        return sub_id

    def unsubscribe(self, sub_id: int) -> None:
        self.ws.send(json.dumps({'op': 'unsubscribe', 'subscriptionIds': [sub_id]}))
        self.subscriptions.pop(sub_id, None)

    def messages(self, sub_id: int, timeout: float = 15.0):
        """Yields (receive time ns, decoded message) of one subscription until `timeout` passes."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for i, (sid, stamp, payload) in enumerate(self.pending):
                if sid == sub_id:
                    del self.pending[i]
                    yield stamp, self.decode(self.subscriptions[sub_id], payload)
                    break
            else:
                self._pump(0.2)

    def drain(self, duration: float) -> list[tuple[int, int, bytes]]:
        """Every Message Data frame that arrives within `duration` s (and any pending), undecoded."""
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            self._pump(max(0.01, min(0.1, deadline - time.monotonic())))
        out, self.pending = self.pending, []
        return out

    def decode(self, channel_id: int, payload: bytes) -> Any:
        ch = self.channels[channel_id]
        if ch['encoding'] != 'cdr':
            raise ValueError(f'{ch["topic"]}: encoding {ch["encoding"]}, this client decodes cdr only')
        if channel_id not in self._decoders:
            from mcap_ros2._dynamic import generate_dynamic
            name = ch['schemaName']
            self._decoders[channel_id] = generate_dynamic(name, ch['schema'])[name]
        return self._decoders[channel_id](payload)
