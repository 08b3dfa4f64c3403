"""A minimal real websocket client for a viser server: sessions without a browser (tests, bench, soak).

It speaks viser's own protocol: the ``viser-v<version>`` subprotocol and
msgpack messages.  viser creates a client's session only after that client's
first camera message, so :meth:`RawClient.connect` sends one.  A reader
thread drains what the server sends, as a browser would.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import msgspec
import viser
import zstandard
from websockets.sync.client import ClientConnection, connect
from websockets.typing import Subprotocol


def camera_message(x: float = 5.0, width: int = 1280, height: int = 720) -> bytes:
    """A browser's camera report; ``x`` places it (so the server side can tell clients apart); ``width`` and
    ``height``: the canvas size it declares."""
    return msgspec.msgpack.encode(
        {
            "type": "ViewerCameraMessage",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [x, -5.0, 8.0],
            "fov": 1.0,
            "near": 0.01,
            "far": 1000.0,
            "image_height": height,
            "image_width": width,
            "look_at": [5.0, 5.0, 0.0],
            "up_direction": [0.0, 0.0, 1.0],
        }
    )


def decode_window(data: bytes) -> list[dict[str, Any]]:
    """The messages in one window the server sent (viser's wire format: sizes, zstd-compressed msgpack, then
    raw binary buffers, which stay as placeholders here)."""
    inner_size = int.from_bytes(data[0:8], "little")
    packed_size = int.from_bytes(data[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[16 : 16 + packed_size], max_output_size=inner_size)
    messages: list[dict[str, Any]] = msgspec.msgpack.decode(inner)["messages"]
    return messages


class RawClient:
    """``on_messages``: called with each window's messages, decoded (by default nothing is decoded)."""

    def __init__(
        self, port: int, host: str = "127.0.0.1", on_messages: Callable[[list[dict[str, Any]]], None] | None = None
    ) -> None:
        self.url = f"ws://{host}:{port}"
        self.ws: ClientConnection | None = None
        self.received = 0
        self.on_messages = on_messages
        self._reader: threading.Thread | None = None

    def connect(self, send_camera: bool = True) -> RawClient:
        self.ws = connect(
            self.url, subprotocols=[Subprotocol(f"viser-v{viser.__version__}")], max_size=None, open_timeout=10
        )
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()
        if send_camera:
            self.ws.send(camera_message())
        return self

    def send_raw(self, data: bytes) -> None:
        assert self.ws is not None
        self.ws.send(data)

    def _drain(self) -> None:
        assert self.ws is not None
        try:
            for msg in self.ws:
                self.received += 1
                if self.on_messages is not None and isinstance(msg, bytes):
                    self.on_messages(decode_window(msg))
        except Exception:
            pass

    def close(self) -> None:
        if self.ws is not None:
            self.ws.close()
        if self._reader is not None:
            self._reader.join(timeout=5)
