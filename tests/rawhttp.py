"""HTTP requests and websocket handshakes with exactly the headers a test gives, over loopback.

A library client fills in ``Host`` and ``Origin`` itself; these helpers write the request line by line, so a
test can send a foreign ``Host``, two of them, or none, and count every byte the server sends back.
"""

from __future__ import annotations

import base64
import os
import socket
import time
from dataclasses import dataclass

import viser

from app.wsclient import camera_message


@dataclass
class Answer:
    status: int
    headers: dict[str, list[str]]  # lower-case names
    body: bytes
    head_bytes: int  # the status line and headers, with the blank line
    total_bytes: int  # everything the server sent before closing (or before the read stopped)

    def header(self, name: str) -> str | None:
        values = self.headers.get(name.lower())
        return values[-1] if values else None

    @property
    def after_body(self) -> int:
        """Bytes the server sent beyond the answer's head and its body (websocket frames, for a 101)."""
        return self.total_bytes - self.head_bytes - len(self.body)


def _read_head(s: socket.socket) -> tuple[bytes, bytes]:
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = s.recv(65536)
        if not chunk:
            raise ConnectionError(f"closed before the end of the headers: {data[:200]!r}")
        data += chunk
    head, rest = data.split(b"\r\n\r\n", 1)
    return head + b"\r\n\r\n", rest


def _parse(head: bytes) -> tuple[int, dict[str, list[str]]]:
    lines = head.decode("latin-1").split("\r\n")
    status = int(lines[0].split()[1])
    headers: dict[str, list[str]] = {}
    for line in lines[1:]:
        if ":" in line:
            k, v = line.split(":", 1)
            headers.setdefault(k.strip().lower(), []).append(v.strip())
    return status, headers


def _masked_frame(payload: bytes, opcode: int = 0x2) -> bytes:
    mask = os.urandom(4)
    n = len(payload)
    if n < 126:
        length = bytes([0x80 | n])
    elif n < 1 << 16:
        length = bytes([0x80 | 126]) + n.to_bytes(2, "big")
    else:
        length = bytes([0x80 | 127]) + n.to_bytes(8, "big")
    return bytes([0x80 | opcode]) + length + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def _read_for(s: socket.socket, seconds: float) -> bytes:
    """Every byte the server sends within ``seconds``, or until it closes."""
    data = b""
    s.settimeout(0.2)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            chunk = s.recv(65536)
        except TimeoutError:
            continue
        if not chunk:
            break
        data += chunk
    return data


def request(port: int, headers: list[tuple[str, str]], path: str = "/", read_for: float = 5.0) -> Answer:
    """``GET path`` with exactly ``headers``; reads until the server closes (it does after an answer)."""
    lines = [f"GET {path} HTTP/1.1", *(f"{k}: {v}" for k, v in headers), "", ""]
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall("\r\n".join(lines).encode("latin-1"))
        head, data = _read_head(s)
        status, hdrs = _parse(head)
        data += _read_for(s, read_for)
    n = int(hdrs["content-length"][-1]) if "content-length" in hdrs else len(data)
    return Answer(status, hdrs, data[:n], len(head), len(head) + len(data))


def websocket(
    port: int,
    headers: list[tuple[str, str]],
    path: str = "/",
    read_for: float = 3.0,
    version: str | None = None,
) -> Answer:
    """A websocket handshake as viser's client makes it, with ``headers`` added (Host among them when the
    test wants one); when the server switches protocols, a browser's first camera message, then every byte
    the server sends for ``read_for`` seconds."""
    key = base64.b64encode(os.urandom(16)).decode()
    hs = [
        ("Upgrade", "websocket"),
        ("Connection", "Upgrade"),
        ("Sec-WebSocket-Key", key),
        ("Sec-WebSocket-Version", "13"),
        ("Sec-WebSocket-Protocol", f"viser-v{version or viser.__version__}"),
    ]
    lines = [f"GET {path} HTTP/1.1", *(f"{k}: {v}" for k, v in [*headers, *hs]), "", ""]
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall("\r\n".join(lines).encode("latin-1"))
        head, rest = _read_head(s)
        status, hdrs = _parse(head)
        if status == 101:
            s.sendall(_masked_frame(camera_message()))
        data = rest + _read_for(s, read_for)
        if status == 101:
            try:
                s.sendall(_masked_frame(b"\x03\xe8", opcode=0x8))
            except OSError:
                pass
    n = int(hdrs["content-length"][-1]) if status != 101 and "content-length" in hdrs else 0
    return Answer(status, hdrs, data[:n], len(head), len(head) + len(data))
