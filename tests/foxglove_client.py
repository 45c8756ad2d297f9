"""A Foxglove WebSocket protocol client for the tests (tests/fda_bringup/test_foxglove_bridge.py,
tests/e2e/test_run_script.py): speaks the protocol as the Foxglove app does, with the
websockets library, in a thread of its own."""
import asyncio
import json
import struct
import threading

import websockets

# foxglove-sdk serves the protocol as foxglove.sdk.v1; foxglove.websocket.v1 is its old name
SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
MESSAGE_DATA = 0x01   # opcode of a binary messageData frame
TIMEOUT = 20.0        # s


class Client(threading.Thread):
    """A Foxglove WebSocket client in a thread of its own: reads serverInfo and advertise,
    subscribes to ``topic``, and keeps each messageData frame's (subscription id, log time,
    payload) until it has ``count`` of them, a payload ``ends(payload)``, or ``stop``."""

    SUBSCRIPTION = 7

    def __init__(self, url: str, topic: str, *, count: int = 10 ** 9, ends=None) -> None:
        super().__init__(daemon=True)
        self.url, self.topic, self.count, self.ends = url, topic, count, ends or (lambda p: 0)
        self.server_info = None
        self.channels: list = []
        self.frames: list = []
        self.subscribed = threading.Event()
        self.stop = threading.Event()
        self.error = None

    def run(self) -> None:
        try:
            asyncio.run(self._session())
        except Exception as err:   # the test asserts on it
            self.error = err
        finally:
            self.subscribed.set()

    async def _session(self) -> None:
        async with websockets.connect(self.url, subprotocols=SUBPROTOCOLS, proxy=None,
                                      open_timeout=TIMEOUT) as ws:
            assert ws.subprotocol in SUBPROTOCOLS
            self.server_info = json.loads(await asyncio.wait_for(ws.recv(), TIMEOUT))
            advertise = json.loads(await asyncio.wait_for(ws.recv(), TIMEOUT))
            assert advertise['op'] == 'advertise', advertise
            self.channels = advertise['channels']
            channel = next(c['id'] for c in self.channels if c['topic'] == self.topic)
            await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': self.SUBSCRIPTION, 'channelId': channel}]}))
            self.subscribed.set()
            while not self.stop.is_set() and len(self.frames) < self.count:
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.2)
                except asyncio.TimeoutError:
                    continue
                if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                    sub, log_time = struct.unpack_from('<IQ', frame, 1)
                    self.frames.append((sub, log_time, frame[13:]))
                    if self.ends(frame[13:]):
                        break
