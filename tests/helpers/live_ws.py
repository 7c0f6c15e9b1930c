"""A real websocket client on the live view's port, speaking viser's own messages as its
page does (no browser): tests drive a tab with it and read what the server sent."""

from __future__ import annotations

import struct
import threading

import msgspec.msgpack
import viser
import websockets.sync.client as ws_client
import zstandard
from websockets.exceptions import ConnectionClosed

from tests.helpers.wait import until  # noqa: F401  (the websocket tests wait with it)

PROTOCOL = f"viser-v{viser.__version__}"


class Tab:
    """A websocket on the live port that reads everything the server sends (so its
    buffers never fill) and sends what viser's page sends: its camera, then GUI updates
    by a handle's id."""

    def __init__(self, port: int, origin: str, path: str = ""):
        self.ws = ws_client.connect(f"ws://127.0.0.1:{port}{path}", subprotocols=[PROTOCOL],
                                    additional_headers={"Origin": origin}, open_timeout=30)
        self.received = 0
        self.messages: list[bytes] = []  # everything the server sent, raw
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        # viser counts a client as connected at its first camera message (the page's)
        self.send({"type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0),
                   "position": (0.0, 0.0, 100.0), "fov": 0.8, "near": 0.1, "far": 1e4,
                   "image_height": 850, "image_width": 1000, "look_at": (0.0, 0.0, 0.0),
                   "up_direction": (0.0, 0.0, 1.0)})

    def _read(self) -> None:
        try:
            while True:
                self.messages.append(self.ws.recv())
                self.received += 1
        except (ConnectionClosed, OSError):
            return

    def send(self, message: dict) -> None:
        self.ws.send(msgspec.msgpack.encode(message))

    def update(self, handle, **updates) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": updates})

    def texts(self) -> list[bytes]:
        """The msgpack part of each message sent to this tab, decompressed (viser's wire
        format: two little-endian uint64, the part's size and its compressed size, the
        zstd-compressed part, then raw array buffers)."""
        out = []
        for m in list(self.messages):
            if not isinstance(m, bytes) or len(m) < 16:
                continue
            size, packed = struct.unpack_from("<QQ", m, 0)
            out.append(zstandard.ZstdDecompressor().decompress(m[16:16 + packed],
                                                               max_output_size=size))
        return out

    def saw(self, text: str) -> bool:
        """Whether any message sent to this tab holds `text` (msgpack keeps strings as
        UTF-8)."""
        b = text.encode()
        return any(b in t for t in self.texts())

    def close(self) -> None:
        self.ws.close()
        self._reader.join(timeout=10)
