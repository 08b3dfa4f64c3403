"""A websocket client that keeps every message a viser server sends it, decoded, and lets a test wait for
one (a threading.Condition, notified as each batch arrives): for tests that check what the server told a
tab, or that use a message as a marker that the server got that far."""

from __future__ import annotations

import io
import threading
from collections.abc import Callable
from typing import Any

import msgspec
import viser
import zstandard
from websockets.sync.client import connect
from websockets.typing import Subprotocol

from app.wsclient import RawClient, camera_message

Message = dict[str, Any]


class WireClient:
    def __init__(self, port: int, send_camera: bool = True) -> None:
        self.ws = connect(
            f"ws://127.0.0.1:{port}", subprotocols=[Subprotocol(f"viser-v{viser.__version__}")], max_size=None
        )
        self.messages: list[Message] = []
        self.cond = threading.Condition()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()
        if send_camera:  # viser starts a client's session at its first camera message
            self.ws.send(camera_message())

    def _read(self) -> None:
        dec = zstandard.ZstdDecompressor()
        try:
            for frame in self.ws:
                assert isinstance(frame, bytes)
                n_inner = int.from_bytes(frame[:8], "little")
                n_comp = int.from_bytes(frame[8:16], "little")
                inner = dec.decompress(frame[16 : 16 + n_comp], max_output_size=n_inner)
                batch = msgspec.msgpack.decode(inner)
                with self.cond:
                    self.messages.extend(batch["messages"])
                    self.cond.notify_all()
        except Exception:
            pass

    def wait_for(self, pred: Callable[[Message], object], timeout: float = 60.0) -> Message:
        """The first message (already received or yet to come, within ``timeout`` seconds) ``pred`` accepts."""
        found: list[Message] = []

        def seen() -> bool:
            found[:] = [m for m in self.messages if pred(m)][:1]
            return bool(found)

        with self.cond:
            if not self.cond.wait_for(seen, timeout):
                raise AssertionError("no such message from the server")
        return found[0]

    def send(self, message: Message) -> None:
        self.ws.send(msgspec.msgpack.encode(message))

    def all(self) -> list[Message]:
        with self.cond:
            return list(self.messages)

    def close(self) -> None:
        self.ws.close()
        self.reader.join(timeout=5)


def encode(message: object) -> bytes:
    return msgspec.msgpack.encode(message)


def png_bytes(width: int, height: int) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGBA", (width, height), (200, 100, 50, 255)).save(buf, format="PNG")
    return buf.getvalue()


class RenderingClient:
    """A raw client that answers the server's render requests with ``reply(width, height)``'s bytes."""

    def __init__(self, port: int, reply: Any) -> None:
        self.asked: list[tuple[int, int]] = []
        self.reply = reply
        self.client = RawClient(port, on_messages=self._on)

    def _on(self, messages: list[dict[str, Any]]) -> None:
        for m in messages:
            if m.get("type") == "GetRenderRequestMessage":
                self.asked.append((m["width"], m["height"]))
                answer = {"type": "GetRenderResponseMessage", "payload": self.reply(m["width"], m["height"])}
                self.client.send_raw(encode({**answer, "render_uuid": m["render_uuid"]}))
