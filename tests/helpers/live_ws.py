"""A real websocket client on the live view's port, speaking viser's own messages as its
page does (no browser): tests drive a tab with it and read what the server sent."""

from __future__ import annotations

import struct
import threading
import time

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
        self.arrived: list[float] = []  # when each came (time.perf_counter)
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
                m = self.ws.recv()
                self.arrived.append(time.perf_counter())
                self.messages.append(m)
                self.received += 1
        except (ConnectionClosed, OSError):
            return

    def send(self, message: dict) -> None:
        self.ws.send(msgspec.msgpack.encode(message))

    def update(self, handle, **updates) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": updates})

    def windows(self, i0: int = 0, i1: int | None = None) -> list[tuple[float, bytes]]:
        """(arrival, msgpack part) of messages i0..i1 sent to this tab, decompressed
        (viser's wire format: two little-endian uint64, the part's size and its compressed
        size, the zstd-compressed part, then raw array buffers)."""
        out = []
        for t, m in zip(self.arrived[i0:i1], self.messages[i0:i1], strict=False):
            if not isinstance(m, bytes) or len(m) < 16:
                continue
            size, packed = struct.unpack_from("<QQ", m, 0)
            out.append((t, zstandard.ZstdDecompressor().decompress(
                m[16:16 + packed], max_output_size=size)))
        return out

    def texts(self) -> list[bytes]:
        """The msgpack part of each message sent to this tab, decompressed."""
        return [text for _, text in self.windows()]

    def uuid(self, kind: str, match) -> str | None:
        """The uuid of the first GUI element of message type `kind` (GuiCheckboxMessage,
        ...) for which `match(props)` holds, from what the tab has been sent."""
        for text in self.texts():
            if kind.encode() not in text:
                continue
            for m in msgspec.msgpack.decode(text).get("messages", []):
                if m.get("type") == kind and match(m.get("props", {})):
                    return m["uuid"]
        return None

    def saw(self, text: str) -> bool:
        """Whether any message sent to this tab holds `text` (msgpack keeps strings as
        UTF-8)."""
        b = text.encode()
        return any(b in t for t in self.texts())

    def close(self) -> None:
        self.ws.close()
        self._reader.join(timeout=10)
