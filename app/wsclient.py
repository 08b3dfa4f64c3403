"""A minimal real websocket client for a viser server: sessions without a browser (tests, bench, soak).

It speaks viser's own protocol: the ``viser-v<version>`` subprotocol and
msgpack messages.  viser creates a client's session only after that client's
first camera message, so :meth:`RawClient.connect` sends one.  A reader
thread drains what the server sends, as a browser would.
"""

from __future__ import annotations

import threading

import msgspec
import viser
from websockets.sync.client import ClientConnection, connect
from websockets.typing import Subprotocol


def camera_message(x: float = 5.0) -> bytes:
    """A browser's camera report; ``x`` places it (so the server side can tell clients apart)."""
    return msgspec.msgpack.encode(
        {
            "type": "ViewerCameraMessage",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [x, -5.0, 8.0],
            "fov": 1.0,
            "near": 0.01,
            "far": 1000.0,
            "image_height": 720,
            "image_width": 1280,
            "look_at": [5.0, 5.0, 0.0],
            "up_direction": [0.0, 0.0, 1.0],
        }
    )


class RawClient:
    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.url = f"ws://{host}:{port}"
        self.ws: ClientConnection | None = None
        self.received = 0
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
            for _msg in self.ws:
                self.received += 1
        except Exception:
            pass

    def close(self) -> None:
        if self.ws is not None:
            self.ws.close()
        if self._reader is not None:
            self._reader.join(timeout=5)
